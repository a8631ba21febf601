"""``kalman``: the map-free strapdown navigator that tracks H, Z and their gradient at the vehicle."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.agents.classical.fit import Fit
from geomagnav.agents.classical.kalman import Kalman, KalmanState
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.imitate import TEACHERS
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions


def test_it_reaches_noise_free_targets_in_a_training_region() -> None:
    """T08 (a tropical-Pacific training box, H and Z gradients well apart): 30 random tasks."""
    grid = FieldGrid.load(GridSpec(region=dict(world_regions("train"))["T08"]))
    run = run_tasks(Kalman(), random_tasks(grid, 30, seed=5), NavConfig(grid=grid.spec, sensor="strapdown"),
                    grid, seed=5, progress=False)
    assert run.metrics()["sr"] >= 0.9 and run.metrics()["false_success_rate"] == 0.0


def test_on_a_noisy_sensor_it_flies_as_fit(grid: FieldGrid) -> None:
    core_k, core_f = (NavCore(8, NavConfig(sensor="strapdown").replace(noise="100"), grid) for _ in range(2))
    obs_k, obs_f = core_k.reset(seed=4), core_f.reset(seed=4)
    kalman, fit = Kalman(), Fit()
    s_k = s_f = None
    start = np.ones(8, dtype=bool)
    for _ in range(40):
        a_k, s_k = kalman.predict(obs_k, s_k, start)
        a_f, s_f = fit.predict(obs_f, s_f, start)
        np.testing.assert_array_equal(a_k, a_f)  # noisy from its first fit on: fit's moves, step for step
        obs_k, *_ = core_k.step(a_k)
        obs_f, *_ = core_f.step(a_f)
        start = np.zeros(8, dtype=bool)
    assert isinstance(s_k, KalmanState)


def test_it_is_a_strapdown_navigator_and_a_teacher() -> None:
    assert make_navigator("kalman").sensor == "strapdown" and not make_navigator("kalman").privileged
    with pytest.raises(ValueError, match="reads the strapdown or heading-ref sensor, not ned"):
        make_navigator("kalman", sensor="ned")
    assert isinstance(TEACHERS["kalman"](margin=1.0), Kalman)
