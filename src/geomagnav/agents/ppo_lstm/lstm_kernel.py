"""An LSTM forward / backward written for this size (hidden 64, a few dozen sequences), in numba.

oneDNN's fused RNN kernel (what ``nn.LSTM`` calls on CPU) costs a fixed ~0.3 ms a call and runs
every padded step; the PPO update's minibatches (64 steps × 8–20 sequences) and the DAgger
student's (64 whole episodes, padded to the longest) spend most of their time in it. Here the
sequences are *packed* (``torch.nn.utils.rnn.PackedSequence``'s layout: sorted by length, longest
first, time-major, only real steps), and:

- the input projection ``x @ W_ihᵀ + b_ih + b_hh`` of all steps is one GEMM;
- the recurrence runs in one compiled loop: per step one GEMM of the running sequences' states
  (``h @ W_hhᵀ``, BLAS ``sgemm`` called from numba) and the gate nonlinearities, vectorised
  (numba has no vector ``tanh`` / ``exp`` without SVML: :mod:`geomagnav.agents.rational_tanh`);
- backward through time stores each step's gate pre-activation gradients (one GEMM a step for the
  state gradient), and the weight gradients are one GEMM each at the end (``dGᵀ x``, ``dGᵀ h_prev``).

Numerics: float32 outputs and gradients equal ``nn.LSTM``'s to ~1e-6 relative (tests hold them to
1e-5); float64 uses ``math.tanh`` and agrees to ~1e-13. Not bit-identical to oneDNN, so the trainer
keeps ``nn.LSTM`` selectable (``PPOLSTMConfig.lstm_kernel``).

The GEMM is the Fortran ``sgemm_`` / ``dgemm_`` of the MKL inside torch's CPU library (single
threaded under ``torch.set_num_threads(1)``), else SciPy's BLAS. The rational tanh is Eigen's
``generic_fast_tanh_float`` (a 13/6 rational function, clamped at ±7.9), max error 3.9e-7.
"""

from __future__ import annotations

import ctypes
import math
import os
from functools import cache
from typing import Any

import numba
import numpy as np
import torch
from numba import types
from numba.extending import overload

from geomagnav.agents.rational_tanh import rational_tanh

_F = np.float32

#: numba options of the kernels: no ZeroDivisionError check (it would stop vectorisation), FMA.
_JIT: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}


def _tanh(x: float) -> float:  # typed per dtype by the overload below
    return math.tanh(x)


@overload(_tanh, inline="always", jit_options={"error_model": "numpy", "fastmath": {"contract"}})
def _tanh_impl(x: Any) -> Any:
    if isinstance(x, types.Float) and x.bitwidth == 32:
        def rational(x: Any) -> Any:
            return rational_tanh(x)
        return rational

    def exact(x: Any) -> Any:
        return math.tanh(x)
    return exact


# ----------------------------------------------------------------------------------------- BLAS
_GEMM_TYPE = ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * 13))


