"""The gradient-gap analysis: its classical fit navigator, with its own gradient or the true one."""

from __future__ import annotations

import numpy as np

from geomagnav.agents.classical.filter_oracle import MagneticFilterOracle
from geomagnav.analysis.gradient_gap import LONG, SHORT, FitNavigator, fit_gradient
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions
from geomagnav.inputs.estimator import empty_state, estimator_step


def test_fit_gradient_recovers_a_linear_field_from_an_l_shaped_track() -> None:
    g = np.array([[7.6, 1.0], [0.0, 0.0], [4.3, -2.2]])  # nT/km of (H, 0, Z)
    b0, target = np.array([30000.0, 0.0, -20000.0]), np.array([30500.0, 0.0, -19800.0])
    state = empty_state(1)
    pos, heading = np.zeros(2), 0.0
    actions = [(0.0, 0.0)] * 4 + [(0.5, 0.0)] + [(0.0, 0.0)] * 3  # 4 km north, then east (own frame)
    action = np.zeros((1, 2))
    for k, a in enumerate(actions + [(0.0, 0.0)]):
        obs = np.concatenate([b0 + g @ pos, target])[None]
        estimator_step(state, obs, action, np.array([k == 0]))
        action = np.array([a])
        heading += np.pi * a[0]
        pos = pos + 4.0 * np.array([np.cos(heading), np.sin(heading)])
    for fit in (SHORT, LONG):
        fitted, _, _ = fit_gradient(state, fit)
        np.testing.assert_allclose(fitted[0], g, atol=1e-6)


def test_the_true_gradient_is_the_teachers_turned_into_the_own_frame(grid: FieldGrid) -> None:
    core = NavCore(6, NavConfig(sensor="strapdown"), grid)
    core.reset(seed=0)
    navigator = FitNavigator("true")
    navigator.bind(core)
    assert navigator.privileged and navigator.name.endswith("-oracle")
    teacher = MagneticFilterOracle()
    teacher.bind(core)
    np.testing.assert_allclose(navigator._true_gradient(core.heading.copy()), teacher.gradient(core), atol=1e-9)
    # an own frame turned by δ from the plane: the gradient's columns turn with it, G_own = G R(δ)
    delta = 0.3
    turned = navigator._true_gradient(core.heading - delta)
    rot = np.array([[np.cos(delta), -np.sin(delta)], [np.sin(delta), np.cos(delta)]])
    np.testing.assert_allclose(turned, teacher.gradient(core) @ rot, atol=1e-9)


def test_the_map_free_fit_navigator_reaches_noise_free_targets_in_a_training_region() -> None:
    """T08 (a tropical-Pacific training box, H and Z gradients well apart): 30 random tasks."""
    region = dict(world_regions("train"))["T08"]
    grid = FieldGrid.load(GridSpec(region=region))
    run = run_tasks(FitNavigator("fit"), random_tasks(grid, 30, seed=5), NavConfig(grid=grid.spec, sensor="strapdown"),
                    grid, seed=5, progress=False)
    assert not FitNavigator("fit").privileged
    assert run.metrics()["sr"] >= 0.9
    assert run.metrics()["false_success_rate"] == 0.0
