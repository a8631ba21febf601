"""A navigator-side field estimator: the map-free MPSC's fit as policy inputs ("estimator-features").

The learned navigator dead-reckons its own position p̂ and heading ĥ in its own frame (start at
the origin, initial heading 0: the true initial heading is unknown) from its own actions — a
relative turn ψ = π·a0 and a step of 4 + a1 km, exactly the env's kinematics — and fits a local
linear field to its measurements by exponentially weighted least squares,

    B_k ≈ B̂ + G (p̂_k − p̂_j),   weights λ^(j−k),

as the map-free MPSC does (:mod:`geomagnav.agents.classical.mpsc`), with two memories: λ = 0.93
(~14 steps, for a clean sensor) and λ = 0.99 (~100 steps, to average a noisy one). The fit is
recursive: each vehicle keeps the weighted sums Σw, Σw², Σw·p, Σw·ppᵀ, Σw·b, Σw·pbᵀ, Σw·b² (b
relative to the first measurement), so one step costs O(1) per vehicle and the state is 48 floats.
From each fit, G (3×2, own frame), B̂ and the MPSC displacement Δp* = (Gᵀ W² G)⁻¹ Gᵀ W² (B_t − B̂)
(:func:`geomagnav.envs.guidance.mpsc_displacement`, W = diag(1/max(|B_t − B_0|, 100 nT))) give:

| features (per fit; fit 1: 0–9, fit 2: 10–19) | meaning | unit |
|---|---|---|
| 0–2 | B_t − B̂: what is left to converge, denoised (B_t − B_j while the fit is ill-conditioned) | nT |
| 3–4 | cos, sin of Δp*'s bearing relative to the own heading ĥ (0 while ill-conditioned) | — |
| 5 | log(1 + ‖Δp*‖ / 1 km), ‖Δp*‖ clipped to 10,000 km (0 while ill-conditioned) | — |
| 6–7 | Δp* ahead / to the right of the own heading, clipped to ±50 km (0 while ill-conditioned) | km |
| 8 | conditioning: std of the weighted fit positions along their weakest axis, clipped to 100 | km |
| 9 | the fit's weighted RMS residual per component, clipped to 1,000 (0 while ill-conditioned) | nT |
| 20 | steps taken this episode / 400 (clipped to 1) | — |

``estimator-uncertainty`` adds, per fit (fit 1: 21–27, fit 2: 28–34; all 0 while ill-conditioned), the
target as seen by an unweighted fit and how sure the fit is of it:

| features | meaning | unit |
|---|---|---|
| +0, +1 | cos, sin of the bearing of the unweighted Δp_u = (GᵀG)⁻¹ Gᵀ (B_t − B̂), relative to ĥ | — |
| +2 | log(1 + ‖Δp_u‖ / 1 km), ‖Δp_u‖ clipped to 10,000 km | — |
| +3, +4 | log(1 + σ / 1 km) of the target estimate's major and minor axes, σ clipped to 10,000 km | — |
| +5, +6 | cos 2θ, sin 2θ: the major axis θ relative to ĥ (an axis, so its angle doubled) | — |

Δp_u is the least-squares answer for equal noise on the three axes (the W of MPSC weighs the
components by the task's signature span instead, which under noise lets the weak, noisy Y decide).
Its covariance is s²/n_eff · (1 + qᵀ C⁻¹ q) · (GᵀG)⁻¹, with s² = r² + f² the fit's residual variance r²
plus the squared resolution floor f (``RESIDUAL_FLOOR_NT`` unless the model's inputs state another,
:func:`params`; so that on a clean sensor the ellipse does not follow the rounding), n_eff the
weights' effective count, C the weighted covariance of the fit positions and q the estimated target
relative to their centroid: the first-order error of B̂ + G q, whose intercept and slope errors
are independent for a centred fit. Where the gradient is weak (Y here) the ellipse is long.

**Reach.** With a reach R (the inputs' option ``reach_km``, :func:`level`; none by default) Δp* and Δp_u are
levelled off along themselves before the features are computed, r ↦ r / (1 + r / R), the error ellipse is the
levelled Δp_u's, and its axes are levelled too; bearings are kept. Where ∇H and ∇Z are nearly parallel (a
strapdown fit's condition number is ~100 over the paper's region) a float32 unit of the readings moves the
weak gradient by a relative ~3e-3 and every length along it by as much; the levelled length passes on
1 / (1 + r / R) of that.

A fit is ill-conditioned before four measurements, when the positions span less than
``MIN_SPREAD_KM`` along their weakest axis, or when G is degenerate. Everything is computed from
the navigator's own observations and actions: no position, heading, map or
``info``. One numba kernel over N vehicles (:func:`estimator_step`) serves both training
and evaluation through the input kinds of :mod:`geomagnav.inputs.kinds`, so the two compute the same
numbers.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from geomagnav.envs.guidance import mpsc_displacement, wrap_angle

FORGETTING = (0.93, 0.99)
SHORT_FIT, LONG_FIT = 0, 1  # the fits' indices (their λ in FORGETTING), for fit_gradient and fit_summary
MIN_SPREAD_KM = 1.0
RESIDUAL_SPREAD_KM = 1e-3
"""The least spread of the positions along an axis for :func:`residual_rms` to fit the field along it (km):
far below what steering needs, far above float64's rounding of the positions' covariance (~1e-6 km)."""
RESIDUAL_FLOOR_NT = 0.1
"""The least residual (nT) the uncertainty features assume a fit has by default (:func:`params`; a model's
inputs may state another): the resolution of a good fluxgate, 30× the float32 rounding of a reading
(~0.003 nT). On a clean sensor the fit's residual is the field's curvature: ~0.01 nT over a fit a few km
wide, where a change of one float32 unit in the readings moves it by tens of percent (and the error ellipse
with it), but 0.1–2 nT once the fit spans tens of km, where that unit still moves it by ~1e-3 of itself; a
floor of 1 nT covers both (docs/reproducibility.md)."""
DENOMINATOR_FLOOR_NT = 100.0
MAX_TURN_RAD = math.pi
STEP_KM = (3.0, 5.0)
HORIZON_STEPS = 400.0
PER_FIT = 10
N_EST_FEATURES = 2 * PER_FIT + 1
PER_FIT_UNCERTAINTY = 7
N_UNCERTAINTY_FEATURES = N_EST_FEATURES + 2 * PER_FIT_UNCERTAINTY

# State columns of one vehicle.
S_N, S_E, S_HEADING, S_STEPS = 0, 1, 2, 3
S_BREF = 4  # 3: the first measurement
S_INVD = 7  # 3: 1 / D_i
S_FIT = 10  # start of the fits' sums
FIT_LEN = 19  # Σw, Σw², Σw p (2), Σw ppᵀ (nn, ne, ee), Σw b (3), Σw p bᵀ (2×3, row-major), Σw b² (3)
STATE_DIM = S_FIT + 2 * FIT_LEN


def empty_state(n: int) -> np.ndarray:
    """Estimator state of ``n`` vehicles (reset at their first observation)."""
    return np.zeros((n, STATE_DIM))


P_RESIDUAL_FLOOR, P_REACH = 8, 9  # the columns of :func:`params` that a model's input options set


def params(residual_floor_nt: float = RESIDUAL_FLOOR_NT, reach_km: float = math.inf) -> np.ndarray:
    """The kernel's parameters (forgetting, kinematics, floors) with the uncertainty features' residual
    floor ``residual_floor_nt`` (nT, > 0) and the reach ``reach_km`` (km, > 0; inf: none) at which the
    length-like features level off (:func:`level`): what :func:`estimator_kernel`'s callers pass."""
    if not (math.isfinite(residual_floor_nt) and residual_floor_nt > 0.0):
        raise ValueError(f"the residual floor must be a positive number of nT, got {residual_floor_nt!r}")
    if not reach_km > 0.0:  # inf passes: no levelling
        raise ValueError(f"the reach must be a positive number of km (inf: none), got {reach_km!r}")
    lo, hi = STEP_KM
    return np.array([FORGETTING[0], FORGETTING[1], MAX_TURN_RAD, (lo + hi) / 2, (hi - lo) / 2,
                     DENOMINATOR_FLOOR_NT, MIN_SPREAD_KM, HORIZON_STEPS, residual_floor_nt, reach_km])


