"""Input kinds by hand: the strapdown world kind's magnetic frame and heading."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.sensor import magnetic_frame
from geomagnav.field import FieldGrid
from geomagnav.inputs.env import InputEnv
from geomagnav.inputs.estimator import N_EST_FEATURES, PER_FIT_UNCERTAINTY, RESIDUAL_FLOOR_NT
from geomagnav.inputs.features import N_FEATURES
from geomagnav.inputs.kinds import INPUT_KINDS, InputOptions, input_kind


def test_magnetic_frame_by_hand() -> None:
    # H = 20000 nT pointing 10° east of north, the hull heading 40°: the sensor reads H cos 30°
    # forward and -H sin 30° to the right; the target's horizontal field is 3-4-5 (D_t = atan(4/3)).
    h, d, phi = 20000.0, np.radians(10.0), np.radians(40.0)
    obs = np.array([[h * np.cos(phi - d), -h * np.sin(phi - d), -15000.0, 3000.0, 4000.0, -14000.0]])
    heading = np.empty(1)
    frame = magnetic_frame(obs, heading)
    np.testing.assert_allclose(frame, [[h, 0.0, -15000.0, 5000.0, 0.0, -14000.0]])
    np.testing.assert_allclose(heading, [phi - d + np.arctan2(4000.0, 3000.0)])  # μ + D_t


def test_strapdown_world_knows_its_heading_up_to_the_declination(grid: FieldGrid) -> None:
    """Its dead-reckoned heading starts at μ₀ + D_t and follows the turns: within the declination
    difference (−0.4° to −6° over the paper's region, docs/learned.md) of the true heading."""
    kind = INPUT_KINDS["strapdown-world"]
    core = NavCore(16, NavConfig(sensor="strapdown", max_steps=50), grid)
    env = InputEnv(core, kind)
    x = env.reset(seed=1)
    assert x.shape == (16, kind.width)
    rng = np.random.default_rng(0)
    for _ in range(20):
        estimate = np.arctan2(x[:, -1], x[:, -2])
        assert np.all(np.abs(np.angle(np.exp(1j * (estimate - core.heading)))) < np.radians(5.6))
        x, *_ = env.step(rng.uniform(-1, 1, (16, 2)))
    raw = core.obs
    assert not np.any(np.isin(np.round(x, 1), np.round(raw[:, [0, 2, 3, 5]], 1)))  # no absolute magnitudes


def test_strapdown_worlds_compiled_features_are_navigator_features_of_the_magnetic_frame() -> None:
    """Its first 8 inputs are ``navigator-features`` 6–13 computed on the magnetic frame of the reading."""
    from geomagnav.inputs.features import navigator_features

    rng = np.random.default_rng(3)
    obs = rng.normal(0, 20000, (5, 6))
    previous = obs + rng.normal(0, 50, (5, 6))
    action, fresh = rng.uniform(-1.5, 1.5, (5, 2)), np.array([True, False, False, True, False])
    kind = INPUT_KINDS["strapdown-world"]
    state = kind.start(5)
    state.previous_obs[:] = previous
    x = kind.step(state, obs, action, fresh)
    expected = navigator_features(magnetic_frame(obs), magnetic_frame(previous), action, fresh)[:, 6:]
    np.testing.assert_array_equal(x[:, :8], expected)


def test_long_fit_column_holds_the_long_fits_features_in_every_estimator_kind(grid: FieldGrid) -> None:
    """``long_fit`` (what a noise-gated pair reads) points at the long fit's 10 features: the estimator's
    outputs 10-19 on the kind's own frame (NED, or the magnetic frame under strapdown)."""
    from geomagnav.inputs.estimator import empty_state, estimator_step

    rng = np.random.default_rng(3)
    for kind in INPUT_KINDS.values():
        if not kind.needs_estimator:
            assert kind.long_fit is None
            continue
        sensor = kind.sensor_names()[0]
        core = NavCore(8, NavConfig(sensor=sensor, max_steps=50).replace(noise="100"), grid)
        obs = core.reset(seed=2)
        memory, reference = kind.start(8), empty_state(8)
        fresh, action = np.ones(8, dtype=bool), np.zeros((8, 2))
        for _ in range(12):
            heading = core.heading.copy()
            x = kind.step(memory, obs, action, fresh, heading=heading)
            own = magnetic_frame(obs) if "body" in kind.readings else obs[:, :6]
            expected = estimator_step(reference, own, action, fresh, uncertainty=True,
                                      initial_heading=heading if kind.privileged or kind.reads_heading else None)
            # the kind's inputs are float32, the reference float64 (rtol ~100 float32 units; atol for the near-0 ones)
            np.testing.assert_allclose(x[:, kind.long_fit:kind.long_fit + 10], expected[:, 10:20], rtol=1e-5, atol=1e-3)
            action, fresh = rng.uniform(-1, 1, (8, 2)), np.zeros(8, dtype=bool)
            obs, *_ = core.step(action.astype(np.float32))


def _by_parts(kind_name: str, state, obs, action, fresh, active) -> np.ndarray:
    """What a kind's one compiled call must equal: its parts called one by one at the NumPy level."""
    from geomagnav.inputs.estimator import estimator_step, heading_features
    from geomagnav.inputs.features import navigator_features

    if kind_name == "strapdown-world":
        heading0 = np.empty(len(obs))
        own, prev = magnetic_frame(obs, heading0), magnetic_frame(state.previous_obs)
        est = estimator_step(state.estimator, own, action, fresh, active=active, uncertainty=True,
                             initial_heading=heading0)
        x = np.concatenate([navigator_features(own, prev, action, fresh)[:, 6:], est,
                            heading_features(state.estimator)], axis=1)
    else:
        est = estimator_step(state.estimator, obs, action, fresh, active=active,
                             uncertainty=kind_name != "estimator-features")
        x = np.concatenate([navigator_features(obs, state.previous_obs, action, fresh), est], axis=1)
        x = x[:, 6:] if kind_name == "ned-world" else x
    rows = slice(None) if active is None else active
    state.previous_obs[rows], state.previous_action[rows] = obs[rows], action[rows]
    return x.astype(np.float32)


def test_estimator_kinds_compiled_inputs_equal_their_parts_bit_for_bit() -> None:
    """The single-call kernels (a 30 µs decision budget) compute exactly the parts' numbers, for fresh,
    continuing and inactive rows, and leave the same memory. The parts are the same compiled functions,
    but for strapdown-world's heading cos, sin: libm's in the kernel, NumPy's own in ``heading_features``."""
    for name in ("estimator-features", "estimator-uncertainty", "ned-world", "strapdown-world"):
        kind, rng = INPUT_KINDS[name], np.random.default_rng(7)
        fast, slow = kind.start(6), kind.start(6)
        for t in range(40):
            obs = rng.normal(0, 30000, (6, 6))
            action = rng.uniform(-1.2, 1.2, (6, 2))
            fresh = np.ones(6, bool) if t == 0 else rng.random(6) < 0.15
            active = None if t % 3 else rng.random(6) < 0.7
            x = kind.step(fast, obs, action, fresh, active)
            expected = _by_parts(name, slow, obs, action, fresh, active)
            own = x.shape[1] - 2 if name == "strapdown-world" else x.shape[1]  # its last two: the heading's cos, sin
            np.testing.assert_array_equal(x[:, :own], expected[:, :own], err_msg=f"{name} step {t}")
            # two cos/sin implementations, each within a float64 unit: at most a float32 unit (6e-8) apart
            np.testing.assert_allclose(x[:, own:], expected[:, own:], rtol=0, atol=1e-6, err_msg=f"{name} step {t}")
            np.testing.assert_array_equal(fast.estimator, slow.estimator)


def test_a_residual_floor_scales_the_error_ellipse_and_nothing_else() -> None:
    """On an exact linear field a fit's residual is 0, so its error ellipse is the floor's alone: a floor 10×
    the default's gives axes 10× as long and every other input the same number, and the registered kind
    is left as it was."""
    b0, g = np.array([30000.0, -2000.0, 20000.0]), np.array([[3.0, 0.5], [-0.4, 0.35], [2.0, -4.0]])  # nT, nT/km
    default = INPUT_KINDS["estimator-uncertainty"]
    wide = input_kind("estimator-uncertainty", "ned", InputOptions(residual_floor_nT=10 * RESIDUAL_FLOOR_NT))
    assert default.options == InputOptions() and wide.options.to_card() == {"residual_floor_nT": 1.0}
    rng = np.random.default_rng(2)
    n, pos, heading = 4, np.zeros((4, 2)), rng.uniform(-np.pi, np.pi, 4)
    a, b = default.start(n), wide.start(n)
    action = np.zeros((n, 2))
    for t in range(20):
        obs = np.concatenate([b0 + pos @ g.T, np.broadcast_to(b0 + np.array([400.0, 30.0, 200.0]), (n, 3))], axis=1)
        x, y = default.step(a, obs, action, np.full(n, t == 0)), wide.step(b, obs, action, np.full(n, t == 0))
        action = rng.uniform(-1, 1, (n, 2))
        heading = heading + np.pi * action[:, 0]
        pos = pos + (4.0 + action[:, 1])[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    axes = [N_FEATURES + N_EST_FEATURES + o + c for o in (0, PER_FIT_UNCERTAINTY) for c in (3, 4)]
    others = np.setdiff1d(np.arange(default.width), axes)
    np.testing.assert_array_equal(x[:, others], y[:, others])
    # float32 features log(1 + σ), σ ~ 0.01-1 km: σ recovered to a relative ~1e-5
    np.testing.assert_allclose(np.expm1(y[:, axes].astype(float)) / np.expm1(x[:, axes].astype(float)), 10.0,
                               rtol=1e-4)


def test_input_options_from_a_card_refuse_what_they_do_not_know() -> None:
    assert InputOptions.from_card(None) == InputOptions() == InputOptions.from_card({})
    assert InputOptions.from_card({"residual_floor_nT": 2}).residual_floor_nT == 2.0
    assert InputOptions.from_card({"reach_km": 300}).to_card() == {"reach_km": 300.0}
    with pytest.raises(ValueError, match=r"unknown input option.*floor_nt"):
        InputOptions.from_card({"floor_nt": 1.0})
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="positive number of nT"):
            InputOptions.from_card({"residual_floor_nT": bad})
    for bad in (0.0, -5.0, float("nan")):
        with pytest.raises(ValueError, match="positive number of km"):
            InputOptions.from_card({"reach_km": bad})


def test_a_reach_levels_every_length_and_keeps_every_bearing(grid: FieldGrid) -> None:
    """Along a flight of ``strapdown-kalman`` inputs with a reach of 100 km: each target distance (a log(1 + r)
    input) is log(1 + r / (1 + r / 100 km)) of the same input without one, the weighted fits' ahead / right
    components shrink with it, every ellipse axis and the filter's aim are shorter than the reach, and the
    bearings, the ellipses' axis angles, the fits' residuals and what is left are the same numbers."""
    reach = 100.0
    plain, near = INPUT_KINDS["strapdown-kalman"], input_kind("strapdown-kalman", "strapdown",
                                                              InputOptions(reach_km=reach))
    core = NavCore(16, NavConfig(sensor="strapdown", max_steps=30), grid)
    obs = core.reset(seed=4).astype(np.float64)
    a, b = plain.start(16), near.start(16)
    rng = np.random.default_rng(5)
    action, fresh, beyond = np.zeros((16, 2)), np.ones(16, dtype=bool), 0
    # strapdown-kalman's columns (inputs.kinds): the fits' weighted targets at 8 + 5 and 18 + 5 (ahead, right
    # after them), the unweighted ones at 29 + 2 and 36 + 2 (their ellipse axes after them), the filter's aim
    # at 45-47, its d at 48-50 (distance last) and its ellipse axes at 51, 52
    distances, components = [13, 23, 31, 38, 50], [14, 15, 24, 25]
    shorter = [32, 33, 39, 40, 47, 51, 52]
    for _ in range(40):
        x = plain.step(a, obs, action, fresh).astype(np.float64)
        y = near.step(b, obs, action, fresh).astype(np.float64)
        r = np.expm1(x[:, distances])
        inside = r < 1e4  # the 10,000 km clip comes before the log
        # float32 inputs: a log within a float32 unit of its ~10 (2e-6)
        np.testing.assert_allclose(y[:, distances][inside], np.log1p(r / (1.0 + r / reach))[inside], rtol=2e-6,
                                   atol=2e-6)
        assert np.all(np.abs(y[:, components]) <= np.abs(x[:, components]) + 1e-5)
        assert np.all(y[:, shorter] < np.log1p(reach) + 1e-6)
        same = np.setdiff1d(np.arange(plain.width), distances + components + shorter + [45, 46])
        np.testing.assert_array_equal(y[:, same], x[:, same])
        beyond += int((r[inside] > reach).sum())
        action = rng.uniform(-1, 1, (16, 2)).astype(np.float32)
        obs, _, term, trunc, _ = core.step(action)  # episodes restart where they end (autoreset)
        obs, fresh = obs.astype(np.float64), term | trunc
    assert beyond > 100  # the flight did put targets beyond the reach


def test_ned_world_heading_is_the_heading_kind_without_its_absolute_magnitudes(grid: FieldGrid) -> None:
    """Under a heading reference, ``ned-world-heading`` is ``estimator-uncertainty-heading`` less its six
    absolute components (the same computation, so bit for bit), and it reads no other sensor."""
    world, home = INPUT_KINDS["ned-world-heading"], INPUT_KINDS["estimator-uncertainty-heading"]
    core = NavCore(8, NavConfig(sensor="heading-ref", max_steps=50, heading_error_deg=0.3), grid)
    obs = core.reset(seed=4)
    a, b = world.start(8), home.start(8)
    fresh, action, rng = np.ones(8, dtype=bool), np.zeros((8, 2)), np.random.default_rng(5)
    for _ in range(10):
        x, y = world.step(a, obs, action, fresh), home.step(b, obs, action, fresh)
        assert x.shape == (8, world.width) == (8, home.width - 6)
        np.testing.assert_array_equal(x, y[:, 6:])
        action, fresh = rng.uniform(-1, 1, (8, 2)), np.zeros(8, dtype=bool)
        obs, *_ = core.step(action.astype(np.float32))
    assert world.sensor_names() == ["heading-ref"]
    with pytest.raises(ValueError, match="read the heading-ref sensor, not ned"):
        input_kind("ned-world-heading", "ned")
