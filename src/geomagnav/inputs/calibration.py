"""In-flight hard-iron calibration of a strapdown magnetometer: a navigator-side Kalman filter.

A hard-iron bias b (magnetized parts of the vehicle, ``NavConfig.bias_nT``) is constant in body axes:
the strapdown reading is m = Rᵀ(φ) B + b + ε (:mod:`geomagnav.envs.sensor`). Rotated by the vehicle's
own dead-reckoned heading ψ̂ (its own turns summed from an unknown initial heading φ₀, as the field
estimator does, :mod:`geomagnav.inputs.estimator`), the horizontal reading is

    y_k = R(ψ̂_k) m_h,k = B(p̂_k) + R(ψ̂_k) b_h + ε,

with B the horizontal field in the own frame (the NED one turned by −φ₀) at the dead-reckoned position
p̂_k. The field moves with the position, the bias with the heading: turning tells them apart. The
filter tracks the field at the vehicle, its gradient and the bias,

| state | meaning | unit | process noise a step |
|---|---|---|---|
| 0–1 | B_n, B_e at the vehicle, own frame | nT | ``Q_FIELD_NT`` (the linear model's error over a step) |
| 2–5 | ∂B_n/∂n, ∂B_n/∂e, ∂B_e/∂n, ∂B_e/∂e | nT/km | ``Q_GRADIENT_NT_KM`` (the gradient changes along the track) |
| 6–7 | b_fwd, b_right | nT | none: the bias is constant |

predicting B ← B + G Δp̂ at every move and updating with y (2 values, noise ``SIGMA_NT`` on each:
the rotation keeps an isotropic σ). The priors are wide (``PRIOR_*``); the first reading sets B.
Before the vehicle has turned, the bias and the field are one offset and the filter leaves it to the
field (the bias prior is the narrower); a turn of 90° or more separates them. The calibrated reading is
m − b̂ on the two horizontal axes.

**The vertical bias is not observable** by a level vehicle: b_down adds to Z whatever the heading or
position, so it is one more constant in an unknown field, and a navigator that knows only the
target's signature cannot tell it from a Z the field does not have (measured in docs/environment.md:
200 nT on the down axis alone stops every navigator). It needs a calibration with the vehicle tilted
(before the mission, as real compasses are swung); this filter leaves it alone.

State of a vehicle (``STATE_DIM`` floats): own heading ψ̂, position p̂ (km), x (8), P (8×8). One
compiled loop over the vehicles (:func:`hard_iron_step`), O(1) per step.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from geomagnav.envs.guidance import wrap_angle
from geomagnav.inputs.estimator import MAX_TURN_RAD, STEP_KM

SIGMA_NT = 100.0
Q_FIELD_NT = 1.0
Q_GRADIENT_NT_KM = 0.05
PRIOR_FIELD_NT = 1e4
PRIOR_GRADIENT_NT_KM = 30.0
PRIOR_BIAS_NT = 1000.0

S_HEADING, S_N, S_E = 0, 1, 2
S_X = 3  # 8: the filter's mean
S_P = S_X + 8  # 64: its covariance, row-major
STATE_DIM = S_P + 64
BIAS = slice(S_X + 6, S_X + 8)


def empty_state(n: int) -> np.ndarray:
    """Calibration state of ``n`` vehicles (reset at their first reading)."""
    return np.zeros((n, STATE_DIM))


def _params() -> np.ndarray:
    lo, hi = STEP_KM
    return np.array([MAX_TURN_RAD, (lo + hi) / 2, (hi - lo) / 2, SIGMA_NT ** 2, Q_FIELD_NT ** 2,
                     Q_GRADIENT_NT_KM ** 2, PRIOR_FIELD_NT ** 2, PRIOR_GRADIENT_NT_KM ** 2, PRIOR_BIAS_NT ** 2])


PARAMS = _params()


@numba.njit(cache=True)
def hard_iron_kernel(state, obs, action, fresh, p, out):  # pragma: no cover - compiled
    """One filter step of every vehicle: dead-reckon ``action`` (the move since the last reading; not
    for ``fresh`` rows, which restart), predict, update with the body reading ``obs[:, :2]``; ``out``:
    the observations with the estimated bias taken off the two horizontal axes. One compiled loop, as
    it runs within a single vehicle's 30 µs decision."""
    x = np.empty(8)
    pm = np.empty((8, 8))
    ph0 = np.empty(8)
    ph1 = np.empty(8)
    for k in range(state.shape[0]):
        st = state[k]
        if fresh[k]:  # the own frame starts on the vehicle's heading, at the prior
            st[:] = 0.0
            st[S_X] = obs[k, 0]
            st[S_X + 1] = obs[k, 1]
            for i in range(8):
                st[S_P + 9 * i] = p[6] if i < 2 else (p[7] if i < 6 else p[8])
        for i in range(8):
            x[i] = st[S_X + i]
            for j in range(8):
                pm[i, j] = st[S_P + 8 * i + j]
        if not fresh[k]:  # dead-reckon the move, as the env flies it; x <- F x, P <- F P Fᵀ + Q
            a0 = min(max(action[k, 0], -1.0), 1.0)
            a1 = min(max(action[k, 1], -1.0), 1.0)
            st[S_HEADING] = wrap_angle(st[S_HEADING] + p[0] * a0)
            length = p[1] + p[2] * a1
            dn, de = length * math.cos(st[S_HEADING]), length * math.sin(st[S_HEADING])
            st[S_N] += dn
            st[S_E] += de
            x[0] += x[2] * dn + x[3] * de  # F adds G Δp to B (rows 0, 1)
            x[1] += x[4] * dn + x[5] * de
            for j in range(8):  # rows: F P
                pm[0, j] += dn * pm[2, j] + de * pm[3, j]
                pm[1, j] += dn * pm[4, j] + de * pm[5, j]
            for i in range(8):  # columns: (F P) Fᵀ
                pm[i, 0] += dn * pm[i, 2] + de * pm[i, 3]
                pm[i, 1] += dn * pm[i, 4] + de * pm[i, 5]
            for i in range(2):
                pm[i, i] += p[4]
            for i in range(2, 6):
                pm[i, i] += p[5]
        c, s = math.cos(st[S_HEADING]), math.sin(st[S_HEADING])
        y0 = obs[k, 0] * c - obs[k, 1] * s  # the reading in the own frame
        y1 = obs[k, 0] * s + obs[k, 1] * c
        # measurement rows h0 = e0 + c e6 − s e7, h1 = e1 + s e6 + c e7; ph = P hᵀ
        for i in range(8):
            ph0[i] = pm[i, 0] + c * pm[i, 6] - s * pm[i, 7]
            ph1[i] = pm[i, 1] + s * pm[i, 6] + c * pm[i, 7]
        s00 = ph0[0] + c * ph0[6] - s * ph0[7] + p[3]
        s01 = ph0[1] + s * ph0[6] + c * ph0[7]
        s11 = ph1[1] + s * ph1[6] + c * ph1[7] + p[3]
        det = s00 * s11 - s01 * s01
        r0 = y0 - (x[0] + c * x[6] - s * x[7])
        r1 = y1 - (x[1] + s * x[6] + c * x[7])
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        for i in range(8):  # K = P Hᵀ S⁻¹
            k0 = ph0[i] * i00 + ph1[i] * i01
            k1 = ph0[i] * i01 + ph1[i] * i11
            x[i] += k0 * r0 + k1 * r1
            for j in range(8):
                pm[i, j] -= k0 * ph0[j] + k1 * ph1[j]
        for i in range(8):
            st[S_X + i] = x[i]
            for j in range(i, 8):  # kept symmetric
                v = 0.5 * (pm[i, j] + pm[j, i])
                st[S_P + 8 * i + j] = v
                st[S_P + 8 * j + i] = v
        for c in range(6):
            out[k, c] = obs[k, c]
        out[k, 0] -= x[6]
        out[k, 1] -= x[7]