@numba.njit(cache=True, inline="always")
def level(r: float, reach: float) -> float:
    """A length ``r`` ≥ 0 (km) levelled off at ``reach`` (km): r / (1 + r / reach), r itself for an infinite
    reach. Its relative change is r's divided by 1 + r / reach: where a nearly degenerate gradient puts a
    target hundreds of km along its unresolved axis, a float32 unit of the readings moves r by a relative
    ~2e-3, and the levelled length passes on only that share of it."""
    return r / (1.0 + r / reach)


@numba.njit(cache=True)
def _fit_features(st: np.ndarray, o: int, obs: np.ndarray, inv_d: np.ndarray, min_spread: float,
                  out: np.ndarray, f0: int, f1: int, floor: float, reach: float) -> None:  # pragma: no cover
    """Features of the fit whose sums start at column ``o`` of one vehicle's state ``st``, into
    ``out[f0:f0 + PER_FIT]`` and, if ``f1 >= 0``, its uncertainty features (residual floor ``floor`` nT) into
    ``out[f1:]``; the targets and ellipses levelled off at ``reach`` km (:func:`level`)."""
    g = np.empty(6)
    db = np.empty(3)
    s0, sw2 = st[o], st[o + 1]
    for c in range(3):
        out[f0 + c] = obs[3 + c] - obs[c]
    for c in range(3, PER_FIT):
        out[f0 + c] = 0.0
    if f1 >= 0:
        for c in range(PER_FIT_UNCERTAINTY):
            out[f1 + c] = 0.0
    if st[S_STEPS] < 3.0 or s0 <= 0.0:
        return
    mn, me = st[o + 2] / s0, st[o + 3] / s0
    cnn = st[o + 4] / s0 - mn * mn
    cne = st[o + 5] / s0 - mn * me
    cee = st[o + 6] / s0 - me * me
    half_tr = 0.5 * (cnn + cee)
    lam_min = half_tr - math.sqrt(max(0.25 * (cnn - cee) ** 2 + cne * cne, 0.0))
    spread = math.sqrt(max(lam_min, 0.0))
    out[f0 + 8] = min(spread, 100.0)
    det = cnn * cee - cne * cne
    if spread < min_spread or not det > 0.0:
        return
    explained = 0.0
    var_b = 0.0
    b_hat = np.empty(3)
    for c in range(3):
        mb = st[o + 7 + c] / s0
        cov_n = st[o + 10 + c] / s0 - mn * mb
        cov_e = st[o + 13 + c] / s0 - me * mb
        gn = (cee * cov_n - cne * cov_e) / det
        ge = (cnn * cov_e - cne * cov_n) / det
        g[2 * c], g[2 * c + 1] = gn, ge
        explained += gn * cov_n + ge * cov_e
        var_b += st[o + 16 + c] / s0 - mb * mb
        b_hat[c] = st[S_BREF + c] + mb + gn * (st[S_N] - mn) + ge * (st[S_E] - me)
        db[c] = obs[3 + c] - b_hat[c]
    dn, de = mpsc_displacement(g, db, inv_d)
    if not (math.isfinite(dn) and math.isfinite(de)):
        return
    for c in range(3):
        out[f0 + c] = db[c]
    n_eff = s0 * s0 / max(sw2, 1e-12)
    rms = math.sqrt(max(var_b - explained, 0.0) / 3.0 * n_eff / max(n_eff - 3.0, 1.0))
    h = st[S_HEADING]
    rel = wrap_angle(math.atan2(de, dn) - h)
    dist = math.hypot(dn, de)
    shrink = 1.0 / (1.0 + dist / reach)  # levelled along Δp* itself (level): its bearing stays
    dn, de, dist = dn * shrink, de * shrink, dist * shrink
    ch, sh = math.cos(h), math.sin(h)
    ahead = dn * ch + de * sh
    right = -dn * sh + de * ch
    out[f0 + 3] = math.cos(rel)
    out[f0 + 4] = math.sin(rel)
    out[f0 + 5] = math.log1p(min(dist, 1e4))
    out[f0 + 6] = min(max(ahead, -50.0), 50.0)
    out[f0 + 7] = min(max(right, -50.0), 50.0)
    out[f0 + 9] = min(rms, 1000.0)
    if f1 >= 0:
        _uncertainty_features(g, db, (rms * rms + floor * floor) / max(n_eff, 1.0), st[S_N] - mn, st[S_E] - me,
                              cnn, cne, cee, det, h, out, f1, reach)


