"""A Kalman filter of H, Z and their gradient at the vehicle, and where its linearization puts the target.

The map-free ``kalman`` navigator (:mod:`geomagnav.agents.classical.kalman`) steers by it, and the
``strapdown-kalman`` inputs (:mod:`.kinds`) show a student what it steers by, so that one compiled
filter serves both (a student of ``kalman`` then sees its teacher's aim rather than having to rebuild
it from a window fit, :mod:`.estimator`, whose gradient lies tens of steps behind the vehicle).

Per component c ∈ {H, Z} of the magnetic frame (:func:`geomagnav.envs.sensor.magnetic_frame`, where the
unknown declination drops out) the state is (c, ∂c/∂n̂, ∂c/∂ê) in the vehicle's own dead-reckoning
frame, predicted at every move by c ← c + ∇c · Δp̂ with a random-walk gradient and updated with the
reading; H and Z share one 3×3 covariance, as they are seen along the same moves. The target lies where
that linearization meets its signature, d = G⁻¹ (B_t − B̂), with covariance (uᵀ P u) G⁻¹ G⁻ᵀ, u = (1, d)
(the error of B̂ + G d, first order); the aim is d drawn back along that ellipse's major axis by up to
``MARGIN_SIGMA`` σ, so that the vehicle meets the target's line first (``filter-oracle``'s aim), and by
``MARGIN_CLEAR_SIGMA`` σ where the tracked ∇H and ∇Z lie more than ``CLEAR_DEG`` apart: there the two
components cross at a clear angle, the estimate is sound, and a long draw-back is only a detour.

| parameter | value | meaning |
|---|---|---|
| ``SIGMA_NT`` | 1 | reading noise the filter assumes (a clean sensor) |
| ``Q_FIELD_NT`` | 1 | process noise of H and Z a step: the linearization's error over a move |
| ``Q_GRADIENT_NT_KM`` | 0.05 | process noise of their gradient a step (it changes along the track) |
| ``PRIOR_GRADIENT_NT_KM`` | 20 | prior σ of the gradient at the first reading |
| ``MARGIN_SIGMA`` | 1 | the aim drawn back along the estimate's major axis, in σ |
| ``MARGIN_CLEAR_SIGMA`` | 0.5 | the same where ∇H and ∇Z lie more than ``CLEAR_DEG`` = 10° apart |
| ``LOOKAHEAD_KM`` | 300 | ``kalman``'s aim at most about this far along the major axis beyond the draw-back |

The two margins were chosen on the training regions (the selection set and the other 23,
:mod:`geomagnav.paper.validation` with and without ``--rest``; ``kalman`` before its lookahead, noise-free, SR
/ SPL %): one σ everywhere 91.0 / 78.1 and 92.2 / 81.4; half a σ everywhere 88.1 / 77.2 and 91.9 / 82.5; half
a σ beyond 5°, 10°, 15° or 20° 90.2 / 78.2 and 92.0 / 82.6, 91.0 / 78.6 and 92.2 / 82.4 (kept), 91.0 / 78.4
and 92.2 / 82.0, 91.0 / 78.3 and 92.2 / 81.7; a quarter beyond 10° 91.0 / 78.6 and 92.0 / 82.3.

Beyond the draw-back ``kalman``'s aim goes at most about ``LOOKAHEAD_KM`` further along the major axis
(what is left, r, becomes r / (1 + r / lookahead)): where ∇H and ∇Z are nearly parallel, d lies hundreds of
km along their unresolved direction, a float32 unit of the readings moves ‖d‖ and σ by a relative ~2e-3,
and the bearing of d − σ·u, a difference of two such lengths, moved ``kalman``'s heading command by a 90th
percentile of 1.6e-4 per step (``python -m geomagnav.experiments.sensitivity --agent kalman --sensor
strapdown``); with the lookahead 6.8e-5. The aim still points along the target's line toward d, only
closer. On the training regions (noise-free, SR / SPL %, :mod:`geomagnav.paper.validation` without and
with ``--rest``) no lookahead makes 91.0 / 78.6 and 92.2 / 82.4, 1,000 km 91.0 / 78.6 and 92.2 / 82.5,
300 km 91.0 / 78.3 and 92.2 / 82.0 (kept), 100 km 90.8 / 76.6 and 91.9 / 80.1, 30 km 90.6 / 73.3 and
91.2 / 75.9. The inputs' aim (:func:`aim_features`) has none: the shipped student was trained without it.

State of a vehicle (:data:`TRACK_DIM` floats): the mean (3 × 2, row-major: rows value, ∂/∂n̂, ∂/∂ê;
columns H, Z), the covariance (3 × 3) and the own position (km) of the last reading.

| aim features (:func:`aim_features`) | meaning | unit |
|---|---|---|
| 0, 1 | cos, sin of the aim's bearing relative to the own heading (drawn back ``MARGIN_SIGMA`` σ everywhere) | — |
| 2 | log(1 + ‖aim‖ / 1 km), clipped to 10,000 km | — |
| 3, 4 | cos, sin of d's bearing relative to the own heading | — |
| 5 | log(1 + ‖d‖ / 1 km), clipped to 10,000 km | — |
| 6, 7 | log(1 + σ / 1 km) of the ellipse's major and minor axes, σ clipped to 10,000 km | — |
| 8 | 1 where the tracked gradient is invertible (else every feature is 0) | — |

With a reach R (the inputs' option ``reach_km``; :func:`geomagnav.inputs.estimator.level`) every length of
the aim features is r / (1 + r / R), and the ellipse is taken at d levelled so (its size grows with ‖d‖²); the
aim is drawn back by that ellipse's major axis.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from geomagnav.inputs.estimator import level

SIGMA_NT = 1.0
Q_FIELD_NT = 1.0
Q_GRADIENT_NT_KM = 0.05
PRIOR_GRADIENT_NT_KM = 20.0
PRIOR_FIELD_NT = 1e4
MARGIN_SIGMA = 1.0
MARGIN_CLEAR_SIGMA = 0.5
CLEAR_DEG = 10.0
AIM_STEP_KM = 3.0  # the step ``kalman`` flies: an aim closer than it is the target's line, go for d
LOOKAHEAD_KM = 300.0
"""How far along the estimate's major axis ``kalman``'s aim lies at most, about (km): beyond the draw-back
the rest of the way r becomes r / (1 + r / lookahead) (see :func:`aim`)."""
MIN_DET = 1e-9  # (nT/km)²: a tracked gradient below it is not inverted

T_MEAN, T_COV, T_POS = 0, 6, 15
TRACK_DIM = 17
N_AIM_FEATURES = 9


def empty_track(n: int) -> np.ndarray:
    """Filter state of ``n`` vehicles (reset at their first reading)."""
    return np.zeros((n, TRACK_DIM))


@numba.njit(cache=True)
def track_kernel(state, o, reading, pos, fresh, active):  # pragma: no cover - compiled
    """One predict-update step of the filters whose state starts at column ``o`` of ``state`` (N, ≥ o +
    TRACK_DIM), on the (H, Z) ``reading`` (N, 2) nT at own position ``pos`` (N, 2) km; ``fresh`` rows begin
    a filter there, rows not ``active`` are left alone."""
    q_f, q_g = Q_FIELD_NT ** 2, Q_GRADIENT_NT_KM ** 2
    for k in range(state.shape[0]):
        if not active[k]:
            continue
        st = state[k]
        m, p = o + T_MEAN, o + T_COV
        if fresh[k]:  # no value known yet, a wide gradient prior
            for i in range(6):
                st[m + i] = 0.0
            for i in range(9):
                st[p + i] = 0.0
            st[m], st[m + 1] = reading[k, 0], reading[k, 1]
            st[p] = PRIOR_FIELD_NT ** 2
            st[p + 4] = st[p + 8] = PRIOR_GRADIENT_NT_KM ** 2
        else:  # predict: value += gradient · Δp; P <- F P Fᵀ + Q, F = [[1, Δn, Δe], [0, 1, 0], [0, 0, 1]]
            dn, de = pos[k, 0] - st[o + T_POS], pos[k, 1] - st[o + T_POS + 1]
            for c in range(2):
                st[m + c] += dn * st[m + 2 + c] + de * st[m + 4 + c]
            r0 = np.empty(3)  # row 0 of F P
            for j in range(3):
                r0[j] = st[p + j] + dn * st[p + 3 + j] + de * st[p + 6 + j]
            p00 = r0[0] + dn * r0[1] + de * r0[2]
            p01 = st[p + 1] + dn * st[p + 4] + de * st[p + 7]
            p02 = st[p + 2] + dn * st[p + 5] + de * st[p + 8]
            st[p] = p00 + q_f
            st[p + 1] = st[p + 3] = p01
            st[p + 2] = st[p + 6] = p02
            st[p + 4] += q_g
            st[p + 8] += q_g
        # update with the reading (observation row [1, 0, 0] for both components)
        s = st[p] + SIGMA_NT ** 2
        gain = np.empty(3)
        row0 = np.empty(3)
        for i in range(3):
            gain[i] = st[p + 3 * i] / s
            row0[i] = st[p + i]
        for c in range(2):
            innovation = reading[k, c] - st[m + c]
            for i in range(3):
                st[m + 2 * i + c] += gain[i] * innovation
        for i in range(3):
            for j in range(3):
                st[p + 3 * i + j] -= gain[i] * row0[j]
        st[o + T_POS], st[o + T_POS + 1] = pos[k, 0], pos[k, 1]


@numba.njit(cache=True)
def _aim(st, o, target, margin, margin_clear, step_km, lookahead, out, reach=math.inf):  # pragma: no cover
    """d (out 0–1), the aim (2–3), σ major and minor (4–5) of one vehicle; returns False where the tracked
    gradient is not invertible. ``margin``: the draw-back in σ, ``margin_clear`` where ∇H and ∇Z lie more
    than ``CLEAR_DEG`` apart; ``lookahead`` (km, inf: none) saturates what is left along the axis; the ellipse
    is taken at d levelled off at ``reach`` km (inf: at d; the inputs' option)."""
    m, p = o + T_MEAN, o + T_COV
    g00, g01, g10, g11 = st[m + 2], st[m + 4], st[m + 3], st[m + 5]  # ∂(H, Z)/∂(n̂, ê)
    det = g00 * g11 - g01 * g10
    if not abs(det) > MIN_DET:
        return False
    i00, i01, i10, i11 = g11 / det, -g01 / det, -g10 / det, g00 / det
    if abs(det) > math.sin(math.radians(CLEAR_DEG)) * math.hypot(g00, g01) * math.hypot(g10, g11):
        margin = margin_clear  # |det| = ‖∇H‖ ‖∇Z‖ sin(their angle)
    r0, r1 = target[0] - st[m], target[1] - st[m + 1]
    d0, d1 = i00 * r0 + i01 * r1, i10 * r0 + i11 * r1
    shrink = 1.0 / (1.0 + math.hypot(d0, d1) / reach)  # the ellipse at d levelled: its size grows with ‖d‖²
    u = (1.0, d0 * shrink, d1 * shrink)
    q = 0.0
    for i in range(3):
        for j in range(3):
            q += u[i] * st[p + 3 * i + j] * u[j]
    c00, c01, c11 = q * (i00 * i00 + i01 * i01), q * (i00 * i10 + i01 * i11), q * (i10 * i10 + i11 * i11)
    half_tr = 0.5 * (c00 + c11)
    root = math.sqrt(max(0.25 * (c00 - c11) ** 2 + c01 * c01, 0.0))
    theta = 0.5 * math.atan2(2.0 * c01, c00 - c11)  # the major axis
    un, ue = math.cos(theta), math.sin(theta)
    along = un * d0 + ue * d1
    back = math.copysign(min(abs(along), margin * math.sqrt(max(half_tr + root, 0.0))), along) if along != 0.0 else 0.0
    excess = along - back  # what is left along the axis, levelled off at the lookahead (0 for none: exactly d − back·u)
    back += excess - excess / (1.0 + abs(excess) / lookahead)
    a0, a1 = d0 - back * un, d1 - back * ue
    if math.hypot(a0, a1) < step_km:  # on that line already: go along it toward the estimate
        a0, a1 = d0, d1
    out[0], out[1], out[2], out[3] = d0, d1, a0, a1
    major = math.sqrt(max(half_tr + root, 0.0))
    # the minor axis from det(c) = q² / det(∇)², not as √(half_tr − root): that difference cancels where the
    # ellipse is long, to a relative ~1e-16 · (major / minor)²
    out[4], out[5] = major, q / (abs(det) * major) if major > 0.0 else 0.0
    return True


@numba.njit(cache=True)
def aim_kernel(state, o, target, margin, margin_clear, step_km, lookahead, aim, ok):  # pragma: no cover - compiled
    """The aim (N, 2) km of every vehicle into ``aim`` and whether it exists into ``ok``."""
    work = np.empty(6)
    for k in range(state.shape[0]):
        ok[k] = _aim(state[k], o, target[k], margin, margin_clear, step_km, lookahead, work)
        aim[k, 0], aim[k, 1] = (work[2], work[3]) if ok[k] else (0.0, 0.0)


@numba.njit(cache=True)
def aim_features(st, o, target, heading, reach, out, f0):  # pragma: no cover - compiled
    """One vehicle's :data:`N_AIM_FEATURES` aim features (module docstring) into ``out[f0:]``: the ellipse taken
    at d levelled off at ``reach`` km, and every length levelled (:func:`geomagnav.inputs.estimator.level`; inf:
    none)."""
    work = np.empty(6)
    for i in range(N_AIM_FEATURES):
        out[f0 + i] = 0.0
    # a full σ everywhere and no lookahead: the aim the shipped student of ``kalman`` was trained on
    # (``kalman`` itself halves it beyond CLEAR_DEG, which the student can tell from d and the ellipse)
    if not _aim(st, o, target, MARGIN_SIGMA, MARGIN_SIGMA, AIM_STEP_KM, math.inf, work, reach):
        return
    for base, w in ((0, 2), (3, 0)):  # the aim, then d
        rel = math.atan2(work[w + 1], work[w]) - heading
        out[f0 + base] = math.cos(rel)
        out[f0 + base + 1] = math.sin(rel)
        out[f0 + base + 2] = math.log1p(min(level(math.hypot(work[w], work[w + 1]), reach), 1e4))
    out[f0 + 6] = math.log1p(min(level(work[4], reach), 1e4))
    out[f0 + 7] = math.log1p(min(level(work[5], reach), 1e4))
    out[f0 + 8] = 1.0


def track(state: np.ndarray, reading: np.ndarray, pos: np.ndarray, fresh: np.ndarray) -> None:
    """:func:`track_kernel` on every row of ``state`` (N, TRACK_DIM), in place."""
    track_kernel(state, 0, np.ascontiguousarray(reading, dtype=np.float64), np.ascontiguousarray(pos, dtype=np.float64),
                 np.ascontiguousarray(fresh, dtype=np.bool_), np.ones(len(state), dtype=np.bool_))


def aim(state: np.ndarray, target: np.ndarray, margin: float = MARGIN_SIGMA, margin_clear: float = MARGIN_CLEAR_SIGMA,
        step_km: float = AIM_STEP_KM, lookahead_km: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """The aim (N, 2) km in the own frame of every vehicle of ``state`` for its target's (H_t, Z_t)
    ``target`` (N, 2) nT, and (N,) whether it exists (an invertible tracked gradient; else the aim is 0)."""
    n = len(state)
    out, ok = np.zeros((n, 2)), np.zeros(n, dtype=np.bool_)
    aim_kernel(state, 0, np.ascontiguousarray(target, dtype=np.float64), margin, margin_clear, step_km, lookahead_km,
               out, ok)
    return out, ok


def mean(state: np.ndarray) -> np.ndarray:
    """The filters' means (N, 3, 2): rows value, ∂/∂n̂, ∂/∂ê; columns H, Z."""
    return state[:, T_MEAN:T_MEAN + 6].reshape(-1, 3, 2)
