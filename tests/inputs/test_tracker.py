"""The Kalman filter of H, Z and their gradient at the vehicle (``kalman``'s, and the ``strapdown-kalman`` inputs')."""

from __future__ import annotations

import math

import numpy as np

from geomagnav.agents.classical.filter_oracle import aim_short
from geomagnav.agents.classical.fit import STEP_KM
from geomagnav.agents.classical.kalman import Kalman
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.sensor import magnetic_frame
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions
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


def test_the_aim_is_drawn_back_along_the_major_axis() -> None:
    # H grows 2 nT/km northward, Z 1 nT/km eastward; only the value is uncertain (variance 4 nT²), so d's
    # covariance is 4 G⁻¹G⁻ᵀ = diag(1, 4) km²: major axis east, σ 2 km. The target (20, 10) nT off lies at
    # d = (10, 10) km; ∇H ⟂ ∇Z, so half a σ back along east: (10, 9); with a full σ everywhere (10, 8).
    state = tracker.empty_track(1)
    tracker.mean(state)[0, 1] = [2.0, 0.0]
    tracker.mean(state)[0, 2] = [0.0, 1.0]
    state[0, tracker.T_COV] = 4.0
    aim, ok = tracker.aim(state, np.array([[20.0, 10.0]]))
    assert ok[0] and tracker.MARGIN_CLEAR_SIGMA == 0.5
    np.testing.assert_allclose(aim[0], [10.0, 9.0], atol=1e-12)
    np.testing.assert_allclose(tracker.aim(state, np.array([[20.0, 10.0]]), margin_clear=1.0)[0][0], [10.0, 8.0])
    out = np.zeros(tracker.N_AIM_FEATURES)  # the inputs' aim: a full σ back everywhere
    tracker.aim_features(state[0], 0, np.array([20.0, 10.0]), 0.0, math.inf, out, 0)
    np.testing.assert_allclose(out[[0, 1, 2]], [10 / np.hypot(10, 8), 8 / np.hypot(10, 8), np.log1p(np.hypot(10, 8))])
    np.testing.assert_allclose(out[[6, 7, 8]], [np.log1p(2.0), np.log1p(1.0), 1.0])
    tracker.mean(state)[0, 1:] = 0.0  # no gradient: no aim, every feature 0
    assert not tracker.aim(state, np.array([[20.0, 10.0]]))[1][0]
    tracker.aim_features(state[0], 0, np.array([20.0, 10.0]), 0.0, math.inf, out, 0)
    assert not out.any()


def test_the_aim_beyond_the_draw_back_levels_off_at_the_lookahead() -> None:
    # the gradients of the test above, the value's variance 1 nT² (σ 1 km east): the target (20, 100) nT off
    # lies at d = (10, 100) km, 99 km along the major axis beyond a σ of draw-back; with a lookahead of 30 km
    # the aim keeps d's north and goes 99 / (1 + 99 / 30) = 23.02 km east
    state = tracker.empty_track(1)
    tracker.mean(state)[0, 1] = [2.0, 0.0]
    tracker.mean(state)[0, 2] = [0.0, 1.0]
    state[0, tracker.T_COV] = 1.0
    target = np.array([[20.0, 100.0]])
    np.testing.assert_allclose(tracker.aim(state, target, margin_clear=1.0)[0][0], [10.0, 99.0], atol=1e-9)
    aim, _ = tracker.aim(state, target, margin_clear=1.0, lookahead_km=30.0)
    np.testing.assert_allclose(aim[0], [10.0, 99.0 / (1.0 + 99.0 / 30.0)], atol=1e-9)
    state[0, tracker.T_COV] = 1e4  # σ 100 km: within the draw-back the aim is the foot on the target's line
    np.testing.assert_allclose(tracker.aim(state, target, margin_clear=1.0, lookahead_km=30.0)[0][0], [10.0, 0.0],
                               atol=1e-9)


def test_kalmans_decisions_do_not_hinge_on_a_float32_unit_of_its_readings() -> None:
    """Its aim's far end is where a float32 unit of the readings moved its heading command: with the lookahead
    its replay (the suite's sensitivity protocol, noise-free) stays within the shipped defaults' bound
    (measured p90 1.6e-4, 2.4 % of steps changed: the episode that circles its target)."""
    from geomagnav.experiments.sensitivity import default_flight, measure

    s = measure(Kalman(), default_flight("strapdown", None, "none"))
    assert s.p90 <= 2.5e-4 and s.changed <= 0.03