@numba.njit(cache=True)
def _uncertainty_features(g, db, var_mean, dn0, de0, cnn, cne, cee, det, h, out, f1, reach):  # pragma: no cover
    """The unweighted target estimate and its error ellipse (see the module docstring), the target levelled off
    at ``reach`` km before anything is computed from it (:func:`level`; the ellipse is the levelled target's),
    and the ellipse's axes levelled too."""
    unit = np.ones(3)
    dn, de = mpsc_displacement(g, db, unit)
    if not (math.isfinite(dn) and math.isfinite(de)):
        return
    shrink = 1.0 / (1.0 + math.hypot(dn, de) / reach)  # the error at the target grows with its distance squared
    dn, de = dn * shrink, de * shrink
    a11 = g[0] * g[0] + g[2] * g[2] + g[4] * g[4]  # GᵀG
    a12 = g[0] * g[1] + g[2] * g[3] + g[4] * g[5]
    a22 = g[1] * g[1] + g[3] * g[3] + g[5] * g[5]
    qn, qe = dn0 + dn, de0 + de  # the target relative to the fit's centroid
    mahal = (cee * qn * qn - 2.0 * cne * qn * qe + cnn * qe * qe) / det
    v = var_mean * (1.0 + mahal)
    half_tr = 0.5 * (a11 + a22)
    root = math.sqrt(max(0.25 * (a11 - a22) ** 2 + a12 * a12, 0.0))
    weak, strong = max(half_tr - root, 1e-12), max(half_tr + root, 1e-12)
    theta = 0.5 * math.atan2(2.0 * a12, a11 - a22) + 0.5 * math.pi  # axis of the smaller eigenvalue
    rel = wrap_angle(math.atan2(de, dn) - h)
    out[f1] = math.cos(rel)
    out[f1 + 1] = math.sin(rel)
    out[f1 + 2] = math.log1p(min(math.hypot(dn, de), 1e4))
    out[f1 + 3] = math.log1p(min(level(math.sqrt(v / weak), reach), 1e4))
    out[f1 + 4] = math.log1p(min(level(math.sqrt(v / strong), reach), 1e4))
    out[f1 + 5] = math.cos(2.0 * (theta - h))
    out[f1 + 6] = math.sin(2.0 * (theta - h))