@cache
def blas() -> tuple[Any, Any]:
    """Fortran ``(sgemm_, dgemm_)`` as ctypes functions: MKL's inside torch's CPU library, else SciPy's."""
    try:
        lib = ctypes.CDLL(os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so"))
        return _GEMM_TYPE(("sgemm_", lib)), _GEMM_TYPE(("dgemm_", lib))
    except (OSError, AttributeError):
        return scipy_blas()


def scipy_blas() -> tuple[Any, Any]:
    """SciPy's Fortran ``(sgemm, dgemm)`` (``scipy.linalg.cython_blas``) as ctypes functions."""
    from scipy.linalg import cython_blas

    name_of, pointer = ctypes.pythonapi.PyCapsule_GetName, ctypes.pythonapi.PyCapsule_GetPointer
    name_of.restype, name_of.argtypes = ctypes.c_char_p, [ctypes.py_object]
    pointer.restype, pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    capsules = [cython_blas.__pyx_capi__[name] for name in ("sgemm", "dgemm")]
    s, d = (_GEMM_TYPE(pointer(c, name_of(c))) for c in capsules)
    return s, d


@numba.njit(inline="always", **_JIT)
def gemm_rm(gemm: Any, ta: int, tb: int, m: int, n: int, k: int, alpha: float, a: np.ndarray, lda: int,
            b: np.ndarray, ldb: int, beta: float, c: np.ndarray, ldc: int, iw: np.ndarray, fw: np.ndarray) -> None:
    """Row-major ``C (m, n) = alpha op(A) op(B) + beta C`` (``ta`` / ``tb``: 0 as stored, 1 transposed;
    ``lda`` … the row lengths of the stored matrices; the arrays' first elements are the matrices'):
    column-major ``Cᵀ = op(B)ᵀ op(A)ᵀ``. ``iw`` (8,) int32 and ``fw`` (2,) are scratch for the
    by-pointer arguments of the Fortran interface."""
    if m == 0 or n == 0:
        return
    iw[0] = 84 if tb else 78  # 'T' / 'N'
    iw[1] = 84 if ta else 78
    iw[2], iw[3], iw[4], iw[5], iw[6], iw[7] = n, m, k, ldb, lda, ldc
    fw[0], fw[1] = alpha, beta
    gemm(iw[0:].ctypes, iw[1:].ctypes, iw[2:].ctypes, iw[3:].ctypes, iw[4:].ctypes, fw[0:].ctypes, b.ctypes,
         iw[5:].ctypes, a.ctypes, iw[6:].ctypes, fw[1:].ctypes, c.ctypes, iw[7:].ctypes)


#: glibc's ``mallopt`` parameters (malloc.h): M_TRIM_THRESHOLD, M_MMAP_THRESHOLD.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


@cache
def keep_freed_memory() -> bool:
    """Let glibc keep freed memory for the next allocation (blocks up to 64 MB from the heap, and up to
    512 MB of free heap kept) instead of returning it to the system and faulting fresh pages in again.

    The kernels' work arrays of a DAgger batch (~20 MB) come fresh each call; with glibc's defaults
    their pages are faulted in every time: the student's batch takes 43 ms instead of 26 (measured).
    Process-wide; the memory kept is at most the peak use. False where it does not apply.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(_M_MMAP_THRESHOLD, 64 << 20)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, 512 << 20))
    except (OSError, AttributeError):
        return False


# -------------------------------------------------------------------------------------- kernels
@numba.njit(**_JIT)
def layer_forward(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, h: np.ndarray, c: np.ndarray,
                  w_ih: np.ndarray, w_hh: np.ndarray, b_ih: np.ndarray, b_hh: np.ndarray, gates: np.ndarray,
                  y: np.ndarray, cs: np.ndarray, tcs: np.ndarray, h_prev: np.ndarray, iw: np.ndarray,
                  fw: np.ndarray) -> None:
    """One LSTM layer over packed sequences, in place.

    x (M, I): the packed inputs; batch_sizes (T,): sequences running at each step (non-increasing;
    the rows of step t are the first batch_sizes[t] sequences); h, c (B, H): initial states on entry,
    each sequence's last state on return; weights as ``nn.LSTM``'s (gates i, f, g, o). Writes the
    activated gates (M, 4H) (rows past M of the work arrays are left alone), y (M, H), the cell
    states cs and tanh(cs) tcs (M, H) and each row's input state h_prev (M, H).
    """
    n_m, n_in = x.shape
    n_g, n_h = w_hh.shape
    for r in range(n_m):
        for j in range(n_g):
            gates[r, j] = b_ih[j] + b_hh[j]
    gemm_rm(gemm, 0, 1, n_m, n_g, n_in, 1.0, x, n_in, w_ih, n_in, 1.0, gates, n_g, iw, fw)
    a_scale = np.full(n_g, 0.5, gates.dtype)  # gates i, f, o: sigmoid(x) = 0.5 + 0.5 tanh(x / 2); g: tanh
    a_scale[2 * n_h:3 * n_h] = 1.0
    a_off = a_scale.copy()
    a_off[2 * n_h:3 * n_h] = 0.0
    whh_t = np.ascontiguousarray(w_hh.T)  # h @ W_hhᵀ as an 'N', 'N' GEMM: measured 2.4 against 3.9 µs a step
    off = 0
    for t in range(batch_sizes.shape[0]):
        nb = batch_sizes[t]
        for r in range(nb):
            h_prev[off + r] = h[r]
        gemm_rm(gemm, 0, 0, nb, n_g, n_h, 1.0, h, n_h, whh_t, n_g, 1.0, gates[off:], n_g, iw, fw)
        for r in range(nb):
            g = gates[off + r]
            for j in range(n_g):  # one vectorised loop for all four gates
                g[j] = a_off[j] + a_scale[j] * _tanh(a_scale[j] * g[j])
            cr, cp = cs[off + r], c[r]
            for j in range(n_h):
                cr[j] = g[n_h + j] * cp[j] + g[j] * g[2 * n_h + j]
            tr, yr = tcs[off + r], y[off + r]
            for j in range(n_h):
                tr[j] = _tanh(cr[j])
            for j in range(n_h):
                yr[j] = g[3 * n_h + j] * tr[j]
            c[r] = cr
            h[r] = yr
        off += nb


@numba.njit(**_JIT)
def layer_backward(gemm: Any, x: np.ndarray, batch_sizes: np.ndarray, c0: np.ndarray, w_ih: np.ndarray,
                   w_hh: np.ndarray, gates: np.ndarray, cs: np.ndarray, tcs: np.ndarray, h_prev: np.ndarray,
                   dy: np.ndarray, dh: np.ndarray, dc: np.ndarray, dg: np.ndarray, dx: np.ndarray, dw_ih: np.ndarray,
                   dw_hh: np.ndarray, db_ih: np.ndarray, db_hh: np.ndarray, beta: float, iw: np.ndarray,
                   fw: np.ndarray) -> None:
    """Backward of :func:`layer_forward`, in place.

    dy (M, H): gradient of y; dh, dc (B, H): on entry the gradients of the last states, on return
    those of the initial states. Writes dg (M, 4H), the gradients of the gate pre-activations;
    ``dw_ih = dgᵀ x + beta dw_ih`` and likewise dw_hh, db_ih, db_hh (beta 1 accumulates, as autograd
    does into ``.grad``); dx (M, I) = dg W_ih unless dx has no rows.
    """
    n_m, n_in = x.shape
    n_g, n_h = w_hh.shape
    one = fw.dtype.type(1.0)
    n_t = batch_sizes.shape[0]
    off = n_m
    for t in range(n_t - 1, -1, -1):
        nb = batch_sizes[t]
        off -= nb
        off_prev = off - batch_sizes[t - 1] if t > 0 else 0
        for r in range(nb):
            g, tc, dyr, dgr = gates[off + r], tcs[off + r], dy[off + r], dg[off + r]
            cprev = cs[off_prev + r] if t > 0 else c0[r]
            dhr, dcr = dh[r], dc[r]
            # short loops over few arrays each, so that every one is vectorised
            for j in range(n_h):
                dhr[j] += dyr[j]
            for j in range(n_h):
                dcr[j] += dhr[j] * g[3 * n_h + j] * (one - tc[j] * tc[j])
            for j in range(n_h):  # o
                dgr[3 * n_h + j] = dhr[j] * tc[j] * g[3 * n_h + j] * (one - g[3 * n_h + j])
            for j in range(n_h):  # i
                dgr[j] = dcr[j] * g[2 * n_h + j] * g[j] * (one - g[j])
            for j in range(n_h):  # f
                dgr[n_h + j] = dcr[j] * cprev[j] * g[n_h + j] * (one - g[n_h + j])
            for j in range(n_h):  # g
                dgr[2 * n_h + j] = dcr[j] * g[j] * (one - g[2 * n_h + j] * g[2 * n_h + j])
            for j in range(n_h):
                dcr[j] *= g[n_h + j]
        gemm_rm(gemm, 0, 0, nb, n_h, n_g, 1.0, dg[off:], n_g, w_hh, n_h, 0.0, dh, n_h, iw, fw)
    gemm_rm(gemm, 1, 0, n_g, n_in, n_m, 1.0, dg, n_g, x, n_in, beta, dw_ih, n_in, iw, fw)
    gemm_rm(gemm, 1, 0, n_g, n_h, n_m, 1.0, dg, n_g, h_prev, n_h, beta, dw_hh, n_h, iw, fw)
    db = np.zeros(n_g, np.float64)  # a long sum: float64, ~1e-7 relative like torch's pairwise sum
    for r in range(n_m):
        for j in range(n_g):
            db[j] += dg[r, j]
    for j in range(n_g):  # beta 0 must not read the (uninitialised) old values, as BLAS does not
        db_ih[j] = db[j] + (beta * db_ih[j] if beta != 0.0 else 0.0)
        db_hh[j] = db[j] + (beta * db_hh[j] if beta != 0.0 else 0.0)
    if dx.shape[0]:
        gemm_rm(gemm, 0, 0, n_m, n_in, n_g, 1.0, dg, n_g, w_ih, n_in, 0.0, dx, n_in, iw, fw)


def scratch(dtype: Any) -> tuple[np.ndarray, np.ndarray]:
    """The ``iw`` / ``fw`` scratch arrays of :func:`gemm_rm` for matrices of ``dtype``."""
    return np.zeros(8, np.int32), np.zeros(2, dtype)


# ------------------------------------------------------------------------------------- autograd
def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().numpy()


class _PackedLSTMLayer(torch.autograd.Function):
    """One layer: (x (M, I) packed, batch_sizes, h0, c0 (B, H), weights) -> (y (M, H), h_n, c_n)."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, batch_sizes: torch.Tensor, h0: torch.Tensor,  # type: ignore[override]
                c0: torch.Tensor, w_ih: torch.Tensor, w_hh: torch.Tensor, b_ih: torch.Tensor,
                b_hh: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        m, n_h = x.shape[0], w_hh.shape[1]
        x = x.detach().contiguous()
        h = h0.detach().clone(memory_format=torch.contiguous_format)
        c = c0.detach().clone(memory_format=torch.contiguous_format)
        gates = x.new_empty(m, 4 * n_h)
        y, cs, tcs, h_prev = (x.new_empty(m, n_h) for _ in range(4))
        w_ih, w_hh = w_ih.detach().contiguous(), w_hh.detach().contiguous()
        layer_forward(blas()[x.dtype == torch.float64], x.numpy(), batch_sizes.numpy(), h.numpy(), c.numpy(),
                      w_ih.numpy(), w_hh.numpy(), _np(b_ih), _np(b_hh), gates.numpy(), y.numpy(), cs.numpy(),
                      tcs.numpy(), h_prev.numpy(), *scratch(x.numpy().dtype))
        ctx.save_for_backward(x, batch_sizes, c0.detach().contiguous(), w_ih, w_hh, gates, cs, tcs, h_prev)
        return y, h, c

    @staticmethod
    def backward(ctx: Any, dy: torch.Tensor | None, dh_n: torch.Tensor | None,  # type: ignore[override]
                 dc_n: torch.Tensor | None) -> tuple[torch.Tensor | None, ...]:
        x, batch_sizes, c0, w_ih, w_hh, gates, cs, tcs, h_prev = ctx.saved_tensors
        dy = torch.zeros_like(h_prev) if dy is None else dy.contiguous()
        dh = torch.zeros_like(c0) if dh_n is None else dh_n.clone(memory_format=torch.contiguous_format)
        dc = torch.zeros_like(c0) if dc_n is None else dc_n.clone(memory_format=torch.contiguous_format)
        dg = torch.empty_like(gates)
        dx = torch.empty_like(x) if ctx.needs_input_grad[0] else x.new_empty(0, x.shape[1])
        dw_ih, dw_hh = torch.empty_like(w_ih), torch.empty_like(w_hh)
        db_ih, db_hh = (w_ih.new_empty(w_ih.shape[0]) for _ in range(2))
        layer_backward(blas()[x.dtype == torch.float64], x.numpy(), batch_sizes.numpy(), c0.numpy(), w_ih.numpy(),
                       w_hh.numpy(), gates.numpy(), cs.numpy(), tcs.numpy(), h_prev.numpy(), dy.numpy(), dh.numpy(),
                       dc.numpy(), dg.numpy(), dx.numpy(), dw_ih.numpy(), dw_hh.numpy(), db_ih.numpy(),
                       db_hh.numpy(), 0.0, *scratch(x.numpy().dtype))
        return dx if ctx.needs_input_grad[0] else None, None, dh, dc, dw_ih, dw_hh, db_ih, db_hh


def lstm_packed(module: torch.nn.LSTM, data: torch.Tensor, batch_sizes: torch.Tensor,
                state: tuple[torch.Tensor, torch.Tensor] | None = None
                ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
    """``module`` (unidirectional, no projection, no dropout) over packed sequences by this kernel.

    Args:
        data: (M, input_size), the steps of B sequences sorted by length (longest first), time-major:
            step 0 of every sequence, then step 1 of those that have one, … (``PackedSequence.data``
            with ``enforce_sorted=True``).
        batch_sizes: (T,) int64, sequences running at each step (``PackedSequence.batch_sizes``).
        state: ``(h0, c0)`` each (num_layers, B, H) in the same (sorted) order; default zeros.

    Returns:
        ``(y (M, H) packed like data, (h_n, c_n))``, ``h_n`` / ``c_n`` each sequence's state after its
        last step, as ``module(PackedSequence(data, batch_sizes), state)``.
    """
    if module.batch_first or module.bidirectional or module.proj_size or (module.dropout and module.training):
        raise ValueError("the numba LSTM kernel runs unidirectional LSTMs without projection or dropout")
    n_b, n_h = int(batch_sizes[0]), module.hidden_size
    if state is None:
        zeros = data.new_zeros(module.num_layers, n_b, n_h)
        state = (zeros, zeros)
    inp, hs, cs = data.contiguous(), [], []
    for k in range(module.num_layers):
        inp, h_k, c_k = _PackedLSTMLayer.apply(inp, batch_sizes, state[0][k], state[1][k],
                                               getattr(module, f"weight_ih_l{k}"), getattr(module, f"weight_hh_l{k}"),
                                               getattr(module, f"bias_ih_l{k}"), getattr(module, f"bias_hh_l{k}"))
        hs.append(h_k)
        cs.append(c_k)
    return inp, (torch.stack(hs), torch.stack(cs))


def lstm(module: torch.nn.LSTM, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None
         ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
    """``module(x, state)`` for time-major x (T, B, input_size) of B full-length sequences."""
    n_t, n_b, n_in = x.shape
    y, st = lstm_packed(module, x.reshape(n_t * n_b, n_in), torch.full((n_t,), n_b, dtype=torch.int64), state)
    return y.reshape(n_t, n_b, -1), st
