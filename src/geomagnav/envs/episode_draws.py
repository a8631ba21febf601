"""What an episode of the batched core draws beyond its task, initial heading and noise: the disturbances
of its measurements (start time, storm onset, bias signs) from a stream of their own, and the record of
those disturbances that evaluation and tests read (privileged).

The streams of their own (:func:`derived_generator`) keep the env's other draws the same with and
without disturbances or a heading error.
"""

from __future__ import annotations

import hashlib

import numpy as np

from geomagnav.envs.config import NavConfig
from geomagnav.envs.external import (
    DAY_S,
    S_PER_DEG_LON,
    STORM_INITIAL_H,
    STORM_MAIN_H,
    external_ned,
    sq_latitude_factors,
    storm_axes,
)
from geomagnav.envs.layout import (
    P_BIASED,
    P_S_PER_KM,
    S_BIAS,
    S_DIST,
    S_LT0,
    S_ONSET,
    S_PATH,
    S_SQ,
    S_STORM,
    S_T0,
)
from geomagnav.field import FieldGrid
from geomagnav.field.grid import LATLON


def derived_generator(rng: np.random.Generator, purpose: str = "") -> np.random.Generator:
    """A stream of its own (the disturbances', or with ``purpose`` another's), derived from ``rng``'s state
    without drawing from it: the env's other draws (tasks, headings, noise) are the same with and without
    disturbances or a heading error, so that runs with and without them are paired, and without them the
    env is what it always was."""
    return keyed_generator(repr(rng.bit_generator.state) + purpose)


def keyed_generator(key: str) -> np.random.Generator:
    """A generator seeded by the SHA-256 of ``key``: the same key, the same stream, on any machine."""
    digest = hashlib.sha256(key.encode()).digest()
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int.from_bytes(digest[:16], "little"))))


def start_disturbances(rows: np.ndarray, rng: np.random.Generator | list[np.random.Generator], cfg: NavConfig,
                       p: np.ndarray, grids: list[FieldGrid], regions: np.ndarray, starts: np.ndarray, b0: np.ndarray,
                       bias: np.ndarray) -> np.ndarray:
    """``rows`` (k, N_STATE), the state of k vehicles starting their episodes, with this episode's start
    time, storm onset and bias signs drawn (each only where enabled, in that order, from ``rng``, the
    disturbances' own stream, or one stream per vehicle) and the external variation's constants of the
    task's start fixed (its latitude, longitude and declination). ``p``: the kernel's constants
    (:mod:`.layout`); ``regions``, ``starts`` (k, 2) km and ``b0`` (k, 3) nT: the start's region, plane point
    and true field; ``bias``: the bias magnitude per sensor axis (nT). Fills and returns ``rows``."""
    k = len(rows)
    if isinstance(rng, list):
        for j, own in enumerate(rng):
            at = slice(j, j + 1)
            rows[at] = start_disturbances(rows[at], own, cfg, p, grids, regions[at], starts[at], b0[at], bias)
        return rows
    if cfg.external != "none":
        t0 = rng.uniform(0.0, DAY_S, k)
        rows[:, S_T0] = t0
        if cfg.external == "storm":  # its minimum uniform over the task's straight flight time
            straight_s = rows[:, S_DIST] * p[P_S_PER_KM]
            rows[:, S_ONSET] = rng.uniform(0.0, 1.0, k) * straight_s - (STORM_INITIAL_H + STORM_MAIN_H) * 3600.0
        latlon = np.empty((k, 2))
        for r in np.unique(regions):
            at = regions == r
            latlon[at] = grids[r].sample(starts[at, 0], starts[at, 1], LATLON)
        rows[:, S_LT0] = t0 + latlon[:, 1] * S_PER_DEG_LON
        rows[:, S_SQ:S_SQ + 3] = sq_latitude_factors(latlon[:, 0])
        rows[:, S_STORM:S_STORM + 3] = storm_axes(latlon[:, 0], latlon[:, 1], np.arctan2(b0[:, 1], b0[:, 0]))
    if p[P_BIASED] > 0:
        rows[:, S_BIAS:S_BIAS + 3] = np.where(rng.random((k, 3)) < 0.5, -1.0, 1.0) * bias
    return rows


def disturbance_record(state: np.ndarray, cfg: NavConfig, p: np.ndarray) -> dict[str, np.ndarray]:
    """The disturbances of the latest measurement of every vehicle of ``state`` (N, N_STATE): ``elapsed_s``
    since its start and the UTC time of day ``t_utc_s`` (s; the start time drawn per episode), the
    ``external`` field (N, 3) NED nT and the ``bias`` (N, 3) nT in the sensor's axes; zeros where
    disabled. ``p``: the kernel's constants (:mod:`.layout`)."""
    n, s = len(state), state
    elapsed = s[:, S_PATH] * p[P_S_PER_KM]
    external = np.zeros((n, 3))
    if cfg.external != "none":
        for k in range(n):
            external_ned(external[k], s[k, S_LT0], elapsed[k], s[k, S_ONSET], s[k, S_SQ:S_SQ + 3],
                         s[k, S_STORM:S_STORM + 3], cfg.external == "storm")
    on = cfg.external != "none"
    return {"elapsed_s": elapsed, "t_utc_s": (s[:, S_T0] + elapsed) % DAY_S if on else np.zeros(n),
            "external": external,
            "bias": s[:, S_BIAS:S_BIAS + 3].copy() if p[P_BIASED] > 0 else np.zeros((n, 3))}