@numba.njit(cache=True)
def estimator_kernel(state, obs, action, fresh, active, p, out):  # pragma: no cover - compiled
    """:func:`estimator_step`'s work (``p``: :func:`params`, no initial heading), for other compiled kernels too."""
    for k in range(state.shape[0]):
        if not active[k]:
            continue
        st = state[k]
        if fresh[k]:
            st[:] = 0.0
            for c in range(3):
                st[S_BREF + c] = obs[k, c]
                st[S_INVD + c] = 1.0 / max(abs(obs[k, 3 + c] - obs[k, c]), p[5])
        else:  # dead-reckon the last move in the own frame, as the env flies it
            a0 = min(max(action[k, 0], -1.0), 1.0)
            a1 = min(max(action[k, 1], -1.0), 1.0)
            st[S_HEADING] = wrap_angle(st[S_HEADING] + p[2] * a0)
            length = p[3] + p[4] * a1
            st[S_N] += length * math.cos(st[S_HEADING])
            st[S_E] += length * math.sin(st[S_HEADING])
            st[S_STEPS] += 1.0
        pn, pe = st[S_N], st[S_E]
        for f in range(2):
            o = S_FIT + f * FIT_LEN
            lam = p[f]
            for i in range(FIT_LEN):
                st[o + i] *= lam * lam if i == 1 else lam
            st[o] += 1.0
            st[o + 1] += 1.0
            st[o + 2] += pn
            st[o + 3] += pe
            st[o + 4] += pn * pn
            st[o + 5] += pn * pe
            st[o + 6] += pe * pe
            for c in range(3):
                b = obs[k, c] - st[S_BREF + c]
                st[o + 7 + c] += b
                st[o + 10 + c] += pn * b
                st[o + 13 + c] += pe * b
                st[o + 16 + c] += b * b
        inv_d = st[S_INVD:S_INVD + 3].copy()
        row = obs[k]
        wide = out.shape[1] >= N_UNCERTAINTY_FEATURES
        for f in range(2):
            _fit_features(st, S_FIT + f * FIT_LEN, row, inv_d, p[6], out[k], f * PER_FIT,
                          N_EST_FEATURES + f * PER_FIT_UNCERTAINTY if wide else -1, p[P_RESIDUAL_FLOOR],
                          p[P_REACH])
        out[k, 2 * PER_FIT] = min(st[S_STEPS] / p[7], 1.0)


