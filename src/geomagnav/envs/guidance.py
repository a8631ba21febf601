"""The multiparameter simultaneous convergence (MPSC) direction, shared by reward and navigators.

Given the 3×2 plane gradient G = ∂(X, Y, Z)/∂(n, e) (nT/km), the signature difference
ΔB = B_t − B_j (nT) and per-component weights w_i = 1 / D_i (the denominators of paper eq. 6),
the MPSC displacement is the weighted least-squares solution of G·Δp = ΔB:

    Δp = argmin ‖W (G Δp − ΔB)‖²  =  (Gᵀ W² G)⁻¹ Gᵀ W² ΔB,   W = diag(w)

so that all components converge on the target at consistent normalized rates; the MPSC
heading is φ* = atan2(Δp_e, Δp_n) (clockwise from grid north).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def mpsc_displacement(g: np.ndarray, db: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Δp = (n, e) km of the weighted least-squares MPSC step; (nan, nan) if G is degenerate.

    ``g`` (6,) holds G row-major: ∂X/∂n, ∂X/∂e, ∂Y/∂n, ∂Y/∂e, ∂Z/∂n, ∂Z/∂e.
    """
    a11 = 0.0
    a12 = 0.0
    a22 = 0.0
    b1 = 0.0
    b2 = 0.0
    for i in range(3):
        w2 = w[i] * w[i]
        gn = g[2 * i]
        ge = g[2 * i + 1]
        a11 += w2 * gn * gn
        a12 += w2 * gn * ge
        a22 += w2 * ge * ge
        b1 += w2 * gn * db[i]
        b2 += w2 * ge * db[i]
    det = a11 * a22 - a12 * a12
    if not det > 1e-12 * (a11 * a22 + 1e-300):
        return math.nan, math.nan
    return (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det


@numba.njit(cache=True, inline="always")
def wrap_angle(x: float) -> float:
    """Angle wrapped to [-π, π)."""
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def mpsc_heading(gradient: np.ndarray, delta_b: np.ndarray, weights: np.ndarray) -> float:
    """MPSC heading φ* in radians (clockwise from grid north) for one 3×2 gradient (nT/km)."""
    dn, de = mpsc_displacement(np.ascontiguousarray(gradient, dtype=np.float64).reshape(6),
                               np.ascontiguousarray(delta_b, dtype=np.float64),
                               np.ascontiguousarray(weights, dtype=np.float64))
    return math.atan2(de, dn)


def wrap_angles(x: np.ndarray | float) -> np.ndarray:
    """Angles (radians, any shape) wrapped to [-π, π)."""
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi
