"""The packed arrays the batched core hands its numba kernels: the columns of the per-vehicle state, of
the per-region constants and of the boolean outputs, and the packing of the constants and the grids.

One array per kind keeps numba's per-argument dispatch cost low; the names here are the only way the
kernels (:mod:`geomagnav.envs.step_kernel`, :mod:`geomagnav.envs.measurement`) and
:class:`~geomagnav.envs.core.NavCore` address them.
"""

from __future__ import annotations

import math

import numpy as np

from geomagnav.envs.config import NavConfig
from geomagnav.envs.external import EXTERNAL_CODE
from geomagnav.field import FieldGrid
from geomagnav.field.grid import N_CHANNELS

# Columns of the packed per-vehicle state.
S_N, S_E, S_HEADING, S_TN, S_TE = 0, 1, 2, 3, 4
S_BT = 5  # 5, 6, 7: target signature X, Y, Z (nT)
S_INV_D = 8  # 8, 9, 10: 1 / denominators of eq. (6) (1/nT)
S_STEPS, S_PATH, S_D_PREV, S_RETURN, S_DIST = 11, 12, 13, 14, 15
S_B = 16  # 16, 17, 18: true field at the vehicle (nT)
S_REGION = 19  # index of the vehicle's region (its grid and plane)
# The disturbances of the measurement, drawn or fixed per episode; read only when enabled.
S_T0 = 20  # UTC time of day at the start (s)
S_LT0 = 21  # local solar time at the start (s): t0 + 240 s per degree of the start's longitude
S_ONSET = 22  # storm onset after the start (s; negative: before it)
S_SQ = 23  # 23, 24, 25: Sq amplitudes at the start's latitude (nT; geomagnav.envs.external)
S_STORM = 26  # 26, 27, 28: the storm's field per nT of D at the start (unitless)
S_BIAS = 29  # 29, 30, 31: sensor bias in the sensor's own axes (nT)
# The heading reference's error (rad; geomagnav.envs.sensor.heading_reference): this episode's offset and
# the drift now. Zero under the other sensors.
S_HEADING_OFFSET, S_HEADING_DRIFT = 32, 33
N_STATE = 34
# Layout of the constants, one row per region (the rows differ only in the grid and the box).
P_N0, P_E0, P_INV_H = 0, 1, 2
P_BOX = 3  # 3..6: lat_min, lat_max, lon_min, lon_max
P_STEP_MID, P_STEP_HALF, P_MAX_TURN, P_ZETA, P_R_GOAL, P_ALPHA, P_BETA, P_MAX_STEPS = 7, 8, 9, 10, 11, 12, 13, 14
P_ABSOLUTE, P_MEASURE, P_SUCCESS_TRUE = 15, 16, 17  # P_MEASURE: the sensor's MEASURE_* code
P_EXTERNAL, P_S_PER_KM, P_BIASED = 18, 19, 20  # EXTERNAL_CODE of the model; s flown per km; any bias
P_DRIFT_SIGMA, P_DRIFT_KM = 21, 22  # the heading reference's drift: stationary 1σ (rad), correlation (km)
N_PARAMS = 23
# Columns of the boolean outputs.
O_TERMINATED, O_TRUNCATED, O_SUCCESS, O_BAD_ACTION = 0, 1, 2, 3


def pack_params(grids: list[FieldGrid], cfg: NavConfig, measure: float) -> np.ndarray:
    """The kernel's constants (R, N_PARAMS): one row per region of ``grids``, ``cfg``'s dynamics, reward and
    disturbances, and ``measure``, the sensor's ``MEASURE_*`` code."""
    lo, hi = cfg.step_km
    params = np.zeros((len(grids), N_PARAMS))
    for p, g in zip(params, grids, strict=True):
        p[[P_N0, P_E0, P_INV_H]] = g.n0, g.e0, g.inv_h
        p[P_BOX:P_BOX + 4] = g.region.lat_min, g.region.lat_max, g.region.lon_min, g.region.lon_max
    params[:, P_STEP_MID:P_MAX_STEPS + 1] = ((lo + hi) / 2, (hi - lo) / 2, cfg.max_turn_rad, cfg.zeta,
                                             cfg.r_goal, cfg.alpha, cfg.beta, cfg.max_steps)
    params[:, [P_ABSOLUTE, P_MEASURE, P_SUCCESS_TRUE]] = (cfg.turn_mode == "absolute", measure,
                                                          cfg.success_on == "true")
    params[:, [P_DRIFT_SIGMA, P_DRIFT_KM]] = math.radians(cfg.heading_drift_deg), cfg.heading_drift_km
    params[:, [P_EXTERNAL, P_S_PER_KM, P_BIASED]] = (EXTERNAL_CODE[cfg.external], 1000.0 / cfg.speed_m_s,
                                                     any(b > 0 for b in cfg.bias_nT))
    return params


def stack_nodes(grids: list[FieldGrid]) -> np.ndarray:
    """The grids' nodes as one (R, NI, NJ, C) array for the kernel, NaN-padded to the largest shape
    (one region: a view, no copy)."""
    if len(grids) == 1:
        return grids[0].nodes[None]
    ni, nj = max(g.shape[0] for g in grids), max(g.shape[1] for g in grids)
    nodes = np.full((len(grids), ni, nj, N_CHANNELS), np.nan)
    for r, g in enumerate(grids):
        nodes[r, :g.shape[0], :g.shape[1]] = g.nodes
    return nodes