PARAMS = params()
"""The kernel's parameters at the default residual floor."""


def estimator_step(state: np.ndarray, obs: np.ndarray, previous_action: np.ndarray, fresh: np.ndarray,
                   active: np.ndarray | None = None, out: np.ndarray | None = None,
                   uncertainty: bool = False, initial_heading: np.ndarray | None = None,
                   p: np.ndarray = PARAMS) -> np.ndarray:
    """Take in one observation per vehicle; returns the estimator features (N, 21) float64, or with
    ``uncertainty`` (N, 35): the 21 and the uncertainty features.

    ``state`` (N, STATE_DIM) is updated in place for the ``active`` rows (default all): rows with
    ``fresh`` begin an episode at ``obs``; the others first dead-reckon ``previous_action``, the
    action that led to ``obs``. Rows not active keep their state and get ``out``'s old values.
    ``initial_heading`` (N,) rad, privileged: the true heading a fresh row's dead reckoning starts
    from instead of 0 (the ``-heading-oracle`` inputs; every feature above is relative to the own
    heading, so only :func:`heading_features` sees it). ``p``: the kernel's parameters (:func:`params`).
    """
    n = len(state)
    obs = np.ascontiguousarray(obs, dtype=np.float64)
    action = np.ascontiguousarray(previous_action, dtype=np.float64)
    fresh = np.ascontiguousarray(fresh, dtype=np.bool_)
    active = np.ones(n, dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_)
    width = N_UNCERTAINTY_FEATURES if uncertainty else N_EST_FEATURES
    out = np.zeros((n, width)) if out is None else out
    if out.shape != (n, width):
        raise ValueError(f"out must have shape ({n}, {width}), got {out.shape}")
    estimator_kernel(state, obs, action, fresh, active, p, out)
    if initial_heading is not None:
        rows = fresh & active
        state[rows, S_HEADING] = np.asarray(initial_heading, dtype=np.float64)[rows]
    return out


def heading_features(state: np.ndarray) -> np.ndarray:
    """cos, sin (N, 2) of each vehicle's dead-reckoned heading: its true heading when its dead reckoning
    started from the true one (``initial_heading``), else its heading in its own frame."""
    h = state[:, S_HEADING]
    return np.column_stack([np.cos(h), np.sin(h)])


def solve2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a⁻¹ b for (N, 2, 2) ``a`` and (N, 2, k) ``b``; zero for rows whose ``a`` is not positive definite
    (a fit whose positions still lie on a line, or a gradient that vanishes)."""
    det = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    ok = (det > 1e-12 * np.maximum(a[:, 0, 0] * a[:, 1, 1], 1e-300)) & (a[:, 0, 0] > 0)
    inv = np.stack([np.stack([a[:, 1, 1], -a[:, 0, 1]], -1), np.stack([-a[:, 1, 0], a[:, 0, 0]], -1)], 1)
    inv = np.where(ok[:, None, None], inv / np.where(ok, det, 1.0)[:, None, None], 0.0)
    return np.einsum("kij,kjc->kic", inv, b)


def fit_gradient(state: np.ndarray, fit: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One fit's G (N, 3, 2) in the own frame, its weighted mean position (N, 2, km) and field (N, 3, nT),
    from the sums; G is zero while the fit's positions lie on a line (which a batch of vehicles fresh
    from their start always has)."""
    _, mu, cpp, mb, cpb = _moments(state, fit)
    return np.transpose(solve2(cpp, cpb), (0, 2, 1)), mu, state[:, S_BREF:S_BREF + 3] + mb