def test_the_aim_is_filter_oracles_with_the_margin_by_the_angle_of_the_gradients() -> None:
    rng = np.random.default_rng(3)
    n = 400
    state = tracker.empty_track(n)
    mean = tracker.mean(state)
    mean[:, 0] = rng.normal(0, 50, (n, 2))
    mean[:, 1:] = rng.normal(0, 3, (n, 2, 2))
    mean[: n // 2, 2, 1] = mean[: n // 2, 2, 0] * 0.5 + rng.normal(0, 0.05, n // 2)  # half nearly parallel
    mean[: n // 2, 1, 1] = mean[: n // 2, 1, 0] * 0.5
    a = rng.normal(0, 1, (n, 3, 3))
    cov = np.einsum("nij,nkj->nik", a, a) + 0.1 * np.eye(3)
    state[:, tracker.T_COV:tracker.T_COV + 9] = cov.reshape(n, 9)
    target = rng.normal(0, 100, (n, 2))
    aim, ok = tracker.aim(state, target)
    g = np.swapaxes(mean[:, 1:], 1, 2)  # (N, component, direction)
    g_inv = np.linalg.inv(g)
    d = np.einsum("nij,nj->ni", g_inv, target - mean[:, 0])
    u = np.concatenate([np.ones((n, 1)), d], axis=1)
    cov_d = np.einsum("ni,nij,nj->n", u, cov, u)[:, None, None] * np.einsum("nij,nkj->nik", g_inv, g_inv)
    sin_angle = np.abs(np.linalg.det(g)) / (np.linalg.norm(g[:, 0], axis=1) * np.linalg.norm(g[:, 1], axis=1))
    clear = sin_angle > np.sin(np.radians(tracker.CLEAR_DEG))
    assert 0.2 < clear.mean() < 0.8 and ok.all()
    for rows, margin in ((clear, tracker.MARGIN_CLEAR_SIGMA), (~clear, tracker.MARGIN_SIGMA)):
        np.testing.assert_allclose(aim[rows], aim_short(d[rows], cov_d[rows], margin, STEP_KM), rtol=1e-7, atol=1e-7)


def test_the_strapdown_kalman_inputs_carry_kalmans_aim_drawn_back_a_full_sigma() -> None:
    """In T08 (a training box where ∇H and ∇Z cross at ~20°) ``kalman`` itself halves its draw-back; the
    inputs keep the full σ the shipped student was trained on."""
    n = 8
    grid = FieldGrid.load(GridSpec(region=dict(world_regions("train"))["T08"]))
    core = NavCore(n, NavConfig(grid=grid.spec, sensor="strapdown"), grid)
    obs = core.reset(seed=2)
    kalman, state = Kalman(), None
    world, both = INPUT_KINDS["strapdown-world"], INPUT_KINDS["strapdown-kalman"]
    m_world, m_both = world.start(n), both.start(n)
    action, start = np.zeros((n, 2)), np.ones(n, dtype=bool)
    differs = np.zeros(n, dtype=bool)
    for _ in range(30):
        x_world = world.step(m_world, obs, action, start)
        x_both = both.step(m_both, obs, action, start)
        action, state = kalman.predict(obs, state, start)
        np.testing.assert_array_equal(x_both[:, :world.width], x_world)  # strapdown-world's inputs, then the aim
        heading = state.inputs.estimator[:, S_HEADING]
        target = magnetic_frame(obs)[:, [3, 5]]
        aim, ok = tracker.aim(state.track, target, margin_clear=tracker.MARGIN_SIGMA, step_km=STEP_KM)
        steered, _ = tracker.aim(state.track, target, step_km=STEP_KM)
        differs |= np.abs(aim - steered).max(axis=1) > 1e-6
        rel = np.arctan2(aim[:, 1], aim[:, 0]) - heading  # below: float32 inputs against this float64 cos, sin
        np.testing.assert_allclose(x_both[ok, world.width:world.width + 2],
                                   np.column_stack([np.cos(rel), np.sin(rel)])[ok], atol=1e-5)
        assert (x_both[:, -1] == ok).all()
        obs, *_ = core.step(action)
        start = np.zeros(n, dtype=bool)
    assert ok.all() and differs.any()  # the two draw-backs met here


def test_its_step_is_the_one_kalman_flies() -> None:
    assert tracker.AIM_STEP_KM == STEP_KM
