"""The shipped default navigators act as they did when their reference actions were recorded.

``data/shipped_actions.npz`` holds a flight of the default ``ppo-lstm`` in the paper's region, 4 vehicles ×
2 episodes × 20 steps, noise-free and at 100 nT: the readings, episode starts, the moves flown and which
vehicles were still flying, and the actions of ``ppo-lstm`` (the noise-gated pair) and ``ppo`` replayed on
it, each told the moves flown (:mod:`geomagnav.experiments.sensitivity`). Replaying must give the same
actions: any change to how a navigator assembles its inputs, or to its weights, moves most of them by far
more than 1e-2.

The tolerance is the rounding of another CPU or library release, which reaches a navigator as a float32
unit in some readings: moving every reading by one such unit moves the paper pair's actions by a 90th
percentile of 1.7e-4 and at most 2.4e-3 (tests/experiments/test_sensitivity.py). So: a 90th percentile of
at most 5e-4 and no action off by more than 2e-2.
Record anew after a deliberate change: ``python tests/agents/test_shipped_actions.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.registry import make_navigator
from geomagnav.experiments.sensitivity import replay

DATA = Path(__file__).parent / "data" / "shipped_actions.npz"
AGENTS = ("ppo-lstm", "ppo")
NOISES = ("none", "100")


@pytest.mark.parametrize("noise", NOISES)
@pytest.mark.parametrize("agent", AGENTS)
def test_shipped_navigator_acts_as_recorded(agent: str, noise: str) -> None:
    ref = np.load(DATA)
    starts, flying = ref[f"starts_{noise}"], ref[f"flying_{noise}"]
    assert starts[1:].any()  # the replay crosses episode starts
    actions, _ = replay(make_navigator(agent), ref[f"obs_{noise}"], starts, ref[f"flown_{noise}"])
    change = np.abs(actions - ref[f"actions_{agent}_{noise}"]).max(axis=2)[flying]
    assert np.percentile(change, 90) <= 5e-4, np.percentile(change, 90)
    assert change.max() <= 2e-2, change.max()


def record() -> None:
    """Fly the default pair, replay both navigators on its flight and write :data:`DATA`."""
    from geomagnav.envs import NavConfig
    from geomagnav.envs.noise import parse_noise
    from geomagnav.experiments.sensitivity import record_flight
    from geomagnav.field import FieldGrid

    grid, arrays = FieldGrid.load(), {}
    for noise in NOISES:
        config = NavConfig(grid=grid.spec, noise=parse_noise(noise))
        flight = record_flight(grid, config, vehicles=4, episodes=2, steps=20, seed=5, agent="ppo-lstm")
        arrays |= {f"obs_{noise}": flight.obs, f"starts_{noise}": flight.starts, f"flown_{noise}": flight.actions,
                   f"flying_{noise}": flight.flying}
        for agent in AGENTS:
            arrays[f"actions_{agent}_{noise}"] = replay(make_navigator(agent), flight.obs, flight.starts,
                                                        flight.actions)[0]
    np.savez_compressed(DATA, **arrays)


if __name__ == "__main__":
    record()
