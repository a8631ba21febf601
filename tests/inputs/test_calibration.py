"""The in-flight hard-iron filter: it separates a body-fixed bias from the field once the vehicle turns."""

from __future__ import annotations

import numpy as np

from geomagnav.envs.sensor import body_from_ned
from geomagnav.inputs.calibration import bias_estimate, bias_sigma, empty_state, hard_iron_step

B0 = np.array([27000.0, -3000.0, -21000.0])  # NED at the start, nT
G = np.array([[6.0, 1.5], [-0.8, 2.4], [4.0, -3.0]])  # ∂(X, Y, Z)/∂(n, e), nT/km
BIAS = np.array([180.0, -240.0, 0.0])  # forward, right, down
START_HEADING = 0.7  # rad from grid north, unknown to the filter


def fly(actions: list[tuple[float, float]], noise_nT: float = 0.0, seed: int = 0,
        bias: np.ndarray = BIAS) -> tuple[np.ndarray, np.ndarray]:
    """Feed the filter the strapdown readings of a vehicle flying ``actions`` (the env's kinematics) on a
    linear field; the bias estimates (T, 2) and the filter's σ (T, 2) after every reading."""
    rng = np.random.default_rng(seed)
    state = empty_state(1)
    pos, heading = np.zeros(2), START_HEADING
    previous = np.zeros((1, 2))
    estimates, sigmas = [], []
    for k, a in enumerate([*actions, (0.0, 0.0)]):
        body = body_from_ned(B0 + G @ pos, heading) + bias + rng.normal(0.0, noise_nT, 3)
        obs = np.concatenate([body, [27500.0, -2900.0, -20500.0]])[None]
        calibrated = hard_iron_step(state, obs, previous, np.array([k == 0]))
        np.testing.assert_array_equal(calibrated[:, 2:], obs[:, 2:])
        estimates.append(bias_estimate(state)[0])
        np.testing.assert_allclose(calibrated[0, :2], obs[0, :2] - estimates[-1], atol=1e-9)  # float64, ~1e4 nT
        sigmas.append(bias_sigma(state)[0])
        previous = np.array([a])
        heading += np.pi * a[0]
        pos = pos + (4.0 + a[1]) * np.array([np.cos(heading), np.sin(heading)])
    return np.array(estimates), np.array(sigmas)


SWING = [(2 / 3, -1.0)] * 3  # three turns of 120° at 3 km: back at the start


def test_a_turn_separates_the_bias_from_the_field_without_noise() -> None:
    """The filter assumes 100 nT of noise (it is not told the sensor's), so a clean reading is weighed
    as such: 3 % of the bias off after the swing (4 readings at 3 headings), closing in after it."""
    est, sigma = fly(SWING + [(0.0, 0.0)] * 5)
    assert np.abs(est[3] - BIAS[:2]).max() < 10.0
    assert np.abs(est[-1] - BIAS[:2]).max() < 3.0
    assert sigma[-1].max() < 0.1 * sigma[0].max()  # its prior, 1,000 nT


def test_flying_straight_cannot_tell_the_bias_from_the_field() -> None:
    """At one heading the bias is one more constant of the field: the estimate keeps to its prior (0)."""
    est, _ = fly([(0.0, 0.0)] * 10)
    assert np.abs(est).max() < 0.1 * np.abs(BIAS).max()


def test_under_100_nT_noise_the_estimate_is_within_its_own_error() -> None:
    weave = [(0.2, -1.0), (0.0, -1.0), (-0.2, -1.0), (0.0, -1.0)] * 15
    errors, sigmas = [], []
    for seed in range(20):
        est, sigma = fly(SWING + weave, noise_nT=100.0, seed=seed)
        errors.append(est[-1] - BIAS[:2])
        sigmas.append(sigma[-1])
    rms, sigma = np.sqrt(np.mean(np.square(errors), axis=0)), np.mean(sigmas, axis=0)
    assert (rms < 40.0).all()  # of a 300 nT bias
    assert (rms < 2.0 * sigma).all() and (rms > 0.5 * sigma).all()  # it knows how sure it is


def test_a_fresh_row_forgets_its_episode() -> None:
    rng = np.random.default_rng(3)
    obs = rng.normal(20000.0, 500.0, (12, 2, 6))
    actions = rng.uniform(-1.0, 1.0, (12, 2, 2))
    state, alone = empty_state(2), empty_state(1)
    for t in range(12):
        fresh = np.array([t == 0, t in (0, 5)])
        both = hard_iron_step(state, obs[t], actions[t - 1], fresh)
        if t >= 5:
            mine = hard_iron_step(alone, obs[t, 1:], actions[t - 1, 1:], np.array([t == 5]))
            np.testing.assert_array_equal(both[1:], mine)
            np.testing.assert_array_equal(state[1:], alone)
