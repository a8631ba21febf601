"""The navigator's field estimator (:mod:`geomagnav.inputs.estimator`) as one branchless torch step.

The estimator's numba kernels (:func:`~geomagnav.inputs.estimator.estimator_kernel`, ``_fit_features``,
``_uncertainty_features``, :func:`~geomagnav.inputs.estimator.residual_rms`) cannot be traced into an ONNX
graph, so this is a second implementation of the same arithmetic in float64 torch operations: every
``if``/``return`` of a kernel is a mask here (an ill-conditioned fit gives the kernels' zeros, clipping and
floors as they apply them), the two fits run side by side on one axis, and no angle is ever formed (the
heading is kept as its cosine and sine, bearings are rotated unit vectors: :mod:`.ops`). It is the graph's
reference; the parity tests (``tests/agents/test_export_navigator.py``) pin it to the kernels along real
episodes.

The state of one vehicle (:data:`EST_DIM` float64) is the kernel's with the heading as (cos, sin):

| columns | meaning | unit |
|---|---|---|
| 0, 1 | dead-reckoned position n̂, ê in the own frame | km |
| 2, 3 | cos, sin of the dead-reckoned heading ĥ | — |
| 4 | steps taken this episode | — |
| 5–7 | the episode's first reading (b is relative to it) | nT |
| 8–10 | 1 / D_i, the MPSC weights (D_i = max(\\|B_t − B_0\\|_i, 100 nT)) | 1/nT |
| 11–29, 30–48 | the sums of fit 1 (λ = 0.93) and fit 2 (λ = 0.99), 19 each (below) | km, nT |

A fit's sums are the kernel's: Σw, Σw², Σw p (2), Σw ppᵀ (nn, ne, ee), Σw b (3), Σw p bᵀ (2×3, row-major), Σw b²
(3), with b the reading relative to the first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from geomagnav.agents.onnx.ops import (
    Tensor,
    cap_at,
    clip,
    const,
    floor_at,
    half_angle,
    level,
    log1p,
    norm2,
    relative_bearing,
    rotate,
    safe_div,
    unit_angle,
    where,
)
from geomagnav.inputs import estimator as est

P_N, P_E, P_COS, P_SIN, P_STEPS, P_BREF, P_INVD, P_FIT = 0, 1, 2, 3, 4, 5, 8, 11
FIT_LEN = est.FIT_LEN
EST_DIM = P_FIT + 2 * FIT_LEN
LONG_FIT_SLICE = slice(P_FIT + FIT_LEN, P_FIT + 2 * FIT_LEN)
"""The long fit's (λ = 0.99) sums in the state: what the gate reads."""


@dataclass(frozen=True)
class EstimatorParams:
    """The kernel's parameters (:func:`geomagnav.inputs.estimator.params`) as plain floats."""

    forgetting: tuple[float, float]
    max_turn_rad: float
    step_mid_km: float
    step_half_km: float
    denominator_floor_nt: float
    min_spread_km: float
    horizon_steps: float
    residual_floor_nt: float
    reach_km: float

    @classmethod
    def of(cls, p: Sequence[float]) -> EstimatorParams:
        """From the kernel's parameter vector ``p`` (an input kind's :attr:`params`)."""
        v = [float(x) for x in p]
        return cls((v[0], v[1]), v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9])


