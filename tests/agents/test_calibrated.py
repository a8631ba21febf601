"""``+hard-iron``: a strapdown navigator that calibrates its magnetometer's hard iron in flight."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.agents.calibrated import SWING_STEPS, HardIronCalibrated
from geomagnav.agents.classical.mpsc import MPSC
from geomagnav.agents.registry import HARD_IRON, make_navigator, navigator_spec
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions

HORIZONTAL_BIAS = (200.0, 200.0, 0.0)


@pytest.fixture(scope="module")
def t08() -> FieldGrid:
    """A tropical-Pacific training box, H and Z gradients well apart (no ghosts to confound)."""
    return FieldGrid.load(GridSpec(region=dict(world_regions("train"))["T08"]))


def sr(navigator: object, grid: FieldGrid, bias: tuple[float, float, float], tasks: int = 30) -> float:
    config = NavConfig(grid=grid.spec, sensor="strapdown", bias_nT=bias)
    return run_tasks(navigator, random_tasks(grid, tasks, seed=5), config, grid, seed=5,
                     progress=False).metrics()["sr"]


def test_calibrated_mpsc_reaches_targets_that_a_horizontal_bias_hides(t08: FieldGrid) -> None:
    assert sr(MPSC(sensor="strapdown"), t08, HORIZONTAL_BIAS) < 0.3
    assert sr(make_navigator("mpsc" + HARD_IRON, sensor="strapdown"), t08, HORIZONTAL_BIAS) >= 0.9
    assert sr(make_navigator("mpsc" + HARD_IRON, sensor="strapdown"), t08, (0.0, 0.0, 0.0)) >= 0.9  # no harm


def test_the_vertical_bias_is_beyond_it(t08: FieldGrid) -> None:
    """Level flight never turns the down axis: its bias is one more constant of Z (docs/environment.md)."""
    assert sr(make_navigator("mpsc" + HARD_IRON, sensor="strapdown"), t08, (0.0, 0.0, 200.0), tasks=10) < 0.3


def test_it_swings_first_then_hands_over_calibrated_readings(t08: FieldGrid) -> None:
    core = NavCore(3, NavConfig(grid=t08.spec, sensor="strapdown", bias_nT=HORIZONTAL_BIAS), t08)
    obs = core.reset(seed=2)
    seen: list[tuple[np.ndarray, np.ndarray]] = []

    class Recorder(MPSC):
        def predict(self, observation, state=None, episode_start=None, deterministic=True):  # type: ignore[no-untyped-def]
            seen.append((observation.copy(), np.asarray(episode_start).copy()))
            return super().predict(observation, state, episode_start, deterministic)

    nav = HardIronCalibrated(Recorder(sensor="strapdown"))
    nav.bind(core)
    state, start, headings, raw = None, np.ones(3, dtype=bool), [core.heading.copy()], []
    for _ in range(SWING_STEPS + 2):
        raw.append(obs.copy())
        action, state = nav.predict(obs, state, start)
        obs, *_ = core.step(action)
        start = np.zeros(3, dtype=bool)
        headings.append(core.heading.copy())
    turns = np.angle(np.exp(1j * np.diff(headings, axis=0)))[:SWING_STEPS]
    # the swing, whatever the inner one said; its turn is a float32 action (~3e-7 rad a float32 unit)
    np.testing.assert_allclose(turns, np.radians(120.0), atol=1e-5)
    assert seen[SWING_STEPS][1].all() and not seen[SWING_STEPS + 1][1].any()  # its episode starts after it
    bias = core.disturbance()["bias"]
    given, reading = seen[SWING_STEPS + 1][0], raw[SWING_STEPS + 1]
    np.testing.assert_array_equal(given[:, 2:], reading[:, 2:])  # down axis and target signature untouched
    assert np.abs(given[:, :2] - (reading[:, :2] - bias[:, :2])).max() < 0.05 * np.abs(bias).max()


def test_it_needs_a_strapdown_navigator() -> None:
    with pytest.raises(ValueError, match="needs the strapdown sensor, not ned"):
        make_navigator("mpsc" + HARD_IRON, sensor="ned")
    with pytest.raises(ValueError, match="strapdown navigator"):
        HardIronCalibrated(MPSC(sensor="ned"))
    nav = make_navigator("filter-oracle" + HARD_IRON, sensor="strapdown")
    assert nav.name == "filter-oracle+hard-iron" and nav.privileged  # an oracle inside stays one


def test_its_spec_is_the_wrapped_navigators() -> None:
    """Protocols ask what kind a navigator is by name: ``NAME+hard-iron`` is NAME's kind and model."""
    assert navigator_spec("ppo-lstm" + HARD_IRON).name == "ppo-lstm"
    assert navigator_spec("ppo-lstm" + HARD_IRON).kind == "learned"
    assert navigator_spec("mpsc" + HARD_IRON).kind == "classical"
    with pytest.raises(ValueError, match="unknown agent 'nope'"):
        navigator_spec("nope" + HARD_IRON)
