"""``fit``: the map-free navigator on its own field fit, and ``fit-oracle`` with the true gradient."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.agents.classical.filter_oracle import MagneticFilterOracle
from geomagnav.agents.classical.fit import LONG, SHORT, Fit, FitOracle, FitState
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions
from geomagnav.inputs.estimator import empty_state, estimator_step, fit_gradient


def test_fit_gradient_recovers_a_linear_field_from_an_l_shaped_track() -> None:
    g = np.array([[7.6, 1.0], [0.0, 0.0], [4.3, -2.2]])  # nT/km of (H, 0, Z)
    b0, target = np.array([30000.0, 0.0, -20000.0]), np.array([30500.0, 0.0, -19800.0])
    state = empty_state(1)
    pos, heading = np.zeros(2), 0.0
    actions = [(0.0, 0.0)] * 4 + [(0.5, 0.0)] + [(0.0, 0.0)] * 3  # 4 km north, then east (own frame)
    action = np.zeros((1, 2))
    for k, a in enumerate([*actions, (0.0, 0.0)]):
        obs = np.concatenate([b0 + g @ pos, target])[None]
        estimator_step(state, obs, action, np.array([k == 0]))
        action = np.array([a])
        heading += np.pi * a[0]
        pos = pos + 4.0 * np.array([np.cos(heading), np.sin(heading)])
    for fit in (SHORT, LONG):
        fitted, _, _ = fit_gradient(state, fit)
        np.testing.assert_allclose(fitted[0], g, atol=1e-6)  # an exact linear field: float64 rounding only


def test_the_true_gradient_is_the_teachers_turned_into_the_own_frame(grid: FieldGrid) -> None:
    core = NavCore(6, NavConfig(sensor="strapdown"), grid)
    core.reset(seed=0)
    navigator = FitOracle()
    navigator.bind(core)
    assert navigator.privileged and navigator.name == "fit-oracle"
    teacher = MagneticFilterOracle()
    teacher.bind(core)
    fitted = np.zeros((6, 3, 2))  # replaced by the truth but for (H, 0, Z)'s middle row, always 0
    # the teacher's gradient and the oracle's, turned by a zero angle: float64 rounding of ~10 nT/km
    np.testing.assert_allclose(navigator.gradient(fitted, core.heading.copy()), teacher.gradient(core), atol=1e-9)
    # an own frame turned by δ from the plane: the gradient's columns turn with it, G_own = G R(δ)
    delta = 0.3
    turned = navigator.gradient(fitted, core.heading - delta)
    rot = np.array([[np.cos(delta), -np.sin(delta)], [np.sin(delta), np.cos(delta)]])
    np.testing.assert_allclose(turned, teacher.gradient(core) @ rot, atol=1e-9)  # two orders of the products


def test_the_oracle_can_take_one_components_gradient_from_the_truth_and_fit_the_other(grid: FieldGrid) -> None:
    core = NavCore(6, NavConfig(sensor="strapdown"), grid)
    core.reset(seed=0)
    fitted = np.random.default_rng(0).normal(size=(6, 3, 2))
    truth = FitOracle()
    truth.bind(core)
    for rows, kept in (((0,), 2), ((2,), 0)):
        navigator = FitOracle(true_rows=rows)
        navigator.bind(core)
        g = navigator.gradient(fitted, core.heading.copy())
        np.testing.assert_array_equal(g[:, kept], fitted[:, kept])
        np.testing.assert_allclose(g[:, rows[0]], truth.gradient(fitted, core.heading.copy())[:, rows[0]])
    with pytest.raises(ValueError, match="rows of"):
        FitOracle(true_rows=(1,))


def test_the_map_free_fit_navigator_reaches_noise_free_targets_in_a_training_region() -> None:
    """T08 (a tropical-Pacific training box, H and Z gradients well apart): 30 random tasks."""
    region = dict(world_regions("train"))["T08"]
    grid = FieldGrid.load(GridSpec(region=region))
    run = run_tasks(Fit(), random_tasks(grid, 30, seed=5), NavConfig(grid=grid.spec, sensor="strapdown"),
                    grid, seed=5, progress=False)
    assert not Fit().privileged
    assert run.metrics()["sr"] >= 0.9
    assert run.metrics()["false_success_rate"] == 0.0


def test_told_another_move_it_dead_reckons_that_one(grid: FieldGrid) -> None:
    """Beside a student that flies (DAgger), its dead reckoning follows the moves actually made."""
    core = NavCore(4, NavConfig(sensor="strapdown"), grid)
    obs = core.reset(seed=1)
    fit = Fit()
    _, state = fit.predict(obs, None, np.ones(4, dtype=bool))
    before = state.inputs.estimator[:, 2].copy()  # its own initial heading (μ₀ + D_t)
    flown = np.array([[0.5, 1.0], [-0.5, -1.0], [0.0, 0.0], [1.0, 0.0]], dtype=np.float32)
    state = fit.taken(state, flown)
    obs, *_ = core.step(flown)
    _, state = fit.predict(obs, state, np.zeros(4, dtype=bool))
    assert isinstance(state, FitState)
    turned = state.inputs.estimator[:, 2] - before  # the turn flown, not its own proposal
    np.testing.assert_allclose(np.exp(1j * turned), np.exp(1j * np.pi * flown[:, 0]), atol=1e-6)


def test_it_reads_the_hull_reading_only() -> None:
    with pytest.raises(ValueError, match="reads the strapdown or heading-ref sensor, not ned"):
        make_navigator("fit", sensor="ned")
    assert make_navigator("fit").sensor == "strapdown"  # no sensor named: its own