def step(state: Tensor, obs: Tensor, action: Tensor, fresh: Tensor, p: EstimatorParams,
         uncertainty: bool, floor_sq: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """One estimator step of N vehicles: ``state`` (N, EST_DIM), ``obs`` (N, 6) nT in the fit's frame,
    ``action`` (N, 2) the move that led to ``obs`` (ignored where ``fresh``), ``fresh`` (N,) bool. Returns
    the next state and the features (N, 21), or (N, 35) with ``uncertainty``, in the kernel's order.
    ``floor_sq`` (N, 1) nT²: each row's squared residual floor instead of ``p``'s (two members of different
    floors stepped as one batch)."""
    pos, heading, steps, bref, invd = _dead_reckon(state, obs, action, fresh, p)
    sums = _accumulate(torch.where(fresh[:, None, None], const(0.0), state[:, P_FIT:].reshape(-1, 2, FIT_LEN)), pos,
                       obs[:, :3] - bref, p)
    new = torch.cat([pos, heading, steps[:, None], bref, invd, sums.flatten(1)], dim=1)
    floor = const(p.residual_floor_nt ** 2) if floor_sq is None else floor_sq
    fits, extra = _fit_features(sums, pos, heading, steps, bref, invd, obs, p, uncertainty, floor)
    progress = cap_at(steps / p.horizon_steps, 1.0)[:, None]
    parts = [fits.flatten(1), progress] + ([extra.flatten(1)] if uncertainty else [])
    return new, torch.cat(parts, dim=1)


def _dead_reckon(state: Tensor, obs: Tensor, action: Tensor, fresh: Tensor, p: EstimatorParams
                 ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
    """Position (N, 2), heading (N, 2: cos, sin), steps (N,), first reading (N, 3) and MPSC weights (N, 3)
    after the move ``action``; a fresh row starts at the origin, heading 0, on ``obs``."""
    a0, a1 = clip(action[:, 0], -1.0, 1.0), clip(action[:, 1], -1.0, 1.0)
    turn = p.max_turn_rad * a0
    ch, sh = rotate(state[:, P_COS], state[:, P_SIN], torch.cos(turn), torch.sin(turn))
    length = p.step_mid_km + p.step_half_km * a1
    moved = torch.stack([state[:, P_N] + length * ch, state[:, P_E] + length * sh], dim=1)
    f = fresh[:, None]
    pos = torch.where(f, const(0.0), moved)
    heading = torch.where(f, torch.tensor([1.0, 0.0], dtype=torch.float64), torch.stack([ch, sh], 1))
    steps = torch.where(fresh, const(0.0), state[:, P_STEPS] + 1.0)
    first_invd = 1.0 / floor_at(torch.abs(obs[:, 3:6] - obs[:, :3]), p.denominator_floor_nt)
    bref = torch.where(f, obs[:, :3], state[:, P_BREF:P_BREF + 3])
    invd = torch.where(f, first_invd, state[:, P_INVD:P_INVD + 3])
    return pos, heading, steps, bref, invd


def _accumulate(sums: Tensor, pos: Tensor, b: Tensor, p: EstimatorParams) -> Tensor:
    """Both fits' sums (N, 2, FIT_LEN) forgotten by their λ and added the reading b (N, 3) at ``pos``."""
    pn, pe = pos[:, 0:1], pos[:, 1:2]
    one = torch.ones_like(pn)
    term = torch.cat([one, one, pn, pe, pn * pn, pn * pe, pe * pe, b, pn * b, pe * b, b * b], dim=1)
    decay = [[lam if i != 1 else lam * lam for i in range(FIT_LEN)] for lam in p.forgetting]
    return sums * torch.tensor(decay, dtype=torch.float64) + term[:, None, :]


def _mpsc(gn: Tensor, ge: Tensor, db: Tensor, w2: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`geomagnav.envs.guidance.mpsc_displacement` over (..., 3) components with squared weights
    ``w2``: Δp (n, e) and where it exists (the kernel's determinant test and finite answer)."""
    a11, a12, a22 = (w2 * gn * gn).sum(-1), (w2 * gn * ge).sum(-1), (w2 * ge * ge).sum(-1)
    b1, b2 = (w2 * gn * db).sum(-1), (w2 * ge * db).sum(-1)
    det = a11 * a22 - a12 * a12
    ok = det > 1e-12 * (a11 * a22 + 1e-300)
    dn, de = safe_div(a22 * b1 - a12 * b2, det, ok), safe_div(a11 * b2 - a12 * b1, det, ok)
    finite = ~torch.isnan(dn - dn) & ~torch.isnan(de - de)  # x − x is NaN for ±inf and NaN alike
    return dn, de, ok & finite


def _moments(sums: Tensor) -> tuple[Tensor, ...]:
    """s0, the weighted mean position (mn, me), the positions' covariance (cnn, cne, cee), the mean field
    mb (..., 3) and the position-field covariances (cov_n, cov_e) (..., 3) of fits (..., FIT_LEN), with
    ``s0 = max(Σw, 1e-12)`` as :func:`~geomagnav.inputs.estimator.residual_rms` divides (the kernel only
    reads them where Σw > 0, where the two agree)."""
    s0 = floor_at(sums[..., 0], 1e-12)
    mn, me = sums[..., 2] / s0, sums[..., 3] / s0
    cnn, cne, cee = sums[..., 4] / s0 - mn * mn, sums[..., 5] / s0 - mn * me, sums[..., 6] / s0 - me * me
    mb = sums[..., 7:10] / s0[..., None]
    cov_n = sums[..., 10:13] / s0[..., None] - mn[..., None] * mb
    cov_e = sums[..., 13:16] / s0[..., None] - me[..., None] * mb
    return s0, mn, me, cnn, cne, cee, mb, cov_n, cov_e


@dataclass(frozen=True)
class _Fit:
    """Both fits of N vehicles solved (every tensor (N, 2) or (N, 2, 3)), with the kernel's guards as masks."""

    sound: Tensor
    """Σw > 0 after three moves: the conditioning feature exists."""
    valid: Tensor
    """Well-conditioned and the MPSC displacement exists: every feature exists."""
    spread: Tensor
    cov: tuple[Tensor, Tensor, Tensor, Tensor]
    """cnn, cne, cee and their determinant."""
    gn: Tensor
    ge: Tensor
    db: Tensor
    dn: Tensor
    de: Tensor
    rms: Tensor
    n_eff: Tensor
    off: tuple[Tensor, Tensor]
    """The vehicle relative to the fit's centroid (km)."""


def _solve(sums: Tensor, pos: Tensor, steps: Tensor, bref: Tensor, invd: Tensor, obs: Tensor,
           p: EstimatorParams) -> _Fit:
    """G, B̂, B_t − B̂, Δp* and the residual of both fits (the first half of the kernel's ``_fit_features``)."""
    s0, mn, me, cnn, cne, cee, mb, cov_n, cov_e = _moments(sums)
    sound = (steps >= 3.0)[:, None] & (sums[..., 0] > 0.0)
    half_tr = 0.5 * (cnn + cee)
    spread = torch.sqrt(floor_at(half_tr - torch.sqrt(floor_at(0.25 * (cnn - cee) ** 2 + cne * cne, 0.0)), 0.0))
    det = cnn * cee - cne * cne
    conditioned = sound & (spread >= p.min_spread_km) & (det > 0.0)
    gn = safe_div(cee[..., None] * cov_n - cne[..., None] * cov_e, det[..., None], conditioned[..., None])
    ge = safe_div(cnn[..., None] * cov_e - cne[..., None] * cov_n, det[..., None], conditioned[..., None])
    explained = (gn * cov_n + ge * cov_e).sum(-1)
    var_b = (sums[..., 16:19] / s0[..., None] - mb * mb).sum(-1)
    off_n, off_e = pos[:, 0:1] - mn, pos[:, 1:2] - me
    db = obs[:, None, 3:6] - (bref[:, None, :] + mb + gn * off_n[..., None] + ge * off_e[..., None])
    dn, de, exists = _mpsc(gn, ge, db, (invd * invd)[:, None, :])
    n_eff = s0 * s0 / floor_at(sums[..., 1], 1e-12)
    rms = torch.sqrt(floor_at(var_b - explained, 0.0) / 3.0 * n_eff / floor_at(n_eff - 3.0, 1.0))
    return _Fit(sound, conditioned & exists, spread, (cnn, cne, cee, det), gn, ge, db, dn, de, rms, n_eff,
                (off_n, off_e))


def _fit_features(sums: Tensor, pos: Tensor, heading: Tensor, steps: Tensor, bref: Tensor, invd: Tensor,
                  obs: Tensor, p: EstimatorParams, uncertainty: bool, floor_sq: Tensor) -> tuple[Tensor, Tensor]:
    """Both fits' 10 features (N, 2, 10) and uncertainty features (N, 2, 7), the kernel's ``_fit_features``:
    what is left (B_t − B_j while ill-conditioned), and the rest 0 there but the conditioning."""
    fit = _solve(sums, pos, steps, bref, invd, obs, p)
    dn, de, valid = fit.dn, fit.de, fit.valid[..., None]
    ch, sh = heading[:, 0:1], heading[:, 1:2]
    cos_rel, sin_rel = relative_bearing(dn, de, ch, sh)
    if p.reach_km != math.inf:  # levelled along Δp* itself: its bearing stays
        shrink = 1.0 / (1.0 + norm2(dn, de) / const(p.reach_km))
        dn, de = dn * shrink, de * shrink
    aim = torch.stack([cos_rel, sin_rel, log1p(cap_at(norm2(dn, de), 1e4)), clip(dn * ch + de * sh, -50.0, 50.0),
                       clip(-dn * sh + de * ch, -50.0, 50.0)], dim=-1)
    left = (obs[:, 3:6] - obs[:, :3])[:, None, :]
    fits = torch.cat([torch.where(valid, fit.db, left), torch.where(valid, aim, const(0.0)),
                      where(fit.sound, cap_at(fit.spread, 100.0), 0.0)[..., None],
                      torch.where(valid, cap_at(fit.rms, 1000.0)[..., None], const(0.0))], dim=-1)
    if not uncertainty:
        return fits, fits[..., :0]
    var_mean = (fit.rms * fit.rms + floor_sq) / floor_at(fit.n_eff, 1.0)
    return fits, _uncertainty(fit, var_mean, ch, sh, p.reach_km)


def _uncertainty(fit: _Fit, var_mean: Tensor, ch: Tensor, sh: Tensor, reach: float) -> Tensor:
    """The kernel's ``_uncertainty_features`` (N, 2, 7): the unweighted target and its error ellipse, the target
    and the ellipse's axes levelled off at ``reach`` km."""
    cnn, cne, cee, det = fit.cov
    gn, ge = fit.gn, fit.ge
    dn, de, ok = _mpsc(gn, ge, fit.db, const(1.0))
    ok = fit.valid & ok
    if reach != math.inf:  # the target levelled before its ellipse is computed
        shrink = 1.0 / (1.0 + norm2(dn, de) / const(reach))
        dn, de = dn * shrink, de * shrink
    off_n, off_e = fit.off
    a11, a12, a22 = (gn * gn).sum(-1), (gn * ge).sum(-1), (ge * ge).sum(-1)  # GᵀG
    qn, qe = off_n + dn, off_e + de  # the target relative to the fit's centroid
    mahal = safe_div(cee * qn * qn - 2.0 * cne * qn * qe + cnn * qe * qe, det, ok)
    v = var_mean * (1.0 + mahal)
    half_tr = 0.5 * (a11 + a22)
    root = torch.sqrt(floor_at(0.25 * (a11 - a22) ** 2 + a12 * a12, 0.0))
    weak, strong = floor_at(half_tr - root, 1e-12), floor_at(half_tr + root, 1e-12)
    cos_rel, sin_rel = relative_bearing(dn, de, ch, sh)
    # 2θ = atan2(2 a12, a11 − a22) + π, the axis of the smaller eigenvalue doubled; cos, sin of 2θ − 2ĥ
    cphi, sphi = unit_angle(a11 - a22, 2.0 * a12)
    c2h, s2h = ch * ch - sh * sh, 2.0 * ch * sh
    out = torch.stack([cos_rel, sin_rel, log1p(cap_at(norm2(dn, de), 1e4)),
                       log1p(cap_at(level(torch.sqrt(v / weak), reach), 1e4)),
                       log1p(cap_at(level(torch.sqrt(v / strong), reach), 1e4)),
                       -(cphi * c2h + sphi * s2h), -(sphi * c2h - cphi * s2h)], dim=-1)
    return torch.where(ok[..., None], out, const(0.0))


def residual_rms(sums: Tensor) -> Tensor:
    """:func:`geomagnav.inputs.estimator.residual_rms` of one fit's sums (N, FIT_LEN): the weighted RMS
    residual per component (N,) nT, the field fitted along each eigen-axis of the positions' covariance
    that they spread along by :data:`~geomagnav.inputs.estimator.RESIDUAL_SPREAD_KM`. The 2×2 eigen-
    decomposition is the closed form (eigenvalues half-trace ± root, the major axis at half the angle of
    (cnn − cee, 2 cne)); the squared projections on the axes do not depend on the axes' signs."""
    _, _, _, cnn, cne, cee, mb, cov_n, cov_e = _moments(sums)
    s0 = floor_at(sums[:, 0], 1e-12)
    var_b = (sums[:, 16:19] / s0[:, None] - mb * mb).sum(-1)
    half_tr = 0.5 * (cnn + cee)
    root = torch.sqrt(floor_at(0.25 * (cnn - cee) ** 2 + cne * cne, 0.0))
    cu, su = half_angle(cnn - cee, 2.0 * cne)  # the major axis
    explained, n_params = const(0.0), const(1.0)  # B̂, then one slope an axis used
    for lam, un, ue in ((half_tr + root, cu, su), (half_tr - root, -su, cu)):
        used = torch.sqrt(floor_at(lam, 0.0)) >= est.RESIDUAL_SPREAD_KM
        along = un[:, None] * cov_n + ue[:, None] * cov_e
        explained = explained + safe_div((along * along).sum(-1), lam, used)
        n_params = n_params + used.to(torch.float64)
    n_eff = sums[:, 0] ** 2 / floor_at(sums[:, 1], 1e-12)
    return torch.sqrt(floor_at(var_b - explained, 0.0) / 3.0 * n_eff / floor_at(n_eff - n_params, 1.0))


def initial_heading(state: Tensor, fresh: Tensor, heading: tuple[Tensor, Tensor]) -> Tensor:
    """``state`` with a fresh row's dead-reckoning heading set to ``heading`` (cos, sin), as the strapdown
    kinds start from μ₀ + D_t after the estimator's step."""
    c = torch.where(fresh, heading[0], state[:, P_COS])
    s = torch.where(fresh, heading[1], state[:, P_SIN])
    return torch.cat([state[:, :P_COS], c[:, None], s[:, None], state[:, P_STEPS:]], dim=1)

