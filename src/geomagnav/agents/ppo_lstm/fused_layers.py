"""The building blocks of the fused numba kernels (:mod:`.fused`, :mod:`.fused_actor`): the MLP and the
one-layer LSTM forward and backward, written out by hand around the LSTM layer kernels of
:mod:`.lstm_kernel` with BLAS GEMMs for every matrix product, and the NumPy views of a policy's
parameters and gradients the kernels read and accumulate into.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import torch

from .lstm_kernel import _JIT, _tanh, gemm_rm, layer_backward, layer_forward


@numba.njit(**_JIT)
def mlp_forward(gemm: Any, x: np.ndarray, ws: Any, bs: Any, relu: bool, iw: np.ndarray,
                fw: np.ndarray) -> list[np.ndarray]:
    """Linear layers ``ws`` / ``bs`` on x (M, ·), activated but the last; returns every layer's output."""
    n_m = x.shape[0]
    outs = []
    z = x
    for k in range(len(ws)):
        w, b = ws[k], bs[k]
        n_out, n_in = w.shape
        out = np.empty((n_m, n_out), x.dtype)
        for r in range(n_m):
            out[r] = b
        gemm_rm(gemm, 0, 1, n_m, n_out, n_in, 1.0, z, n_in, w, n_in, 1.0, out, n_out, iw, fw)
        if k < len(ws) - 1:
            for r in range(n_m):
                o = out[r]
                if relu:
                    for j in range(n_out):
                        o[j] = max(o[j], 0.0)
                else:
                    for j in range(n_out):
                        o[j] = _tanh(o[j])
        outs.append(out)
        z = out
    return outs


@numba.njit(**_JIT)
def mlp_backward(gemm: Any, x: np.ndarray, ws: Any, outs: list[np.ndarray], d_out: np.ndarray, gws: Any, gbs: Any,
                 relu: bool, iw: np.ndarray, fw: np.ndarray) -> np.ndarray:
    """Backward of :func:`mlp_forward` from d_out (M, out): accumulates into ``gws`` / ``gbs`` and
    returns the gradient of x."""
    n_m = x.shape[0]
    dz = d_out
    for k in range(len(ws) - 1, -1, -1):
        w = ws[k]
        n_out, n_in = w.shape
        if k < len(ws) - 1:
            z = outs[k]
            for r in range(n_m):
                dr, zr = dz[r], z[r]
                if relu:
                    for j in range(n_out):
                        dr[j] = dr[j] if zr[j] > 0.0 else 0.0
                else:
                    for j in range(n_out):
                        dr[j] = dr[j] * (1.0 - zr[j] * zr[j])
        z_in = outs[k - 1] if k > 0 else x
        gemm_rm(gemm, 1, 0, n_out, n_in, n_m, 1.0, dz, n_out, z_in, n_in, 1.0, gws[k], n_in, iw, fw)
        db = np.zeros(n_out, np.float64)
        for r in range(n_m):
            for j in range(n_out):
                db[j] += dz[r, j]
        gb = gbs[k]
        for j in range(n_out):
            gb[j] += db[j]
        d_in = np.empty((n_m, n_in), x.dtype)
        gemm_rm(gemm, 0, 0, n_m, n_in, n_out, 1.0, dz, n_out, w, n_in, 0.0, d_in, n_in, iw, fw)
        dz = d_in
    return dz


@numba.njit(**_JIT)
def lstm_forward(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, h0: np.ndarray, c0: np.ndarray, p: Any,
                 iw: np.ndarray, fw: np.ndarray) -> tuple[np.ndarray, ...]:
    """The LSTM layer of parameters ``p`` (W_ih, W_hh, b_ih, b_hh) on packed sequences x (M, ·) from h0, c0:
    its outputs (M, H) and what its backward needs (the gates, cell states, their tanh, the states fed in)."""
    n_m = x.shape[0]
    n_g, n_h = p[1].shape
    h, c = h0.copy(), c0.copy()
    gates = np.empty((n_m, n_g), x.dtype)
    y, cs, tcs, h_prev = (np.empty((n_m, n_h), x.dtype), np.empty((n_m, n_h), x.dtype),
                          np.empty((n_m, n_h), x.dtype), np.empty((n_m, n_h), x.dtype))
    layer_forward(gemm, x, batch_sizes, h, c, p[0], p[1], p[2], p[3], gates, y, cs, tcs, h_prev, iw, fw)
    return y, gates, cs, tcs, h_prev


@numba.njit(**_JIT)
def lstm_backward(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, c0: np.ndarray, p: Any, g: Any,
                  saved: tuple[np.ndarray, ...], dy: np.ndarray, iw: np.ndarray, fw: np.ndarray) -> None:
    """Backward of :func:`lstm_forward` (``saved``: its outputs) from dy (M, H): accumulates into ``g``."""
    _, gates, cs, tcs, h_prev = saved
    n_b, n_h = c0.shape
    dh, dc = np.zeros((n_b, n_h), x.dtype), np.zeros((n_b, n_h), x.dtype)
    dg = np.empty_like(gates)
    layer_backward(gemm, x, batch_sizes, c0, p[0], p[1], gates, cs, tcs, h_prev, dy, dh, dc, dg,
                   np.empty((0, x.shape[1]), x.dtype), g[0], g[1], g[2], g[3], 1.0, iw, fw)


def linear_layers(seq: torch.nn.Sequential, head: torch.nn.Linear) -> list[torch.nn.Linear]:
    """The linear layers of an MLP body ``seq`` and its ``head``, in order."""
    return [m for m in seq if isinstance(m, torch.nn.Linear)] + [head]


def numpy_view(p: torch.Tensor, grad: bool) -> np.ndarray:
    """A NumPy view (no copy) of parameter ``p``, or with ``grad`` of its ``.grad``."""
    t = p.grad if grad else p
    assert t is not None and t.is_contiguous()
    return t.detach().numpy()
