"""The Kalman filter of H, Z and their gradient at the vehicle (``kalman``'s, and the ``strapdown-kalman`` inputs')."""

from __future__ import annotations

import numpy as np

from geomagnav.agents.classical.fit import STEP_KM
from geomagnav.agents.classical.kalman import Kalman
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.sensor import magnetic_frame
from geomagnav.field import FieldGrid
from geomagnav.inputs import tracker
from geomagnav.inputs.estimator import S_HEADING
from geomagnav.inputs.kinds import INPUT_KINDS


def test_the_filter_recovers_a_linear_field_at_the_vehicle() -> None:
    g = np.array([[7.6, 1.0], [4.3, -2.2]])  # ∂(H, Z)/∂(n̂, ê), nT/km, own frame
    b0 = np.array([30000.0, -20000.0])
    state = tracker.empty_track(1)
    track = [np.array([4.0 * k, 0.0]) for k in range(5)] + [np.array([16.0, 4.0 * k]) for k in range(1, 6)]
    for k, pos in enumerate(track):
        tracker.track(state, (b0 + g @ pos)[None], pos[None], np.array([k == 0]))
    np.testing.assert_allclose(tracker.mean(state)[0, 0], b0 + g @ track[-1], atol=0.5)  # the field where it is
    np.testing.assert_allclose(tracker.mean(state)[0, 1:].T, g, atol=0.05)  # and its gradient


def test_the_aim_is_drawn_back_one_sigma_along_the_major_axis() -> None:
    # H grows 2 nT/km northward, Z 1 nT/km eastward; only the value is uncertain (variance 4 nT²), so d's
    # covariance is 4 G⁻¹G⁻ᵀ = diag(1, 4) km²: major axis east, σ 2 km. The target (20, 10) nT off lies at
    # d = (10, 10) km; drawn back 2 km along east: (10, 8).
    state = tracker.empty_track(1)
    tracker.mean(state)[0, 1] = [2.0, 0.0]
    tracker.mean(state)[0, 2] = [0.0, 1.0]
    state[0, tracker.T_COV] = 4.0
    aim, ok = tracker.aim(state, np.array([[20.0, 10.0]]))
    assert ok[0]
    np.testing.assert_allclose(aim[0], [10.0, 8.0], atol=1e-12)
    out = np.zeros(tracker.N_AIM_FEATURES)
    tracker.aim_features(state[0], 0, np.array([20.0, 10.0]), 0.0, out, 0)
    np.testing.assert_allclose(out[[0, 1, 2]], [10 / np.hypot(10, 8), 8 / np.hypot(10, 8), np.log1p(np.hypot(10, 8))])
    np.testing.assert_allclose(out[[6, 7, 8]], [np.log1p(2.0), np.log1p(1.0), 1.0])
    tracker.mean(state)[0, 1:] = 0.0  # no gradient: no aim, every feature 0
    assert not tracker.aim(state, np.array([[20.0, 10.0]]))[1][0]
    tracker.aim_features(state[0], 0, np.array([20.0, 10.0]), 0.0, out, 0)
    assert not out.any()


def test_the_strapdown_kalman_inputs_carry_the_aim_kalman_steers_by(grid: FieldGrid) -> None:
    n = 8
    core = NavCore(n, NavConfig(sensor="strapdown"), grid)
    obs = core.reset(seed=2)
    kalman, state = Kalman(), None
    world, both = INPUT_KINDS["strapdown-world"], INPUT_KINDS["strapdown-kalman"]
    m_world, m_both = world.start(n), both.start(n)
    action, start = np.zeros((n, 2)), np.ones(n, dtype=bool)
    for _ in range(30):
        x_world = world.step(m_world, obs, action, start)
        x_both = both.step(m_both, obs, action, start)
        action, state = kalman.predict(obs, state, start)
        np.testing.assert_array_equal(x_both[:, :world.width], x_world)  # strapdown-world's inputs, then the aim
        heading = state.inputs.estimator[:, S_HEADING]
        aim, ok = tracker.aim(state.track, magnetic_frame(obs)[:, [3, 5]], tracker.MARGIN_SIGMA, STEP_KM)
        rel = np.arctan2(aim[:, 1], aim[:, 0]) - heading
        np.testing.assert_allclose(x_both[ok, world.width:world.width + 2],
                                   np.column_stack([np.cos(rel), np.sin(rel)])[ok], atol=1e-5)
        assert (x_both[:, -1] == ok).all()
        obs, *_ = core.step(action)
        start = np.zeros(n, dtype=bool)
    assert ok.all()


def test_its_step_is_the_one_kalman_flies() -> None:
    assert tracker.AIM_STEP_KM == STEP_KM
