"""Rotations between NED and a level hull's axes, and the magnetic frame that a body reading leaves."""

from __future__ import annotations

import math

import numba
import numpy as np


def body_from_ned(b_ned: np.ndarray, heading_rad: np.ndarray | float) -> np.ndarray:
    """(..., 3) NED field components (nT) -> (forward, right, down) of a vehicle heading φ (rad)."""
    b = np.asarray(b_ned, dtype=np.float64)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.stack([c * b[..., 0] + s * b[..., 1], -s * b[..., 0] + c * b[..., 1], b[..., 2]], axis=-1)


def ned_from_body(b_body: np.ndarray, heading_rad: np.ndarray | float) -> np.ndarray:
    """The inverse of :func:`body_from_ned` (needs the true heading: privileged navigators only)."""
    return body_from_ned(b_body, -np.asarray(heading_rad))


def hull_reading(observation: np.ndarray) -> np.ndarray:
    """Heading-reference observations (N, 7: the reading in NED as far as the reference's heading is right, the
    target's signature, that heading in rad) -> the hull's own (N, 6): the reading turned back by the observed
    heading (forward, right, down, nT; the reference's error cancels) and the target's NED signature."""
    obs = np.ascontiguousarray(observation, dtype=np.float64)
    obs = obs[None] if obs.ndim == 1 else obs
    if obs.ndim != 2 or obs.shape[1] != 7:
        raise ValueError(f"a heading-reference observation has shape (N, 7), got {np.shape(observation)}")
    out = np.empty((len(obs), 6))
    _hull_reading_kernel(obs, out)
    return out


@numba.njit(cache=True)
def _hull_reading_kernel(obs, out):  # pragma: no cover - compiled
    """:func:`hull_reading` in one compiled loop: a strapdown navigator calls it every decision, and NumPy's
    cos, sin and stack on one vehicle cost ~15 µs of a 30 µs decision budget."""
    for k in range(obs.shape[0]):
        c, s = math.cos(obs[k, 6]), math.sin(obs[k, 6])
        out[k, 0] = c * obs[k, 0] + s * obs[k, 1]
        out[k, 1] = -s * obs[k, 0] + c * obs[k, 1]
        out[k, 2] = obs[k, 2]
        out[k, 3], out[k, 4], out[k, 5] = obs[k, 3], obs[k, 4], obs[k, 5]


def target_frame(observation: np.ndarray) -> np.ndarray:
    """NED observations (..., 6) -> the same turned by the target's declination D_t: (along, across, Z, H_t, 0,
    Z_t), along the target's horizontal field and across it (nT). A heading error ε turns the reading about the
    vertical, so near the target it moves the reading by H·ε *across* and leaves along and Z: this frame puts
    the error into one component, which a navigator can then weigh by the reference's stated error."""
    obs = np.asarray(observation, dtype=np.float64)
    d_t = np.arctan2(obs[..., 4], obs[..., 3])
    c, s = np.cos(d_t), np.sin(d_t)
    return np.stack([c * obs[..., 0] + s * obs[..., 1], -s * obs[..., 0] + c * obs[..., 1], obs[..., 2],
                     np.hypot(obs[..., 3], obs[..., 4]), np.zeros_like(d_t), obs[..., 5]], axis=-1)


def magnetic_frame(observation: np.ndarray, heading_out: np.ndarray | None = None) -> np.ndarray:
    """Strapdown observations (..., 6) -> the same in the magnetic frame: (H, 0, Z, H_t, 0, Z_t).

    The reading rotated by the vehicle's own magnetic heading has no east component; the target's
    NED signature rotated by its own declination neither. What is left is rotation-invariant, so a
    map-free navigator can compare it with the target's whichever way it points and whatever the
    unknown local declination. ``heading_out`` (N,): also the vehicle's estimate of its geographic
    heading, its magnetic heading plus the target's declination, μ + D_t (rad).
    """
    obs = np.ascontiguousarray(observation, dtype=np.float64)
    flat = obs.reshape(-1, 6)
    out = np.zeros_like(flat)
    magnetic_frame_kernel(flat, out, np.empty(len(flat)) if heading_out is None else heading_out)
    return out.reshape(obs.shape)


@numba.njit(cache=True)
def magnetic_frame_kernel(obs, out, heading):  # pragma: no cover - compiled
    """:func:`magnetic_frame` of (N, 6) into ``out`` (zeroed) and μ + D_t into ``heading`` (N,): one
    compiled loop, because learned navigators call it twice a step within a 30 µs decision (NumPy's
    hypot, arctan2 and stack cost ~7 µs a call; the results are the same bit for bit)."""
    for k in range(obs.shape[0]):
        out[k, 0] = math.hypot(obs[k, 0], obs[k, 1])
        out[k, 2] = obs[k, 2]
        out[k, 3] = math.hypot(obs[k, 3], obs[k, 4])
        out[k, 5] = obs[k, 5]
        heading[k] = math.atan2(-obs[k, 1], obs[k, 0]) + math.atan2(obs[k, 4], obs[k, 3])
