"""The shipped default navigators act as they did when their reference actions were recorded.

``data/shipped_actions.npz`` holds 40 steps of 4 vehicles (episodes of 25 steps, so two starts per
vehicle), noise-free and at 100 nT, flown by the default ``ppo-lstm``: the observations and episode
starts, and the actions of ``ppo-lstm`` (the noise-gated pair) and ``ppo`` on them. Replaying the
observations open-loop must give the same actions: any change to how a navigator assembles its
inputs, or to its weights, shows here. The tolerance (1e-5) allows only float rounding of another CPU.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.registry import make_navigator

REFERENCE = np.load(Path(__file__).parent / "data" / "shipped_actions.npz")


@pytest.mark.parametrize("noise", ["none", "100"])
@pytest.mark.parametrize("agent", ["ppo-lstm", "ppo"])
def test_shipped_navigator_acts_as_recorded(agent: str, noise: str) -> None:
    obs, starts = REFERENCE[f"obs_{noise}"], REFERENCE[f"starts_{noise}"]
    assert starts[1:].any()  # the replay crosses episode starts
    navigator, state = make_navigator(agent), None
    actions = []
    for t in range(len(obs)):
        action, state = navigator.predict(obs[t], state, starts[t])
        actions.append(action)
    np.testing.assert_allclose(np.array(actions), REFERENCE[f"actions_{agent}_{noise}"], atol=1e-5, rtol=0)
