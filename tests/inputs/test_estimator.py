"""The navigator's own field estimator: by hand on a linear field, equal in training and at evaluation."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.ppo_lstm.checkpoint import from_safe, to_safe
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.guidance import mpsc_displacement
from geomagnav.field import FieldGrid
from geomagnav.inputs.env import InputEnv
from geomagnav.inputs.estimator import (
    FORGETTING,
    LONG_FIT,
    MIN_SPREAD_KM,
    N_EST_FEATURES,
    N_UNCERTAINTY_FEATURES,
    PER_FIT,
    empty_state,
    estimator_step,
    fit_summary,
    residual_rms,
)
from geomagnav.inputs.features import N_ESTIMATOR_INPUTS, N_UNCERTAINTY_INPUTS
from geomagnav.inputs.kinds import INPUT_KINDS

G_TRUE = np.array([[7.6, 1.0], [0.3, 0.5], [4.3, -0.8]])  # nT/km, ∂(X, Y, Z)/∂(n, e), like the region's
B0 = np.array([20000.0, -1000.0, -22000.0])


def _fly_linear_field(n: int, steps: int, sigma: float, seed: int, uncertainty: bool = False) -> dict[str, Any]:
    """Vehicles with unknown initial headings fly random actions through B = B0 + G p (+ noise)."""
    rng = np.random.default_rng(seed)
    h0 = rng.uniform(-np.pi, np.pi, n)
    target = B0 + np.array([400.0, 30.0, 200.0])
    state, pos, heading, action = empty_state(n), np.zeros((n, 2)), h0.copy(), np.zeros((n, 2))
    for j in range(steps):
        b = B0 + pos @ G_TRUE.T + sigma * rng.standard_normal((n, 3))
        obs = np.concatenate([b, np.broadcast_to(target, (n, 3))], axis=1)
        features = estimator_step(state, obs, action, np.full(n, j == 0), uncertainty=uncertainty)
        action = rng.uniform(-1, 1, (n, 2))
        heading = heading + np.pi * action[:, 0]
        pos = pos + (4.0 + action[:, 1])[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    # The last action is not flown yet: the estimate refers to the position before it.
    last = pos - (4.0 + action[:, 1])[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    return {"state": state, "features": features, "h0": h0, "pos": last, "target": target,
            "heading": heading - np.pi * action[:, 0], "first": B0}


def _own_frame_gradient(h0: float) -> np.ndarray:
    """G in a frame rotated by the initial heading h0: p_true = R(h0) p_own."""
    c, s = np.cos(h0), np.sin(h0)
    return G_TRUE @ np.array([[c, -s], [s, c]])


def test_estimator_recovers_a_linear_field_exactly_without_noise() -> None:
    run = _fly_linear_field(n=5, steps=25, sigma=0.0, seed=0)
    for fit in (0, 1):
        g, b_hat = fit_summary(run["state"], fit)
        for k in range(5):
            np.testing.assert_allclose(g[k], _own_frame_gradient(run["h0"][k]), atol=1e-8)
            np.testing.assert_allclose(b_hat[k], B0 + run["pos"][k] @ G_TRUE.T, atol=1e-7)
    f = run["features"]
    for k in range(5):
        g_own = _own_frame_gradient(run["h0"][k])
        b_now = B0 + run["pos"][k] @ G_TRUE.T
        inv_d = 1.0 / np.maximum(np.abs(run["target"] - run["first"]), 100.0)
        dn, de = mpsc_displacement(g_own.reshape(6), run["target"] - b_now, inv_d)
        own_heading = run["heading"][k] - run["h0"][k]
        rel = np.arctan2(de, dn) - own_heading
        np.testing.assert_allclose(f[k, 0:3], run["target"] - b_now, atol=1e-6)  # B_t − B̂
        np.testing.assert_allclose(f[k, 3:5], [np.cos(rel), np.sin(rel)], atol=1e-8)
        np.testing.assert_allclose(f[k, 5], np.log1p(np.hypot(dn, de)), atol=1e-8)
        ahead = dn * np.cos(own_heading) + de * np.sin(own_heading)
        np.testing.assert_allclose(f[k, 6], np.clip(ahead, -50, 50), atol=1e-6)
        assert f[k, 8] > 1.0 and f[k, 9] < 1e-3  # well spread; no residual on an exact linear field
        np.testing.assert_allclose(f[k, 20], 24 / 400)


def test_estimator_averages_noise_with_its_long_memory() -> None:
    """σ = 100 nT per axis, 300 random steps (fit positions spread ~6-14 km): the long fit (λ = 0.99,
    ~100 steps) recovers G within 25 % (median over vehicles; the expected error is
    σ / (spread √n_eff) ≈ 1 nT/km per entry), B̂ within 40 nT (median; one measurement is off by
    ~170 nT), and its residual RMS reads the sensor's σ within 10 %."""
    run = _fly_linear_field(n=16, steps=300, sigma=100.0, seed=1)
    g, b_hat = fit_summary(run["state"], 1)
    g_err = [np.linalg.norm(g[k] - _own_frame_gradient(run["h0"][k])) / np.linalg.norm(G_TRUE) for k in range(16)]
    b_err = [np.linalg.norm(b_hat[k] - (B0 + run["pos"][k] @ G_TRUE.T)) for k in range(16)]
    assert np.median(g_err) < 0.25 and max(g_err) < 0.6, g_err
    assert np.median(b_err) < 40.0 and max(b_err) < 100.0, b_err
    assert np.all(np.abs(run["features"][:, 19] - 100.0) < 10.0)


