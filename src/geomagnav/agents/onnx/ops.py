"""Branchless float64 building blocks of the navigator's ONNX step, in closed forms ONNX can run.

ONNX (opset 17) has no Atan2, Log1p or Hypot, and a traced graph has no ``if``: every guard of the numba
kernels becomes a mask and ``torch.where``. Angles are never formed: a bearing relative to a heading is a
rotated unit vector, a doubled axis angle comes from the axis' (a11 − a22, 2 a12) directly, and where the
kernels call ``atan2(0, 0) = 0`` these return that angle's cosine and sine (1, 0). Every function takes and
returns float64 tensors of one shape (the batch, and any trailing axes).
"""

from __future__ import annotations

import math

import torch

Tensor = torch.Tensor


def const(value: float) -> Tensor:
    """A float64 scalar: one initializer of the graph, broadcast by the node that reads it (a ``full_like``
    would cost the graph a Shape and a ConstantOfShape node each time, ~1 µs a node a step)."""
    return torch.tensor(value, dtype=torch.float64)


def where(mask: Tensor, a: Tensor | float, b: Tensor | float) -> Tensor:
    """``torch.where`` that also takes Python floats, as float64 scalars."""
    return torch.where(mask, a if isinstance(a, Tensor) else const(a), b if isinstance(b, Tensor) else const(b))


def clip(x: Tensor, lo: float, hi: float) -> Tensor:
    """``min(max(x, lo), hi)`` as Min and Max of constants (onnxruntime's Clip has no double kernel in every
    build; Min and Max have)."""
    return torch.minimum(torch.maximum(x, const(lo)), const(hi))


def floor_at(x: Tensor, lo: float) -> Tensor:
    """``max(x, lo)``."""
    return torch.maximum(x, const(lo))


def cap_at(x: Tensor, hi: float) -> Tensor:
    """``min(x, hi)``."""
    return torch.minimum(x, const(hi))


def safe_div(num: Tensor, den: Tensor, ok: Tensor) -> Tensor:
    """``num / den`` where ``ok``, 0 elsewhere: the unused quotient (0/0, x/0) never reaches an output, so no
    NaN leaks into a masked row's arithmetic further on."""
    return torch.where(ok, num / torch.where(ok, den, const(1.0)), const(0.0))


def log1p(x: Tensor) -> Tensor:
    """log(1 + x) for x ≥ 0 to a few units of the last place (Goldberg's trick: the rounding of 1 + x cancels
    in log(u) · x / (u − 1)); ONNX has no Log1p, and a plain log(1 + x) loses the relative precision of a
    small x."""
    u = 1.0 + x
    one = u == 1.0
    return torch.where(one, x, torch.log(u) * x / torch.where(one, const(1.0), u - 1.0))


def level(r: Tensor, reach: float) -> Tensor:
    """:func:`geomagnav.inputs.estimator.level`: a length r ≥ 0 levelled off at ``reach`` km (no node for
    an infinite reach, where the kernel's r / (1 + 0) is r itself)."""
    return r if reach == math.inf else r / (1.0 + r / const(reach))


def norm2(x: Tensor, y: Tensor) -> Tensor:
    """sqrt(x² + y²): ``math.hypot`` to one unit of the last place (ONNX has no Hypot)."""
    return torch.sqrt(x * x + y * y)


def relative_bearing(x: Tensor, y: Tensor, ch: Tensor, sh: Tensor) -> tuple[Tensor, Tensor]:
    """cos, sin of atan2(y, x) − h for a vector (x = north, y = east) and a heading h given as (cos h, sin h):
    (x cos h + y sin h, y cos h − x sin h) / ‖(x, y)‖, and (cos h, −sin h) for the zero vector, where
    ``atan2(0, 0) = 0``."""
    r = norm2(x, y)
    ok = r > 0.0
    return (torch.where(ok, safe_div(x * ch + y * sh, r, ok), ch),
            torch.where(ok, safe_div(y * ch - x * sh, r, ok), -sh))


def unit_angle(x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
    """cos, sin of atan2(y, x): (x, y) / ‖(x, y)‖, and (1, 0) for the zero vector."""
    r = norm2(x, y)
    ok = r > 0.0
    return torch.where(ok, safe_div(x, r, ok), const(1.0)), safe_div(y, r, ok)


def half_angle(x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
    """cos, sin of θ = ½ atan2(y, x) ∈ (−π/2, π/2] without the angle: cos θ = √((r + x) / 2r) where x ≥ 0
    and sin θ from it, else |sin θ| = √((r − x) / 2r) with the sign of y (+ for y = ±0) and cos θ from it,
    each formed without cancellation; (1, 0) for r = 0, where ``atan2(0, 0) = 0``."""
    r = norm2(x, y)
    ok = r > 0.0
    right = x >= 0.0
    rr = torch.where(ok, r, const(1.0))
    big = torch.sqrt(2.0 * rr * (rr + torch.abs(x)))  # 2 r · (the larger of |cos θ|, |sin θ|)
    major = torch.sqrt((rr + torch.abs(x)) / (2.0 * rr))
    sign = torch.where(y < 0.0, const(-1.0), const(1.0))
    c = torch.where(right, major, torch.abs(y) / big)
    s = torch.where(right, y / big, sign * major)
    return torch.where(ok, c, const(1.0)), torch.where(ok, s, const(0.0))


def rotate(c1: Tensor, s1: Tensor, c2: Tensor, s2: Tensor) -> tuple[Tensor, Tensor]:
    """cos, sin of the sum of two angles given as (cos, sin)."""
    return c1 * c2 - s1 * s2, s1 * c2 + c1 * s2