def _moments(state: np.ndarray, fit: int) -> tuple[np.ndarray, ...]:
    """One fit's sums (N, FIT_LEN) and, from them, the weighted mean position (N, 2) and field (N, 3, b
    relative to the first reading) and the weighted covariances of the positions (N, 2, 2) and of
    positions and field (N, 2, 3)."""
    o = S_FIT + fit * FIT_LEN
    s = state[:, o:o + FIT_LEN]
    s0 = np.maximum(s[:, 0], 1e-12)[:, None]
    mu = s[:, 2:4] / s0
    cpp = np.stack([s[:, 4:6], s[:, 5:7]], 1) / s0[:, :, None] - np.einsum("ki,kj->kij", mu, mu)
    mb = s[:, 7:10] / s0
    cpb = np.stack([s[:, 10:13], s[:, 13:16]], 1) / s0[:, :, None] - np.einsum("ki,kc->kic", mu, mb)
    return s, mu, cpp, mb, cpb


def fit_summary(state: np.ndarray, fit: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """G (N, 3, 2) in the own frame and B̂ (N, 3) at the current position (NaN while the fit's positions
    lie on a line)."""
    g, mu, mb = fit_gradient(state, fit)
    b_hat = mb + np.einsum("kci,ki->kc", g, state[:, S_N:S_N + 2] - mu)
    return g, np.where((g != 0).any(axis=(1, 2))[:, None], b_hat, np.nan)


def residual_rms(state: np.ndarray, fit: int = LONG_FIT) -> np.ndarray:
    """One fit's weighted RMS residual per component (N,) nT from its sums, whatever the track's shape.

    The field is fitted along every axis of the positions that they spread along by at least
    :data:`RESIDUAL_SPREAD_KM` (B ≈ B̂ + G p, three parameters a component; on a straight track, along its
    line alone, two): from the fourth reading on a clean sensor reads under 1 nT (99 % under 0.03 nT in
    the training regions), a noisy one near σ.
    Where the fit is sound (a spread of ``MIN_SPREAD_KM`` along both axes) it is feature 9. Where the
    track is nearly straight (a spread of metres to ``MIN_SPREAD_KM`` across it), feature 9 is 0 and the
    gradient too ill-determined to steer by, but the residual is still the fit's: a fit along the line
    alone would leave the field's change across it as a residual of up to ~10 nT on a clean sensor
    (0.5–1 km off the line at a few nT/km; a vehicle gated by it at step 4 reads over 2 nT in 17 % of
    noise-free episodes of the training regions). Zero before any reading."""
    s, _, cpp, mb, cpb = _moments(state, fit)
    var_b = (s[:, 16:19] / np.maximum(s[:, 0], 1e-12)[:, None] - mb ** 2).sum(axis=1)
    lam, axes = np.linalg.eigh(cpp)
    used = np.sqrt(np.maximum(lam, 0.0)) >= RESIDUAL_SPREAD_KM  # (N, 2): the axes the field is fitted along
    along = np.einsum("kia,kic->kac", axes, cpb)  # the positions' covariance with B on each axis
    explained = np.where(used, (along ** 2).sum(axis=2) / np.where(used, lam, 1.0), 0.0).sum(axis=1)
    n_eff = s[:, 0] ** 2 / np.maximum(s[:, 1], 1e-12)
    n_params = 1.0 + used.sum(axis=1)
    return np.sqrt(np.maximum(var_b - explained, 0.0) / 3.0 * n_eff / np.maximum(n_eff - n_params, 1.0))