def hard_iron_step(state: np.ndarray, obs: np.ndarray, previous_action: np.ndarray, fresh: np.ndarray) -> np.ndarray:
    """Advance the calibration of N vehicles by one reading; the observations (N, 6) with the estimated
    bias taken off the horizontal reading (the target's signature untouched).

    ``state`` (N, :data:`STATE_DIM`), updated in place; ``obs`` (N, 6) strapdown observations;
    ``previous_action`` (N, 2) the action taken since the last reading (ignored for ``fresh`` rows);
    ``fresh`` (N,) bool: the episode begins with this reading.
    """
    obs = np.ascontiguousarray(obs, dtype=np.float64)
    out = np.empty_like(obs)
    hard_iron_kernel(state, obs, np.ascontiguousarray(previous_action, dtype=np.float64),
                     np.asarray(fresh, dtype=np.bool_), PARAMS, out)
    return out


def bias_estimate(state: np.ndarray) -> np.ndarray:
    """The filter's bias estimate (N, 2) nT in (forward, right)."""
    return state[:, BIAS].copy()


def bias_sigma(state: np.ndarray) -> np.ndarray:
    """The filter's own standard deviation (N, 2) of its bias estimate, nT."""
    diag = state[:, S_P:].reshape(-1, 8, 8)[:, [6, 7], [6, 7]]
    return np.sqrt(np.maximum(diag, 0.0))
