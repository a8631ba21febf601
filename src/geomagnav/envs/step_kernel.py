"""The step of the batched core as one numba kernel over the vehicles: the kinematics, the measurement,
the success test of eq. (6) and the reward, for every vehicle of every region in one call.

NumPy alone needs ~70 small array operations a step, which costs ~50 µs for a single vehicle and misses
both the single-env and the batched speed targets. :class:`~geomagnav.envs.core.NavCore` gives the
semantics; :mod:`geomagnav.envs.layout` the packed arrays' columns.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from geomagnav.envs.guidance import mpsc_displacement, wrap_angle
from geomagnav.envs.layout import (
    O_BAD_ACTION,
    O_SUCCESS,
    O_TERMINATED,
    O_TRUNCATED,
    P_ABSOLUTE,
    P_ALPHA,
    P_BETA,
    P_BIASED,
    P_BOX,
    P_DRIFT_KM,
    P_DRIFT_SIGMA,
    P_E0,
    P_EXTERNAL,
    P_INV_H,
    P_MAX_STEPS,
    P_MAX_TURN,
    P_MEASURE,
    P_N0,
    P_R_GOAL,
    P_STEP_HALF,
    P_STEP_MID,
    P_SUCCESS_TRUE,
    P_ZETA,
    S_B,
    S_BT,
    S_D_PREV,
    S_DIST,
    S_E,
    S_HEADING,
    S_HEADING_DRIFT,
    S_HEADING_OFFSET,
    S_INV_D,
    S_N,
    S_PATH,
    S_REGION,
    S_RETURN,
    S_STEPS,
    S_TE,
    S_TN,
)
from geomagnav.envs.measurement import disturb, measured_field, write_obs
from geomagnav.envs.sensor import MEASURE_NED, MEASURE_REFERENCED
from geomagnav.field.grid import N_CHANNELS, interp_point


@numba.njit(cache=True)
def normalized_distance(bt: np.ndarray, b: np.ndarray, inv_d: np.ndarray) -> float:
    """The normalized geomagnetic distance of eq. (6) from the field ``b`` to the signature ``bt``
    (``inv_d``: 1 / its per-component denominators)."""
    s = 0.0
    for i in range(3):
        r = (bt[i] - b[i]) * inv_d[i]
        s += r * r
    return math.sqrt(s)


@numba.njit(cache=True)
def segment_min_distance(b0: np.ndarray, b1: np.ndarray, bt: np.ndarray, inv_d: np.ndarray) -> tuple[float, float]:
    """Smallest normalized distance to ``bt`` along a step whose field goes linearly from b0 to b1.

    Returns (d_min, t*) with t* in [0, 1] the fraction of the step where it is reached. Over a
    3-5 km step the main field is linear to ~0.1 nT, so this is the minimum a magnetometer
    sampling continuously along the step would see.
    """
    num = 0.0
    den = 0.0
    for i in range(3):
        wa = (b1[i] - b0[i]) * inv_d[i]
        num += (bt[i] - b0[i]) * inv_d[i] * wa
        den += wa * wa
    t = min(max(num / den, 0.0), 1.0) if den > 0.0 else 1.0
    s = 0.0
    for i in range(3):
        r = (bt[i] - b0[i] - t * (b1[i] - b0[i])) * inv_d[i]
        s += r * r
    return math.sqrt(s), t


@numba.njit(cache=True)
def step_kernel(nodes, params, actions, active, noise, drift_noise, state, obs, reward, out):  # pragma: no cover
    """Advance every active vehicle by one action; see :class:`~geomagnav.envs.core.NavCore` for the semantics.

    ``nodes`` (R, NI, NJ, C): the grids of the R regions (NaN-padded to one shape); ``params`` (R, N_PARAMS);
    ``drift_noise`` (N,): standard normal draws of the heading reference's drift (zeros without one)."""
    buf = np.empty(N_CHANNELS)
    meas = np.empty(3)
    db = np.empty(3)
    p = params[0]
    absolute_turn, success_on_true = p[P_ABSOLUTE] > 0, p[P_SUCCESS_TRUE] > 0
    measure = p[P_MEASURE]
    hull_fixed = measure != MEASURE_NED
    disturbed = p[P_EXTERNAL] > 0 or p[P_BIASED] > 0
    drifting = measure == MEASURE_REFERENCED and p[P_DRIFT_SIGMA] > 0
    for k in range(state.shape[0]):
        if not (np.isfinite(actions[k, 0]) and np.isfinite(actions[k, 1])):
            out[0, O_BAD_ACTION] = True
            return
    for k in range(state.shape[0]):
        s = state[k]
        reward[k] = 0.0
        out[k, O_TERMINATED] = False
        out[k, O_TRUNCATED] = False
        out[k, O_SUCCESS] = False
        if not active[k]:
            continue
        a0 = min(max(actions[k, 0], -1.0), 1.0)
        a1 = min(max(actions[k, 1], -1.0), 1.0)
        psi = p[P_MAX_TURN] * a0
        phi = wrap_angle(psi if absolute_turn else s[S_HEADING] + psi)
        length = p[P_STEP_MID] + p[P_STEP_HALF] * a1
        n_prev, e_prev = s[S_N], s[S_E]
        s[S_N] += length * math.cos(phi)
        s[S_E] += length * math.sin(phi)
        s[S_HEADING] = phi
        s[S_PATH] += length
        s[S_STEPS] += 1.0
        s[S_DIST] = math.hypot(s[S_TN] - s[S_N], s[S_TE] - s[S_E])
        if drifting:  # Gauss-Markov over the distance flown (geomagnav.envs.sensor.heading_reference)
            rho = math.exp(-length / p[P_DRIFT_KM])
            innovation = math.sqrt(1.0 - rho * rho) * p[P_DRIFT_SIGMA] * drift_noise[k]
            s[S_HEADING_DRIFT] = rho * s[S_HEADING_DRIFT] + innovation
        r = int(s[S_REGION])  # the grid and box of the vehicle's region; the other constants are shared
        # a NaN lat/lon is padding beyond the region's own grid: off the grid as much as past its edge
        on_grid = (interp_point(nodes[r], params[r, P_N0], params[r, P_E0], params[r, P_INV_H], s[S_N], s[S_E], 0,
                                N_CHANNELS, buf)
                   and not math.isnan(buf[9]))
        inside = (on_grid and params[r, P_BOX] <= buf[9] <= params[r, P_BOX + 1]
                  and params[r, P_BOX + 2] <= buf[10] <= params[r, P_BOX + 3])
        if not on_grid:  # only reachable with a grid margin smaller than a step
            buf[:] = 0.0
        measured_field(meas, buf, noise[k], phi, hull_fixed)
        if disturbed:  # at the time of the step's end; db is free until the reward below
            disturb(meas, s, p, hull_fixed, db)
        bt, inv_d, b_prev = s[S_BT:S_BT + 3], s[S_INV_D:S_INV_D + 3], s[S_B:S_B + 3]
        d_true = normalized_distance(bt, buf, inv_d)
        if success_on_true:
            d_test, t_hit = segment_min_distance(b_prev, buf, bt, inv_d)
        else:
            d_test, t_hit = normalized_distance(bt, meas, inv_d), 1.0
        if d_test < p[P_ZETA] and (inside or t_hit < 1.0):
            if t_hit < 1.0:  # the signature was met inside this step: the vehicle stops there
                s[S_N] = n_prev + t_hit * (s[S_N] - n_prev)
                s[S_E] = e_prev + t_hit * (s[S_E] - e_prev)
                s[S_PATH] -= (1.0 - t_hit) * length
                s[S_DIST] = math.hypot(s[S_TN] - s[S_N], s[S_TE] - s[S_E])
                for i in range(3):
                    buf[i] = b_prev[i] + t_hit * (buf[i] - b_prev[i])
                measured_field(meas, buf, noise[k], phi, hull_fixed)
                if disturbed:  # at the time the vehicle reached the stop (its path just shortened)
                    disturb(meas, s, p, hull_fixed, db)
            out[k, O_SUCCESS] = True
            out[k, O_TERMINATED] = True
            r = p[P_R_GOAL]
        else:
            for i in range(3):
                db[i] = bt[i] - buf[i]
            dn, de = mpsc_displacement(buf[3:9], db, inv_d)
            heading_term = 0.0 if math.isnan(dn) else math.pi / 4 - abs(wrap_angle(phi - math.atan2(de, dn)))
            r = p[P_ALPHA] * (s[S_D_PREV] - d_true) + p[P_BETA] * heading_term
            if not inside:
                out[k, O_TERMINATED] = True
            elif s[S_STEPS] >= p[P_MAX_STEPS]:
                out[k, O_TRUNCATED] = True
        s[S_D_PREV] = d_true
        for i in range(3):
            b_prev[i] = buf[i]
        reward[k] = r
        s[S_RETURN] += r
        write_obs(obs[k], meas, bt, phi, measure, s[S_HEADING_OFFSET] + s[S_HEADING_DRIFT])