def test_uncertainty_features_by_hand_on_an_exact_linear_field() -> None:
    """No noise: the unweighted target estimate is exact (G is the fit's, exact), its ellipse is the one of
    the residual floor alone (``RESIDUAL_FLOOR_NT``): small, with the axes' ratio of GᵀG's eigenvalues, and
    the major axis is G's weak direction, relative to the own heading."""
    run = _fly_linear_field(n=4, steps=25, sigma=0.0, seed=3, uncertainty=True)
    f = run["features"]
    assert f.shape == (4, N_UNCERTAINTY_FEATURES)
    for k in range(4):
        g_own = _own_frame_gradient(run["h0"][k])
        b_now = B0 + run["pos"][k] @ G_TRUE.T
        dn, de = np.linalg.lstsq(g_own, run["target"] - b_now, rcond=None)[0]
        own_heading = run["heading"][k] - run["h0"][k]
        rel = np.arctan2(de, dn) - own_heading
        lam, v = np.linalg.eigh(g_own.T @ g_own)  # ascending: v[:, 0] is the weak direction
        axis = np.arctan2(v[1, 0], v[0, 0]) - own_heading
        for o in (N_EST_FEATURES, N_EST_FEATURES + 7):  # the same for both fits on an exact field
            np.testing.assert_allclose(f[k, o:o + 3], [np.cos(rel), np.sin(rel), np.log1p(np.hypot(dn, de))],
                                       atol=1e-6)
            major, minor = np.expm1(f[k, o + 3:o + 5].astype(np.float64))
            assert 0 < minor < major < 1.0  # km: 0.1 nT of residual over gradients of nT/km
            # float32 features of log(1 + σ) with σ ~ 0.01-0.1 km: a relative 1e-4 of the ratio
            np.testing.assert_allclose(major / minor, np.sqrt(lam[1] / lam[0]), rtol=1e-4)
            np.testing.assert_allclose(f[k, o + 5:o + 7], [np.cos(2 * axis), np.sin(2 * axis)], atol=1e-6)
    narrow = _fly_linear_field(n=4, steps=25, sigma=0.0, seed=3)["features"]
    np.testing.assert_array_equal(f[:, :N_EST_FEATURES], narrow)  # the 21 do not change


def test_uncertainty_ellipse_is_of_the_size_of_the_actual_errors() -> None:
    """σ = 100 nT, 300 random steps on a linear field: the long fit's major-axis σ is within a factor
    of 3 of the RMS error of its target estimate along that axis (over 64 vehicles); the minor axis is
    the smaller one, as G's weak direction (0.3–0.5 nT/km here) is 10 times weaker than its strong one."""
    run = _fly_linear_field(n=64, steps=300, sigma=100.0, seed=4, uncertainty=True)
    f, o = run["features"], N_EST_FEATURES + 7
    own_heading = run["heading"] - run["h0"]
    err_major, sigma_major, sigma_minor = [], np.expm1(f[:, o + 3]), np.expm1(f[:, o + 4])
    for k in range(64):
        b_now = B0 + run["pos"][k] @ G_TRUE.T
        true = np.linalg.lstsq(_own_frame_gradient(run["h0"][k]), run["target"] - b_now, rcond=None)[0]
        bearing = np.arctan2(f[k, o + 1], f[k, o]) + own_heading[k]
        est = np.expm1(f[k, o + 2]) * np.array([np.cos(bearing), np.sin(bearing)])
        axis = 0.5 * np.arctan2(f[k, o + 6], f[k, o + 5]) + own_heading[k]
        err_major.append((est - true) @ np.array([np.cos(axis), np.sin(axis)]))
    rms_major = np.sqrt(np.mean(np.square(err_major)))
    assert 1 / 3 < np.median(sigma_major) / rms_major < 3, (np.median(sigma_major), rms_major)
    assert np.all(sigma_minor < sigma_major)


