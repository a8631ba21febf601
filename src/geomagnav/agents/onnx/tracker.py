"""The Kalman filter of H, Z and their gradient (:mod:`geomagnav.inputs.tracker`) as one branchless torch step.

A second implementation of :func:`~geomagnav.inputs.tracker.track_kernel` and
:func:`~geomagnav.inputs.tracker.aim_features` for the ONNX graph (a numba kernel cannot be traced), in
float64, the kernels' operations in their order; the parity tests pin it to them. The state of one vehicle
is the kernel's (:data:`~geomagnav.inputs.tracker.TRACK_DIM` = 17: the mean, rows value, ∂/∂n̂, ∂/∂ê and
columns H, Z, row-major, nT and nT/km; the 3 × 3 covariance; the own position of the last reading, km).
The aim's major axis needs cos θ, sin θ of θ = ½ atan2(2 c01, c00 − c11) (:func:`.ops.half_angle`); the aim
does not depend on that axis' sign.
"""

from __future__ import annotations

import math

import torch

from geomagnav.agents.onnx.ops import (
    Tensor,
    cap_at,
    const,
    floor_at,
    half_angle,
    level,
    log1p,
    norm2,
    relative_bearing,
    safe_div,
)
from geomagnav.inputs import tracker as tr

TRACK_DIM = tr.TRACK_DIM


def step(state: Tensor, reading: Tensor, pos: Tensor, fresh: Tensor) -> Tensor:
    """The next filter state (N, 17) after the (H, Z) ``reading`` (N, 2) nT at own position ``pos`` (N, 2) km;
    ``fresh`` rows begin a filter there."""
    m, p, last = state[:, tr.T_MEAN:tr.T_MEAN + 6], state[:, tr.T_COV:tr.T_COV + 9], state[:, tr.T_POS:tr.T_POS + 2]
    m, p = _predict(m, p, pos - last)
    prior = torch.tensor([tr.PRIOR_FIELD_NT ** 2, 0, 0, 0, tr.PRIOR_GRADIENT_NT_KM ** 2, 0, 0, 0,
                          tr.PRIOR_GRADIENT_NT_KM ** 2], dtype=torch.float64)
    f = fresh[:, None]
    m = torch.cat([torch.where(f, reading, m[:, :2]), torch.where(f, const(0.0), m[:, 2:])], dim=1)
    p = torch.where(f, prior, p)
    m, p = _update(m, p, reading)
    return torch.cat([m, p, pos], dim=1)


def _predict(m: Tensor, p: Tensor, d: Tensor) -> tuple[Tensor, Tensor]:
    """value += gradient · Δp; P ← F P Fᵀ + Q, the kernel's elements in its order."""
    dn, de = d[:, 0:1], d[:, 1:2]
    value = m[:, 0:2] + (dn * m[:, 2:4] + de * m[:, 4:6])
    r0 = p[:, 0:3] + dn * p[:, 3:6] + de * p[:, 6:9]  # row 0 of F P
    p00 = r0[:, 0:1] + dn * r0[:, 1:2] + de * r0[:, 2:3]
    p01 = p[:, 1:2] + dn * p[:, 4:5] + de * p[:, 7:8]
    p02 = p[:, 2:3] + dn * p[:, 5:6] + de * p[:, 8:9]
    q_f, q_g = tr.Q_FIELD_NT ** 2, tr.Q_GRADIENT_NT_KM ** 2
    p = torch.cat([p00 + q_f, p01, p02, p01, p[:, 4:5] + q_g, p[:, 5:6], p02, p[:, 7:8], p[:, 8:9] + q_g], dim=1)
    return torch.cat([value, m[:, 2:]], dim=1), p


def _update(m: Tensor, p: Tensor, reading: Tensor) -> tuple[Tensor, Tensor]:
    """The update with the reading (observation row [1, 0, 0] for both components)."""
    s = p[:, 0:1] + tr.SIGMA_NT ** 2
    gain = torch.cat([p[:, 0:1], p[:, 3:4], p[:, 6:7]], dim=1) / s  # (N, 3)
    innovation = reading - m[:, 0:2]  # (N, 2)
    m = m + (gain[:, :, None] * innovation[:, None, :]).reshape(-1, 6)
    p = p - (gain[:, :, None] * p[:, None, 0:3]).reshape(-1, 9)
    return m, p


def aim_features(state: Tensor, target: Tensor, heading: Tensor, reach: float) -> Tensor:
    """The 9 aim features (N, 9) of :func:`geomagnav.inputs.tracker.aim_features` for the target's (H_t, Z_t)
    ``target`` (N, 2) nT and the own heading (N, 2: cos, sin): a full σ of draw-back everywhere, the ellipse taken
    at d levelled off at ``reach`` km, and every length levelled."""
    m, p = state[:, tr.T_MEAN:tr.T_MEAN + 6], state[:, tr.T_COV:tr.T_COV + 9]
    g00, g01, g10, g11 = m[:, 2], m[:, 4], m[:, 3], m[:, 5]  # ∂(H, Z)/∂(n̂, ê)
    det = g00 * g11 - g01 * g10
    ok = torch.abs(det) > tr.MIN_DET
    i00, i01 = safe_div(g11, det, ok), safe_div(-g01, det, ok)
    i10, i11 = safe_div(-g10, det, ok), safe_div(g00, det, ok)
    r0, r1 = target[:, 0] - m[:, 0], target[:, 1] - m[:, 1]
    d0, d1 = i00 * r0 + i01 * r1, i10 * r0 + i11 * r1
    shrink = 1.0 if reach == math.inf else 1.0 / (1.0 + norm2(d0, d1) / const(reach))  # the ellipse at d levelled
    u = torch.stack([torch.ones_like(d0), d0 * shrink, d1 * shrink], dim=1)
    q = (u[:, :, None] * p.reshape(-1, 3, 3) * u[:, None, :]).flatten(1).sum(1)
    c00, c01, c11 = q * (i00 * i00 + i01 * i01), q * (i00 * i10 + i01 * i11), q * (i10 * i10 + i11 * i11)
    half_tr = 0.5 * (c00 + c11)
    root = torch.sqrt(floor_at(0.25 * (c00 - c11) ** 2 + c01 * c01, 0.0))
    un, ue = half_angle(c00 - c11, 2.0 * c01)  # the major axis
    along = un * d0 + ue * d1
    major = torch.sqrt(floor_at(half_tr + root, 0.0))
    back = torch.sign(along) * torch.minimum(torch.abs(along), tr.MARGIN_SIGMA * major)
    a0, a1 = d0 - back * un, d1 - back * ue
    near = norm2(a0, a1) < tr.AIM_STEP_KM  # on the target's line already: the aim is d
    a0, a1 = torch.where(near, d0, a0), torch.where(near, d1, a1)
    ch, sh = heading[:, 0], heading[:, 1]
    aim_c, aim_s = relative_bearing(a0, a1, ch, sh)
    d_c, d_s = relative_bearing(d0, d1, ch, sh)
    minor = safe_div(q, torch.abs(det) * major, ok & (major > 0.0))  # det(c) = q² / det², as the kernel
    out = torch.stack([aim_c, aim_s, log1p(cap_at(level(norm2(a0, a1), reach), 1e4)), d_c, d_s,
                       log1p(cap_at(level(norm2(d0, d1), reach), 1e4)), log1p(cap_at(level(major, reach), 1e4)),
                       log1p(cap_at(level(minor, reach), 1e4)), torch.ones_like(d0)], dim=1)
    return torch.where(ok[:, None], out, const(0.0))
