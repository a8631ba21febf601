"""The shipped default navigators act as they did when their reference actions were recorded.

``data/shipped_actions.npz`` holds, for each place a default is shipped for (the paper's region under ``ned``,
``strapdown`` and an exact ``heading-ref``, and the NED and exact ``heading-ref`` world defaults in training region
T25), a flight of the
default ``ppo-lstm`` there, 4 vehicles × 2 episodes × 20 steps, noise-free and at 100 nT: the readings, episode
starts, the moves flown and which vehicles were still flying, and the actions of ``ppo-lstm`` and ``ppo``
replayed on it, each told the moves flown (:mod:`geomagnav.experiments.sensitivity`). Replaying must give the
same actions: any change to how a navigator assembles its inputs, or to its weights, moves most of them by far
more than 1e-2.

The tolerance is the rounding of another CPU or library release, which reaches a navigator as a float32
unit in some readings: moving every reading by one such unit moves the defaults' actions by a 90th
percentile of at most 9.0e-5 and at most 3.3e-3 (tests/experiments/test_sensitivity.py). So: a 90th
percentile of at most 5e-4 and no action off by more than 2e-2.
Record anew after a deliberate change: ``python tests/agents/test_shipped_actions.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.registry import make_navigator
from geomagnav.experiments.sensitivity import WORLD_REGION, replay
from geomagnav.field import Region

DATA = Path(__file__).parent / "data" / "shipped_actions.npz"
AGENTS = ("ppo-lstm", "ppo")
NOISES = ("none", "100")
PLACES: dict[str, tuple[str, Region | None]] = {"paper": ("ned", None), "world": ("ned", WORLD_REGION),
                                                "strapdown": ("strapdown", None), "heading-ref": ("heading-ref", None),
                                                "heading-ref-world": ("heading-ref", WORLD_REGION)}
"""Where the defaults are shipped for: a name, the sensor and the region (None: the paper's)."""


@pytest.mark.parametrize("noise", NOISES)
@pytest.mark.parametrize("agent", AGENTS)
@pytest.mark.parametrize("place", PLACES)
def test_shipped_navigator_acts_as_recorded(place: str, agent: str, noise: str) -> None:
    ref, (sensor, region) = np.load(DATA), PLACES[place]
    key = f"{place}_{noise}"
    starts, flying = ref[f"starts_{key}"], ref[f"flying_{key}"]
    assert starts[1:].any()  # the replay crosses episode starts
    navigator = make_navigator(agent, sensor=sensor, region=region)
    actions, _ = replay(navigator, ref[f"obs_{key}"], starts, ref[f"flown_{key}"])
    change = np.abs(actions - ref[f"actions_{agent}_{key}"]).max(axis=2)[flying]
    assert np.percentile(change, 90) <= 5e-4, np.percentile(change, 90)
    assert change.max() <= 2e-2, change.max()


def record() -> None:
    """Fly each place's default pair, replay both navigators on its flight and write :data:`DATA`."""
    from geomagnav.envs import NavConfig
    from geomagnav.envs.noise import parse_noise
    from geomagnav.experiments.sensitivity import record_flight
    from geomagnav.field import FieldGrid, GridSpec

    arrays = {}
    for place, (sensor, region) in PLACES.items():
        grid = FieldGrid.load(GridSpec() if region is None else GridSpec(region=region))
        for noise in NOISES:
            config = NavConfig(grid=grid.spec, sensor=sensor, noise=parse_noise(noise))
            flight = record_flight(grid, config, vehicles=4, episodes=2, steps=20, seed=5, agent="ppo-lstm",
                                   region=region)
            key = f"{place}_{noise}"
            arrays |= {f"obs_{key}": flight.obs, f"starts_{key}": flight.starts, f"flown_{key}": flight.actions,
                       f"flying_{key}": flight.flying}
            for agent in AGENTS:
                navigator = make_navigator(agent, sensor=sensor, region=region)
                arrays[f"actions_{agent}_{key}"] = replay(navigator, flight.obs, flight.starts, flight.actions)[0]
    np.savez_compressed(DATA, **arrays)


if __name__ == "__main__":
    record()