def test_estimator_features_are_zero_while_ill_conditioned() -> None:
    obs = np.array([[100.0, 10.0, -50.0, 130.0, 5.0, -40.0]])
    state = empty_state(1)
    f = estimator_step(state, obs, np.zeros((1, 2)), np.array([True]))
    assert f.shape == (1, N_EST_FEATURES)
    np.testing.assert_allclose(f[0, 0:3], [30.0, -5.0, 10.0])  # B_t − B_j until the fit is possible
    np.testing.assert_allclose(f[0, 3:10], 0.0)
    for _ in range(5):  # straight ahead: the positions lie on a line, the fit stays ill-conditioned
        f = estimator_step(state, obs, np.zeros((1, 2)), np.array([False]))
    np.testing.assert_allclose(f[0, 3:8], 0.0)


def _fly(turns: np.ndarray, error_nT: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Readings of a linear field plus ``error_nT`` (K, 3) along a track of 4 km steps turning by
    ``turns`` (K,) rad: the estimator's state, its last features and the own positions (K, 2) km."""
    g = np.array([[3.0, -1.0], [0.5, 2.0], [-4.0, 1.5]])  # nT/km
    state, pos, heading, out = empty_state(1), np.zeros(2), 0.0, None
    positions = []
    for k, (turn, err) in enumerate(zip(turns, error_nT, strict=True)):
        if k:
            heading += turn
            pos = pos + 4.0 * np.array([np.cos(heading), np.sin(heading)])
        obs = np.concatenate([30000.0 + g @ pos + err, [30500.0, 100.0, -20000.0]])[None]
        action = np.array([[turn / np.pi, 0.0]])  # the turn that led to this reading, a 4 km step
        out = estimator_step(state, obs, action, np.array([k == 0]))
        positions.append(pos)
    return state, out, np.array(positions)


def test_the_residual_is_read_along_a_straight_track() -> None:
    """Flying straight the positions lie on a line and feature 9 is 0, but the residual exists: it equals
    an independent weighted least-squares fit of each component along the track (intercept and slope,
    weights λ^age of the long fit), and it is zero on a clean sensor."""
    k = 9
    error = np.zeros((k, 3))
    error[:, 0] = 40.0 * (-1.0) ** np.arange(k)
    error[:, 2] = np.linspace(-30.0, 30.0, k) ** 2 / 10.0  # curved: not absorbed by the slope
    state, out, pos = _fly(np.zeros(k), error)
    assert out[0, PER_FIT + 9] == 0.0  # the 2-D fit does not exist
    w = FORGETTING[LONG_FIT] ** np.arange(k - 1, -1, -1)
    basis = np.column_stack([np.ones(k), pos[:, 0]])
    fitted = basis @ np.linalg.lstsq(basis * np.sqrt(w)[:, None], error * np.sqrt(w)[:, None], rcond=None)[0]
    n_eff = w.sum() ** 2 / (w ** 2).sum()
    expected = np.sqrt((w[:, None] * (error - fitted) ** 2).sum() / w.sum() / 3.0 * n_eff / (n_eff - 2.0))
    np.testing.assert_allclose(residual_rms(state), [expected], rtol=1e-6)
    clean, _, _ = _fly(np.zeros(k), np.zeros((k, 3)))
    assert residual_rms(clean)[0] < 1e-4


def test_the_residual_of_a_nearly_straight_track_fits_across_it_too() -> None:
    """Turning by 0.03 rad a step the positions spread ~0.2 km across the track, under MIN_SPREAD_KM: feature
    9 is 0, but the field is fitted along both axes — on a clean sensor the residual is zero (a fit along
    the line alone would leave the field's change across it, nT), on a noisy one it equals an independent
    weighted least-squares fit with intercept and both slopes."""
    k = 6
    turns = np.r_[0.0, np.full(k - 1, 0.03)]
    clean, out, pos = _fly(turns, np.zeros((k, 3)))
    spread = np.linalg.eigvalsh(np.cov(pos.T, aweights=FORGETTING[LONG_FIT] ** np.arange(k - 1, -1, -1), bias=True))
    assert 1e-3 < np.sqrt(spread[0]) < MIN_SPREAD_KM and out[0, PER_FIT + 9] == 0.0
    assert residual_rms(clean)[0] < 1e-6
    error = np.random.default_rng(5).normal(0.0, 3.0, (k, 3))
    state, _, _ = _fly(turns, error)
    w = FORGETTING[LONG_FIT] ** np.arange(k - 1, -1, -1)
    basis = np.column_stack([np.ones(k), pos])
    fitted = basis @ np.linalg.lstsq(basis * np.sqrt(w)[:, None], error * np.sqrt(w)[:, None], rcond=None)[0]
    n_eff = w.sum() ** 2 / (w ** 2).sum()
    expected = np.sqrt((w[:, None] * (error - fitted) ** 2).sum() / w.sum() / 3.0 * n_eff / (n_eff - 3.0))
    np.testing.assert_allclose(residual_rms(state), [expected], rtol=1e-6)


def test_the_residual_is_feature_9_where_the_fit_is_sound() -> None:
    rng = np.random.default_rng(3)
    state, out, _ = _fly(np.full(12, np.pi / 4), rng.normal(0.0, 100.0, (12, 3)))
    assert out[0, PER_FIT + 9] > 0.0
    np.testing.assert_allclose(residual_rms(state), out[:, PER_FIT + 9], rtol=1e-9)  # NumPy's and the kernel's, float64


class _Recorder:
    """A stand-in policy: records its inputs and plays a fixed action sequence."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions, self.inputs, self.t = actions, [], 0

    def predict(self, x: np.ndarray, state: Any, starts: np.ndarray, deterministic: bool = True) -> tuple:
        self.inputs.append(x.copy())
        self.t += 1
        return self.actions[self.t - 1], None


@pytest.mark.parametrize("inputs", list(INPUT_KINDS))
def test_training_wrapper_and_navigator_compute_the_same_features(grid: FieldGrid, inputs: str) -> None:
    """Same inputs in training (:class:`InputEnv`) and at evaluation (:class:`LearnedNavigator`), for
    every registered kind, across episode restarts; the privileged heading inputs are cos, sin of the
    core's true heading."""
    n, steps = 3, 14
    kind = INPUT_KINDS[inputs]
    sensor = kind.sensor_names()[0]  # ned where it reads ned; heading-ref for a kind that reads its heading
    core = NavCore(n, NavConfig(max_steps=6, sensor=sensor).replace(noise=100), grid)
    env = InputEnv(core, inputs)
    actions = np.random.default_rng(2).uniform(-1.2, 1.2, (steps, n, 2)).astype(np.float32)
    recorder = _Recorder(np.clip(actions, -1, 1))
    nav = LearnedNavigator("ppo-lstm", recorder, inputs, sensor)
    nav.bind(core)
    feats = env.reset(seed=4)
    assert feats.shape == (n, kind.width) and feats.dtype == np.float32
    state, starts, restarts = None, np.ones(n, dtype=bool), 0
    for t in range(steps):
        _, state = nav.predict(core.obs.astype(np.float32), state, starts)  # what the env returned
        np.testing.assert_array_equal(recorder.inputs[t], feats)
        if kind.privileged or kind.reads_heading:  # an exact reference observes the true heading (as float32)
            np.testing.assert_allclose(feats[:, -2:], np.column_stack([np.cos(core.heading), np.sin(core.heading)]),
                                       atol=1e-6)
        feats, _, terminated, truncated, _ = env.step(np.clip(actions[t], -1, 1))
        starts = terminated | truncated
        restarts += int(starts.sum())
    assert restarts > 0  # the comparison crossed episode boundaries
    assert (nav.name == "ppo-lstm-heading-oracle") == kind.privileged


def test_heading_oracle_inputs_refuse_to_run_unbound() -> None:
    recorder = _Recorder(np.zeros((1, 1, 2), np.float32))
    nav = LearnedNavigator("ppo-lstm", recorder, "estimator-uncertainty-heading-oracle")
    with pytest.raises(RuntimeError, match="bind it"):
        nav.predict(np.zeros((1, 6)))


def test_wrapper_state_round_trips_through_a_checkpoint(grid: FieldGrid) -> None:
    config = NavConfig(max_steps=7).replace(noise=100)
    a = InputEnv(NavCore(4, config, grid), "estimator-features")
    a.reset(seed=5)
    actions = np.random.default_rng(3).uniform(-1, 1, (30, 4, 2))
    for act in actions[:12]:
        a.step(act)
    saved = from_safe(to_safe(a.get_state()))  # as the trainer's checkpoint stores it
    b = InputEnv(NavCore(4, config, grid), "estimator-features")
    b.reset(seed=11)
    b.set_state(saved)
    for act in actions[12:]:
        fa, _, _, _, ia = a.step(act)
        fb, _, _, _, ib = b.step(act)
        np.testing.assert_array_equal(fa, fb)
        np.testing.assert_array_equal(ia["final_obs"], ib["final_obs"])


def test_a_twin_fed_the_same_readings_has_the_same_inputs_and_one_fed_rounded_ones_moves_a_little(
        grid: FieldGrid) -> None:
    """The twin runs the same kernels on the same numbers: equal bit for bit; readings moved by a relative 1e-7
    move its inputs, across episode restarts, by far less than the inputs' own spread."""
    config = NavConfig(max_steps=7).replace(noise=100)
    actions = np.random.default_rng(3).uniform(-1, 1, (20, 4, 2))
    same = InputEnv(NavCore(4, config, grid), "estimator-features", twin=lambda obs: obs)
    signs = np.random.default_rng(0)
    rounded = InputEnv(NavCore(4, config, grid), "estimator-features",
                       twin=lambda obs: obs * (1.0 + 1e-7 * signs.choice([-1.0, 1.0], size=obs.shape)))
    x, y = same.reset(seed=5), rounded.reset(seed=5)
    moves = []
    for act in actions:
        np.testing.assert_array_equal(same.twin_inputs, x)
        moves.append(rounded.twin_inputs - y)
        x, y = same.step(act)[0], rounded.step(act)[0]
    moves = np.abs(np.stack(moves))
    assert moves.max() > 0 and np.isfinite(moves).all()
    assert np.percentile(moves, 90) < 1e-3 * np.std(np.stack([x, y]))  # rounding, not another flight


def test_wrapper_refuses_other_kinematics(grid: FieldGrid) -> None:
    with pytest.raises(ValueError, match="default kinematics"):
        InputEnv(NavCore(2, NavConfig(step_km=(2.0, 6.0)), grid), "estimator-features")


@pytest.mark.parametrize(("inputs", "width"), [("estimator-features", N_ESTIMATOR_INPUTS),
                                               ("estimator-uncertainty", N_UNCERTAINTY_INPUTS)])
def test_estimator_model_trains_reloads_and_exports(tmp_path: Path, grid: FieldGrid, inputs: str, width: int) -> None:
    import onnxruntime as ort

    from geomagnav.agents.export import export_onnx
    from geomagnav.agents.loading import load_learned_navigator
    from geomagnav.experiments.recipe import Recipe
    from geomagnav.experiments.train import train_ppo_lstm

    card = train_ppo_lstm(tmp_path, Recipe(timesteps=2048, seed=0, nav=NavConfig(max_steps=50), inputs=inputs),
                          progress=False)
    nav = load_learned_navigator("ppo-lstm", card)
    assert nav.inputs == inputs and nav.policy.torch_agent.obs_dim == width
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch's notes on the legacy exporter and LSTM batch sizes
        out = export_onnx(nav.policy.torch_agent, tmp_path / "m.onnx")  # the policy; the estimator runs outside
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    core = NavCore(3, NavConfig(max_steps=50), grid, autoreset=False)
    obs, state = core.reset(seed=0), None
    for t in range(10):
        action, state = nav.predict(obs, state, np.full(3, t == 0))
        assert np.all(np.isfinite(action)) and state.memory.estimator.shape == (3, empty_state(1).shape[1])
        obs, *_ = core.step(action)
    rng = np.random.default_rng(0)
    state, h, c = None, np.zeros((1, 3, 64), np.float32), np.zeros((1, 3, 64), np.float32)
    for _ in range(5):
        x = (rng.normal(0, 1, (3, width)) * 50).astype(np.float32)
        a_onnx, h, c = session.run(None, {"features": x, "h": h, "c": c})
        a_ref, state = nav.policy.predict(x, state, None, deterministic=True)
        np.testing.assert_allclose(a_onnx, a_ref, atol=1e-5)  # float32 kernels of two runtimes, h, c carried
