"""The ``heading-ref`` sensor: a hull-fixed magnetometer resolved into NED by a heading reference with an error."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.core import S_HEADING_DRIFT, S_HEADING_OFFSET
from geomagnav.envs.sensor import body_from_ned, get_sensor
from geomagnav.envs.sensor.heading_reference import DRIFT_FRACTION
from geomagnav.field import FieldGrid


def _pair(grid: FieldGrid, n: int, noise: str = "none", **heading: float) -> tuple[NavCore, NavCore]:
    """A ned core and a heading-ref core of the same seed and noise."""
    ned = NavCore(n, NavConfig(sensor="ned").replace(noise=noise), grid, autoreset=False)
    ref = NavCore(n, NavConfig(sensor="heading-ref", **heading).replace(noise=noise), grid, autoreset=False)
    return ned, ref


def test_with_no_error_the_reading_is_neds_exactly(grid: FieldGrid) -> None:
    """Error 0, no noise: observations 0-5 and rewards are ned's bit for bit (cos 0 and sin 0 are exactly 1
    and 0), and observation 6 is the true heading (whole flights by mpsc:
    tests/agents/test_navigators_heading_reference.py)."""
    ned, ref = _pair(grid, 16)
    a, b = ned.reset(seed=3), ref.reset(seed=3)
    assert a.shape == (16, 6) and b.shape == (16, 7)
    np.testing.assert_array_equal(b[:, :6], a)
    for act in np.random.default_rng(0).uniform(-1, 1, (40, 16, 2)):
        (oa, ra, *_), (ob, rb, *_) = ned.step(act), ref.step(act)
        np.testing.assert_array_equal(ob[:, :6], oa)
        np.testing.assert_array_equal(rb, ra)
        np.testing.assert_array_equal(ob[:, 6], ref.heading.astype(np.float32))


@pytest.mark.parametrize("noise", ["100", "rm3100"])
def test_noise_is_drawn_per_body_axis_from_neds_stream(grid: FieldGrid, noise: str) -> None:
    """With noise the reading is the hull's body-axis draw resolved into NED (RM3100's σ per body axis), from
    the same stream as ned's: tasks, headings and the noise's size are ned's, its axes the hull's."""
    ned, ref = _pair(grid, 4000, noise)
    ned.reset(seed=5)
    ref.reset(seed=5)
    act = np.zeros((4000, 2))
    oa, ob = ned.step(act)[0], ref.step(act)[0]
    np.testing.assert_array_equal(ned.pos, ref.pos)
    da, db = oa[:, :3] - ned.true_field(), ob[:, :3] - ref.true_field()
    np.testing.assert_allclose(np.linalg.norm(db, axis=1), np.linalg.norm(da, axis=1), rtol=1e-4)  # one rotation
    sigma = np.asarray(ref.config.noise.sigma_nT)
    body = body_from_ned(db, ref.heading)
    # 4000 draws: a sample σ is within 5 % of the true one (its standard error ~1.1 %)
    np.testing.assert_allclose(body.std(axis=0), sigma, rtol=0.05)


def test_the_error_turns_the_reading_and_the_observed_heading(grid: FieldGrid) -> None:
    """1° of error: X, Y turned by ε as the hull's reading resolved by φ + ε; Z and the target untouched."""
    ref = NavCore(64, NavConfig(sensor="heading-ref", heading_error_deg=1.0), grid, autoreset=False)
    ref.reset(seed=1)
    obs = ref.step(np.random.default_rng(1).uniform(-1, 1, (64, 2)))[0].astype(np.float64)
    eps, b = ref.heading_error(), ref.true_field()
    assert np.abs(eps).max() > 0
    turned = np.column_stack([b[:, 0] * np.cos(eps) - b[:, 1] * np.sin(eps),
                              b[:, 0] * np.sin(eps) + b[:, 1] * np.cos(eps), b[:, 2]])
    # the hull's view: the true NED field in body axes of φ, resolved back by the observed φ + ε
    hull = body_from_ned(body_from_ned(b, ref.heading), -(ref.heading + eps))
    np.testing.assert_allclose(turned, hull, atol=1e-6)  # float64, two orders of rotation
    np.testing.assert_allclose(obs[:, :3], turned, rtol=0, atol=0.01)  # float32 observations of ~50,000 nT
    wrapped = (ref.heading + eps + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(obs[:, 6], wrapped, atol=1e-6)
    np.testing.assert_array_equal(obs[:, 3:6], ref.bt.astype(np.float32))


def test_the_error_is_an_offset_and_a_gauss_markov_drift_over_distance(grid: FieldGrid) -> None:
    """σ = 1°: the offset 1σ 1°, the drift stationary 1σ 0.5° and, after a 4 km step, correlated
    exp(-4 / 100) with itself; 20,000 vehicles (standard errors ~0.5 % on σ, ~0.001 on ρ)."""
    n = 20_000
    ref = NavCore(n, NavConfig(sensor="heading-ref", heading_error_deg=1.0), grid, autoreset=False)
    ref.reset(seed=2)
    offset0, drift0 = ref.state[:, S_HEADING_OFFSET].copy(), ref.state[:, S_HEADING_DRIFT].copy()
    assert math.degrees(offset0.std()) == pytest.approx(1.0, rel=0.03)
    assert math.degrees(drift0.std()) == pytest.approx(DRIFT_FRACTION, rel=0.03)
    ref.step(np.zeros((n, 2)))  # a1 = 0: 4 km
    drift1 = ref.state[:, S_HEADING_DRIFT]
    np.testing.assert_array_equal(ref.state[:, S_HEADING_OFFSET], offset0)  # the offset holds over the episode
    assert np.corrcoef(drift0, drift1)[0, 1] == pytest.approx(math.exp(-4.0 / 100.0), abs=0.005)
    assert math.degrees(drift1.std()) == pytest.approx(DRIFT_FRACTION, rel=0.03)  # stationary


def test_the_error_comes_from_a_stream_of_its_own(grid: FieldGrid) -> None:
    """Tasks, initial headings and the flown paths are ned's for the same seed and actions, with any error."""
    ned, ref = _pair(grid, 32, heading_error_deg=3.0)
    ned.reset(seed=7)
    ref.reset(seed=7)
    for act in np.random.default_rng(3).uniform(-1, 1, (20, 32, 2)):
        _, ra, *_ = ned.step(act)
        _, rb, *_ = ref.step(act)
        np.testing.assert_array_equal(ref.pos, ned.pos)
        np.testing.assert_array_equal(rb, ra)  # the reward reads the true field, not the reading


def test_a_checkpoint_continues_the_error_exactly(grid: FieldGrid) -> None:
    cfg = NavConfig(sensor="heading-ref", heading_error_deg=0.5).replace(noise=100)
    a, b = NavCore(8, cfg, grid), NavCore(8, cfg, grid)
    a.reset(seed=4)
    actions = np.random.default_rng(4).uniform(-1, 1, (30, 8, 2))
    for act in actions[:10]:
        a.step(act)
    b.set_state(a.get_state())
    for act in actions[10:]:
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])


