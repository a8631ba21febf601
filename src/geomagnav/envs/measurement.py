"""The measurement kernels of the batched core: the field a magnetometer reads (the noise, the external
variation and the bias added to the true field) and the observation it reports.

Compiled with numba; called from :func:`geomagnav.envs.step_kernel.step_kernel` at every step and from
:class:`~geomagnav.envs.core.NavCore` at every episode's start.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from geomagnav.envs.external import external_ned
from geomagnav.envs.guidance import wrap_angle
from geomagnav.envs.layout import (
    P_BIASED,
    P_EXTERNAL,
    P_S_PER_KM,
    S_BIAS,
    S_HEADING,
    S_LT0,
    S_ONSET,
    S_PATH,
    S_SQ,
    S_STORM,
)
from geomagnav.envs.sensor import MEASURE_BODY, MEASURE_REFERENCED


@numba.njit(cache=True)
def measured_field(meas: np.ndarray, b: np.ndarray, noise: np.ndarray, heading: float, hull_fixed: bool) -> None:
    """The measured field in NED: ``b`` plus the noise, drawn per NED axis, or for a hull-fixed
    magnetometer per body axis (forward, right, down) and rotated into NED here by the true heading, so
    that :func:`write_obs` returns the rotated field plus exactly that body-axis draw."""
    if hull_fixed:
        c, s = math.cos(heading), math.sin(heading)
        meas[0] = b[0] + (c * noise[0] - s * noise[1])
        meas[1] = b[1] + (s * noise[0] + c * noise[1])
        meas[2] = b[2] + noise[2]
    else:
        for i in range(3):
            meas[i] = b[i] + noise[i]


@numba.njit(cache=True)
def write_obs(obs: np.ndarray, meas: np.ndarray, bt: np.ndarray, heading: float, measure: float,
              heading_error: float) -> None:
    """The observation of the measured NED field ``meas`` as the sensor (``MEASURE_*``) reports it."""
    if measure == MEASURE_BODY:  # forward, right, down (geomagnav.envs.sensor.strapdown)
        c, s = math.cos(heading), math.sin(heading)
        obs[0] = c * meas[0] + s * meas[1]
        obs[1] = -s * meas[0] + c * meas[1]
    elif measure == MEASURE_REFERENCED:  # resolved by the reference's heading φ + ε (.heading_reference)
        c, s = math.cos(heading_error), math.sin(heading_error)  # ε = 0: exactly 1 and 0, the NED reading
        obs[0] = c * meas[0] - s * meas[1]
        obs[1] = s * meas[0] + c * meas[1]
        obs[6] = wrap_angle(heading + heading_error)
    else:
        obs[0] = meas[0]
        obs[1] = meas[1]
    obs[2] = meas[2]
    obs[3] = bt[0]
    obs[4] = bt[1]
    obs[5] = bt[2]


@numba.njit(cache=True)
def disturb(meas: np.ndarray, s: np.ndarray, p: np.ndarray, hull_fixed: bool, scratch: np.ndarray) -> None:
    """Add the disturbances to a measurement ``meas`` (NED, nT) of the vehicle of state row ``s`` at the
    time it has flown to (``s[S_PATH]`` km at ``1 / p[P_S_PER_KM]`` km/s after its start): the external
    variation (NED) and the bias (sensor axes: rotated by the heading for a hull-fixed magnetometer, as
    :func:`measured_field` does the noise). ``scratch``: (3,) room for the external field."""
    code = p[P_EXTERNAL]
    if code > 0:
        external_ned(scratch, s[S_LT0], s[S_PATH] * p[P_S_PER_KM], s[S_ONSET], s[S_SQ:S_SQ + 3],
                     s[S_STORM:S_STORM + 3], code > 1)
        for i in range(3):
            meas[i] += scratch[i]
    if p[P_BIASED] > 0:
        bx, by, bz = s[S_BIAS], s[S_BIAS + 1], s[S_BIAS + 2]
        if hull_fixed:
            c, sn = math.cos(s[S_HEADING]), math.sin(s[S_HEADING])
            meas[0] += c * bx - sn * by
            meas[1] += sn * bx + c * by
        else:
            meas[0] += bx
            meas[1] += by
        meas[2] += bz


@numba.njit(cache=True)
def disturb_rows(meas: np.ndarray, state: np.ndarray, idx: np.ndarray, p: np.ndarray,
                 hull_fixed: bool) -> None:  # pragma: no cover - compiled
    """:func:`disturb` of the measurements ``meas`` (k, 3) of vehicles ``idx`` (k,)."""
    scratch = np.empty(3)
    for j in range(idx.shape[0]):
        disturb(meas[j], state[idx[j]], p, hull_fixed, scratch)
