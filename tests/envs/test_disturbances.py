"""Disturbances of the measurement (issue 17): the external variation's models by hand, what the env
measures with them, the sensor bias and its frame, and what they leave alone (arrival, reward, draws)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.config import stored_disturbances
from geomagnav.envs.core import N_STATE, S_ONSET, S_T0
from geomagnav.envs.external import (
    geomagnetic_latitude,
    quiet_variation,
    storm_axes,
    storm_dst,
    storm_variation,
)
from geomagnav.envs.sensor import body_from_ned, ned_from_body, parse_bias
from geomagnav.field import FieldGrid

LUANDA, LOBITO = (-8.8383, 13.2344), (-12.3644, 13.5364)
H = 3600.0


def _task(grid: FieldGrid) -> tuple[np.ndarray, np.ndarray]:
    start = np.array(grid.region.to_plane(*LUANDA), dtype=float)[None]
    target = np.array(grid.region.to_plane(*LOBITO), dtype=float)[None]
    return start, target


def _straight(core: NavCore) -> np.ndarray:
    """The straight-to-target action of every vehicle, from the truth (the same whatever is measured)."""
    d = core.target - core.pos
    turn = (np.arctan2(d[:, 1], d[:, 0]) - core.heading + math.pi) % (2 * math.pi) - math.pi
    return np.column_stack([turn / math.pi, np.zeros(core.num_envs)])


# ---------------------------------------------------------------------------- the models by hand
def test_quiet_variation_by_hand() -> None:
    """ΔX = 30 cos λ cos 3λ cos² φ, ΔY = −15 cos λ sin 3λ sin 2φ, ΔZ = −20 cos λ sin 3λ cos² φ (nT),
    φ = π (LT − 11.5 h) / 14 h, LT = UT + lon / 15°."""
    noon = 11.5 * H  # the vortex centre at longitude 0
    np.testing.assert_allclose(quiet_variation(0.0, 0.0, noon), [30.0, 0.0, 0.0], atol=1e-9)
    c45 = math.cos(math.radians(45))
    np.testing.assert_allclose(quiet_variation(45.0, 0.0, noon), [30 * c45 * -c45, 0.0, -20 * c45 * c45], atol=1e-9)
    np.testing.assert_allclose(quiet_variation(30.0, 0.0, noon), [0.0, 0.0, -20 * math.cos(math.radians(30))],
                               atol=1e-9)  # on the focus X does not vary
    # the paper's region, 10°S 15°E: 8 LT is 7 UT (φ = −π/4: cos² φ = 1/2, sin 2φ = −1), 15 LT is 14 UT
    c10 = math.cos(math.radians(10))
    np.testing.assert_allclose(quiet_variation(-10.0, 15.0, 7 * H),
                               [30 * c10 * math.cos(math.radians(-30)) / 2, -15 * c10 * 0.5, 20 * c10 * 0.5 / 2],
                               atol=1e-9)
    np.testing.assert_allclose(quiet_variation(-10.0, 15.0, 14 * H)[1], 15 * c10 * 0.5, atol=1e-9)
    np.testing.assert_allclose(quiet_variation(-10.0, 15.0, 86_400 + 14 * H), quiet_variation(-10.0, 15.0, 14 * H))
    # night: the baseline; 18.5 LT ends the day window
    assert np.all(quiet_variation([-10.0, 45.0], [0.0, 0.0], [2 * H, 18.5 * H]) == 0.0)
    # X reverses across the focus; Y swings east in the northern morning, west in the afternoon, reversed south
    assert quiet_variation(20.0, 0.0, noon)[0] > 10 and quiet_variation(40.0, 0.0, noon)[0] < -5
    assert quiet_variation(-20.0, 0.0, noon)[0] > 10 and quiet_variation(-40.0, 0.0, noon)[0] < -5
    morning, afternoon = quiet_variation([35.0, -35.0], 0.0, 8 * H), quiet_variation([35.0, -35.0], 0.0, 15 * H)
    assert morning[0, 1] > 5 and afternoon[0, 1] < -5 and morning[1, 1] < -5 and afternoon[1, 1] > 5
    # Z near noon: up (negative) under the northern vortex, down under the southern one
    assert quiet_variation(30.0, 0.0, noon)[2] < -10 < 10 < quiet_variation(-30.0, 0.0, noon)[2]


def test_storm_model_by_hand() -> None:
    """D: 0 before the onset, +20 nT for 3 h, a half-cosine to −150 nT over 6 h, then −150 e^(−t/12 h)."""
    assert storm_dst(-0.1) == 0.0 and storm_dst(0.0) == 20.0 and storm_dst(2.9) == 20.0
    assert storm_dst(3.0 + 3.0) == pytest.approx(20.0 + (-150.0 - 20.0) / 2)
    assert storm_dst(9.0) == pytest.approx(-150.0)
    assert storm_dst(9.0 + 12.0) == pytest.approx(-150.0 / math.e)
    assert storm_dst(9.0 + 48.0) == pytest.approx(-150.0 * math.exp(-4.0))
    # the IGRF-14 2025 dipole: the north geomagnetic pole at 80.79°N, 72.76°W
    assert geomagnetic_latitude(80.79, -72.76) == pytest.approx(90.0, abs=0.01)
    assert geomagnetic_latitude(-80.79, 180 - 72.76) == pytest.approx(-90.0, abs=0.01)
    assert geomagnetic_latitude(-10.0, 15.0) == pytest.approx(-9.51, abs=0.01)
    # horizontal part D cos λm along the local magnetic north (declination D0), down part −0.362 D sin λm
    lat_m = math.radians(float(geomagnetic_latitude(-10.0, 15.0)))
    dec = math.radians(-4.0)
    expected = -150.0 * np.array([math.cos(lat_m) * math.cos(dec), math.cos(lat_m) * math.sin(dec),
                                  -(1 - 2 * 0.27) / 1.27 * math.sin(lat_m)])
    np.testing.assert_allclose(storm_variation(9 * H, -10.0, 15.0, dec), expected, rtol=1e-12)
    assert expected[2] == pytest.approx(-8.98, abs=0.01)  # the storm's minimum adds −9 nT to Z there
    np.testing.assert_allclose(np.hypot(*storm_axes(0.0, 0.0, dec)[:2]),
                               math.cos(math.radians(float(geomagnetic_latitude(0.0, 0.0)))))
    assert storm_variation(np.array([-H, 0.5 * H]), 0.0, 0.0, 0.0).shape == (2, 3)


# ---------------------------------------------------------------------------- what the env measures
def test_the_measurement_is_the_static_field_plus_the_variation_at_the_time_flown(grid: FieldGrid) -> None:
    """No noise: obs − static field = quiet (+ storm) at the start's latitude and longitude, at
    t0 + path · 1000 / speed, at reset, after every step and at the stop inside the last step."""
    for external in ("quiet", "storm"):
        cfg = NavConfig(external=external, speed_m_s=2.5)
        core = NavCore(1, cfg, grid, autoreset=False)
        start, target = _task(grid)
        obs = core.reset(seed=4, starts=start, targets=target)
        t0, onset = core.state[0, S_T0], core.state[0, S_ONSET]
        straight_s = float(np.linalg.norm(target - start)) * 1000 / 2.5
        assert 0 <= t0 < 86_400 and (onset == 0 if external == "quiet" else -9 * H <= onset <= straight_s - 9 * H)
        lat0, lon0 = LUANDA
        b0 = grid.value(*start[0])
        seen = []
        for _ in range(200):
            elapsed = core.path[0] * 1000 / 2.5
            expected = quiet_variation(lat0, lon0, t0 + elapsed)
            if external == "storm":
                expected = expected + storm_variation(elapsed - onset, lat0, lon0, math.atan2(b0[1], b0[0]))
            np.testing.assert_allclose(obs[0, :3] - core.true_field()[0], expected, atol=0.01)
            np.testing.assert_allclose(core.disturbance()["external"][0], expected, atol=1e-6)
            assert core.disturbance()["t_utc_s"][0] == pytest.approx((t0 + elapsed) % 86_400)
            seen.append(np.abs(expected).max())
            obs, _, terminated, truncated, info = core.step(_straight(core))
            if terminated[0] or truncated[0]:
                break
        assert info["success"][0]
        elapsed = core.path[0] * 1000 / 2.5  # the path to the stop inside the last step
        expected = quiet_variation(lat0, lon0, t0 + elapsed)
        if external == "storm":
            expected = expected + storm_variation(elapsed - onset, lat0, lon0, math.atan2(b0[1], b0[0]))
        np.testing.assert_allclose(obs[0, :3] - core.true_field()[0], expected, atol=0.01)
        assert core.path[0] * 1000 / 2.5 > 40 * H and max(seen) > 10  # a ~400 km flight spans days


def test_a_storm_changes_the_measurement_but_not_the_arrival(grid: FieldGrid) -> None:
    """Same task, same actions: the positions, arrival, steps and rewards are those of the undisturbed env;
    only the measurement differs (the success test reads the static field along the step)."""
    start, target = _task(grid)
    runs = {}
    for name, cfg in (("none", NavConfig()), ("storm", NavConfig(external="storm", bias_nT=(200.0, 200.0, 200.0))),
                      ("noisy storm", NavConfig(external="storm", sensor="strapdown").replace(noise=100))):
        core = NavCore(8, cfg, grid, autoreset=False)
        obs = [core.reset(seed=11, starts=np.repeat(start, 8, 0), targets=np.repeat(target, 8, 0))]
        pos, rewards, ends = [], [], []
        while core.active.any():
            o, r, _, _, info = core.step(_straight(core))
            obs.append(o)
            pos.append(core.pos.copy())
            rewards.append(r)
            ends.append(info["success"].copy())
        if name == "noisy storm":  # another sensor: a different stream, the same arrival test
            assert np.logical_or.reduce(ends).all()
            continue
        runs[name] = np.array(obs), np.array(pos), np.array(rewards), np.array(ends)
    (o0, p0, r0, e0), (o1, p1, r1, e1) = runs["none"], runs["storm"]
    np.testing.assert_array_equal(p0, p1)
    np.testing.assert_array_equal(r0, r1)
    np.testing.assert_array_equal(e0, e1)
    assert e0.any(axis=0).all()  # every vehicle arrived
    assert np.abs(o1[:, :, :3] - o0[:, :, :3]).max() > 150  # bias + storm: hundreds of nT in the reading
    np.testing.assert_array_equal(o1[:, :, 3:], o0[:, :, 3:])  # the target signature stays the static field


# ---------------------------------------------------------------------------- the bias
def test_the_bias_is_constant_in_an_episode_and_its_signs_are_drawn_per_episode(grid: FieldGrid) -> None:
    core = NavCore(64, NavConfig(bias_nT=(100.0, 200.0, 50.0), max_steps=30), grid)  # short episodes
    obs = core.reset(seed=2)
    rng = np.random.default_rng(0)
    bias = obs[:, :3] - core.true_field()
    np.testing.assert_allclose(np.abs(bias), np.broadcast_to([100.0, 200.0, 50.0], bias.shape), atol=0.01)
    signs = np.sign(bias)
    assert ((signs > 0).mean(axis=0) > 0.25).all() and ((signs < 0).mean(axis=0) > 0.25).all()
    episode = np.zeros(64, dtype=int)
    first = bias.copy()
    for _ in range(40):
        obs, _, terminated, truncated, _ = core.step(rng.uniform(-0.3, 0.3, (64, 2)))
        done = terminated | truncated
        now = obs[:, :3] - core.true_field()
        same = (episode == 0) & ~done
        np.testing.assert_allclose(now[same], first[same], atol=0.01)  # constant within the first episode
        episode += done
    again = np.flatnonzero(episode > 0)
    assert len(again) == 64
    later = obs[again, :3] - core.true_field()[again]
    np.testing.assert_allclose(np.abs(later), np.broadcast_to([100.0, 200.0, 50.0], later.shape), atol=0.01)
    assert (np.sign(later) != np.sign(first[again])).any(axis=1).mean() > 0.5  # new signs in new episodes


def test_the_strapdown_bias_lives_in_body_axes(grid: FieldGrid) -> None:
    """Strapdown: the reading is the static field in body axes plus a constant body bias, so the bias seen
    in NED turns with the heading; measured at two headings on the real field."""
    start, target = _task(grid)
    core = NavCore(1, NavConfig(sensor="strapdown", bias_nT=(300.0, 300.0, 100.0)), grid, autoreset=False)
    obs = core.reset(seed=5, starts=start, targets=target)
    readings = []
    for turn in (0.0, 0.5):  # the second step turns by 90°
        body_bias = obs[0, :3] - body_from_ned(core.true_field()[0], core.heading[0])
        np.testing.assert_allclose(np.abs(body_bias), [300.0, 300.0, 100.0], atol=0.01)
        readings.append((core.heading[0], body_bias, ned_from_body(obs[0, :3], core.heading[0]) - core.true_field()[0]))
        obs, *_ = core.step(np.array([[turn, 0.0]]))
    (h0, body0, ned0), (h1, body1, _) = readings[0], readings[1]
    np.testing.assert_allclose(body0, body1, atol=0.01)  # the same in body axes
    assert abs(h1 - h0) == pytest.approx(0.0, abs=1e-12)  # the first step flew straight on
    body2 = obs[0, :3] - body_from_ned(core.true_field()[0], core.heading[0])
    np.testing.assert_allclose(body2, body0, atol=0.01)
    ned2 = ned_from_body(obs[0, :3], core.heading[0]) - core.true_field()[0]
    np.testing.assert_allclose(ned2[:2], [-ned0[1], ned0[0]], atol=0.02)  # turned by +90° with the hull
    # under ned the same bias stays put in NED
    core = NavCore(1, NavConfig(bias_nT=(300.0, 300.0, 100.0)), grid, autoreset=False)
    obs = core.reset(seed=5, starts=start, targets=target)
    first = obs[0, :3] - core.true_field()[0]
    obs, *_ = core.step(np.array([[0.5, 0.0]]))
    np.testing.assert_allclose(obs[0, :3] - core.true_field()[0], first, atol=0.01)


def test_bias_specs() -> None:
    assert parse_bias("200") == (200.0,) * 3 and parse_bias("1,2,3") == (1.0, 2.0, 3.0)
    assert parse_bias(None) == (0.0,) * 3 and parse_bias(7) == (7.0,) * 3
    assert NavConfig(bias_nT=[1, 2, 3]).bias_nT == (1.0, 2.0, 3.0)  # a stored env's list
    for bad in ("x", "1,2", "-5", "nan", "1e40", "1,2,3,4"):
        with pytest.raises(ValueError, match="bias"):
            parse_bias(bad)


# ---------------------------------------------------------------------------- draws, determinism, checkpoints
def test_disturbed_runs_are_seeded_and_paired_with_the_undisturbed_ones(grid: FieldGrid) -> None:
    """Same seed: the same tasks, headings and noise draws, step for step, with and without disturbances
    (they draw from a stream of their own), through episode ends and restarts."""
    cfg = NavConfig(external="storm", bias_nT=(50.0, 50.0, 50.0), max_steps=25).replace(noise=100)
    a, b = NavCore(16, cfg, grid), NavCore(16, cfg, grid)
    plain = NavCore(16, NavConfig(max_steps=25).replace(noise=100), grid)
    oa, ob, op = a.reset(seed=9), b.reset(seed=9), plain.reset(seed=9)
    np.testing.assert_array_equal(oa, ob)
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (60, 16, 2))
    for act in actions:
        np.testing.assert_array_equal(a.pos, plain.pos)
        np.testing.assert_array_equal(a.heading, plain.heading)
        disturbance = a.disturbance()
        np.testing.assert_allclose(oa[:, :3] - op[:, :3], disturbance["external"] + disturbance["bias"], atol=0.02)
        oa, ob, op = a.step(act)[0], b.step(act)[0], plain.step(act)[0]
        np.testing.assert_array_equal(oa, ob)
    assert plain.np_random.bit_generator.state == a.np_random.bit_generator.state
    c = NavCore(16, cfg, grid)
    c.reset(seed=10)
    assert not np.array_equal(c.state[:, S_T0], a.state[:, S_T0])


def test_checkpoint_round_trip_keeps_the_disturbances(grid: FieldGrid) -> None:
    cfg = NavConfig(external="storm", bias_nT=(100.0, 20.0, 5.0)).replace(noise=100)
    a = NavCore(8, cfg, grid)
    a.reset(seed=3)
    rng = np.random.default_rng(4)
    for _ in range(40):
        a.step(rng.uniform(-0.5, 0.5, (8, 2)))
    saved = a.get_state()
    actions = rng.uniform(-0.5, 0.5, (80, 8, 2))
    expected = [a.step(act)[0] for act in actions]  # episodes end and restart: new times, onsets, biases
    b = NavCore(8, cfg, grid)
    b.reset(seed=99)
    b.set_state(saved)
    for act, obs in zip(actions, expected, strict=True):
        np.testing.assert_array_equal(b.step(act)[0], obs)
    # an older geomagnav's state (fewer columns: before the disturbances) is refused in one line
    old = {**saved, "state": saved["state"][:, :20]}
    with pytest.raises(ValueError, match=rf"^saved core state has shape \(8, 20\), expected \(8, {N_STATE}\)$"):
        NavCore(8, NavConfig(), grid).set_state(old)


def test_config_records_the_disturbances() -> None:
    cfg = NavConfig(external="quiet", speed_m_s=1.5, bias_nT=(200.0, 200.0, 200.0))
    stored = json.loads(json.dumps(cfg.as_dict()))
    assert (stored["external"], stored["speed_m_s"], stored["bias_nT"]) == ("quiet", 1.5, [200.0] * 3)
    assert cfg.env_record()["external"] == "quiet" and cfg.env_record()["bias_nT"] == [200.0] * 3
    assert NavConfig().replace(**stored_disturbances(stored)) == NavConfig(external="quiet", speed_m_s=1.5,
                                                                           bias_nT=(200.0,) * 3)
    # the env of a sensor without a heading reference leaves it out: an exact reference
    assert stored_disturbances(json.loads(json.dumps(NavConfig().as_dict()))) == {
        "external": "none", "speed_m_s": 2.0, "bias_nT": (0.0, 0.0, 0.0), "heading_error_deg": 0.0,
        "heading_drift_km": 100.0}
    assert not NavConfig().disturbed and NavConfig(bias_nT=(0.0, 0.0, 1.0)).disturbed and cfg.disturbed
    for bad, match in (({"external": "foo"}, "external"), ({"speed_m_s": 0.0}, "speed"),
                       ({"speed_m_s": float("nan")}, "speed"), ({"speed_m_s": 1e6}, "speed"),
                       ({"bias_nT": (1.0, -1.0, 0.0)}, "bias")):
        with pytest.raises(ValueError, match=match):
            NavConfig(**bad)  # type: ignore[arg-type]