def test_a_heading_error_needs_a_heading_reference() -> None:
    with pytest.raises(ValueError, match=r"needs a sensor with a heading reference \(heading-ref\), not ned"):
        NavConfig(heading_error_deg=0.3)
    for bad in (-0.1, 31.0, float("nan")):
        with pytest.raises(ValueError, match="heading error must be a number of degrees from 0 to 30"):
            NavConfig(sensor="heading-ref", heading_error_deg=bad)
    with pytest.raises(ValueError, match="heading_drift_km must be a positive"):
        NavConfig(sensor="heading-ref", heading_drift_km=0.0)


def test_stored_envs_record_the_error_only_for_a_heading_reference() -> None:
    ned = NavConfig().as_dict()
    assert "heading_error_deg" not in ned and "heading_error_deg" not in NavConfig().env_record()
    ref = NavConfig(sensor="heading-ref", heading_error_deg=0.3)
    assert ref.as_dict()["heading_error_deg"] == 0.3 and ref.env_record()["heading_error_deg"] == 0.3
    assert NavConfig(**ref.as_dict() | {"grid": ref.grid, "noise": ref.noise}) == ref


def test_the_gym_env_observes_seven_numbers_under_a_heading_reference(grid: FieldGrid) -> None:
    env = gym.make("GeoMagNav-v0", grid=grid, sensor="heading-ref")
    assert env.observation_space.shape == (7,)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.array([0.3, 0.0], dtype=np.float32))
    assert get_sensor("heading-ref").obs_dim == 7 and get_sensor("ned").obs_dim == 6
