"""The two magnetometer models: the literal NED reading and a strapdown (body-frame) magnetometer.

``ned`` (the paper's literal reading, the default): the measurement is the field's north, east and
down components X, Y, Z, whatever way the vehicle points.

``strapdown``: a level three-axis magnetometer fixed to the hull reads the field in body axes
(forward, right, down). With φ the vehicle's heading (clockwise from grid north, the env's
convention)

    B_fwd = X cos φ + Y sin φ,   B_right = −X sin φ + Y cos φ,   B_down = Z,

and the sensor noise is drawn per body axis. Since X = H cos D and Y = H sin D (H the horizontal
intensity, D the declination), B_fwd = H cos(φ − D) and B_right = −H sin(φ − D): the reading gives
the vehicle its *magnetic* heading φ − D = atan2(−B_right, B_fwd), and the rotation-invariant H and
Z, but not D itself. The helpers here are what navigators use to read either sensor.

Either sensor may carry a constant **bias** (hard iron: magnetized parts of the vehicle that turn
with it), ``NavConfig(bias_nT=(bx, by, bz))``, ``--bias NT`` or ``--bias BX,BY,BZ``: in the sensor's
own axes (NED for ``ned``; forward, right, down for ``strapdown``, so that in NED it turns with the
heading), unknown to the navigator. Each episode draws its sign per axis (+ or − with probability
1/2 each, from the disturbances' stream of :mod:`geomagnav.envs.external`, derived from the env's
``np_random``); the magnitude of each axis is the configured one; it stays constant over the
episode. All zero (the default): nothing is drawn.
"""

from __future__ import annotations

import math
from typing import Literal

import numba
import numpy as np

Sensor = Literal["ned", "strapdown"]
SENSORS: tuple[Sensor, ...] = ("ned", "strapdown")
#: Largest bias magnitude accepted on an axis (nT), as for the noise σ: beyond it the bias buries the
#: Earth's field (under 70,000 nT) entirely.
MAX_BIAS_NT = 1e5


def check_sensor(sensor: str) -> Sensor:
    """``sensor`` itself if it is one of :data:`SENSORS`; ValueError (one line) otherwise."""
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}: use 'ned' or 'strapdown'")
    return sensor  # type: ignore[return-value]


def parse_bias(spec: str | float | tuple[float, ...] | list[float] | None) -> tuple[float, float, float]:
    """The per-axis bias magnitudes (nT) of ``NT`` (all axes) or ``BX,BY,BZ`` (a string, a number or a
    sequence of three); each finite, >= 0 and <= :data:`MAX_BIAS_NT`. ValueError (one line) otherwise."""
    if spec is None:
        return (0.0, 0.0, 0.0)
    if isinstance(spec, str):
        parts = spec.split(",")
        try:
            values = [float(x) for x in parts]
        except ValueError:
            raise ValueError(f"bias expects NT or BX,BY,BZ (nT, each >= 0), got {spec!r}") from None
    elif isinstance(spec, int | float):
        values = [float(spec)]
    else:
        values = [float(x) for x in spec]
    if len(values) == 1:
        values *= 3
    if len(values) != 3:
        raise ValueError(f"bias expects one magnitude or three (BX,BY,BZ), got {len(values)}: {spec!r}")
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise ValueError(f"bias magnitudes must be finite numbers >= 0 nT (each episode draws the signs), "
                         f"got {spec!r}")
    if max(values) > MAX_BIAS_NT:
        raise ValueError(f"bias must be at most {MAX_BIAS_NT:g} nT (the field itself is under 70,000 nT), "
                         f"got {max(values):g}")
    return (values[0], values[1], values[2])


def body_from_ned(b_ned: np.ndarray, heading_rad: np.ndarray | float) -> np.ndarray:
    """(..., 3) NED field components (nT) -> (forward, right, down) of a vehicle heading φ (rad)."""
    b = np.asarray(b_ned, dtype=np.float64)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.stack([c * b[..., 0] + s * b[..., 1], -s * b[..., 0] + c * b[..., 1], b[..., 2]], axis=-1)


def ned_from_body(b_body: np.ndarray, heading_rad: np.ndarray | float) -> np.ndarray:
    """The inverse of :func:`body_from_ned` (needs the true heading: privileged navigators only)."""
    return body_from_ned(b_body, -np.asarray(heading_rad))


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
