"""Evaluation's draws, one stream per task: a task flies the same alone or among any other tasks.

Training's vehicles share the core's ``np_random`` (one stream, so that a recipe retrains to the same
bits). In evaluation on given tasks that sharing would tie a vehicle's initial heading and noise to its
place in the task list and to the list's length, so that ``navigate`` on one task and ``evaluate`` on a
hundred would fly it differently. There each task draws from a generator of its own, keyed by the
core's stream at the reset (the seed) and the task itself (region, start, target), and all of an
episode's draws are made at its reset, in this order:

| draw | from | shape |
|---|---|---|
| initial heading, uniform in [−π, π) rad | the task's stream | (k,) |
| noise factor, one of ``noise_scales`` (noisy configs with scales only) | the task's stream | (k,) |
| noise, standard normal × σ × factor, nT | the task's stream | (k, max_steps + 1, 3) |
| disturbances: start time, storm onset, bias signs (as enabled) | the task's "disturbances" stream | |
| heading reference: offset, drift start; a drift step each step | its "heading error" stream | (k, 2), (k, max_steps) |

Row 0 of the noise is the reset's measurement, row t the t-th step's. The derived streams are taken from
each task's stream before it draws, so that a task's heading, noise, disturbances and heading error are
each the same with and without the others (runs with and without noise or disturbances are paired).
Pre-drawing costs 32 bytes a task and step (2.9 MB for 300 tasks of 400 steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geomagnav.envs.config import NavConfig
from geomagnav.envs.episode_draws import derived_generator, keyed_generator

#: Bytes the pre-drawn noise and drift take per task and step (float64: three noise axes and a drift).
DRAW_BYTES_PER_STEP = 4 * 8

#: Decimals (km) of the task's plane points in its key (1 mm): two routes to the same task (lat/lon through
#: the projection), which need not agree in a point's last bit, then share its key, unless a point lies
#: within that last bit of a rounding boundary.
KEY_DECIMALS_KM = 6


def task_generators(key: str, regions: np.ndarray, starts: np.ndarray, targets: np.ndarray
                    ) -> list[np.random.Generator]:
    """One generator per task, from ``key`` (the core's stream at the reset) and the task's region index
    and start and target plane points (k, 2) km."""
    starts, targets = np.round(starts, KEY_DECIMALS_KM), np.round(targets, KEY_DECIMALS_KM)
    return [keyed_generator(f"{key}|{int(r)}|{s[0]!r},{s[1]!r}|{t[0]!r},{t[1]!r}")
            for r, s, t in zip(regions, starts, targets, strict=True)]


@dataclass
class TaskDraws:
    """Every random draw of k evaluation episodes, made at their reset (see the module docstring)."""

    heading: np.ndarray  # (k,) initial heading, rad
    scale: np.ndarray  # (k,) this episode's factor on σ
    noise: np.ndarray  # (k, max_steps + 1, 3) nT; row t is the t-th step's (0: the reset's); empty noise-free
    drift: np.ndarray  # (k, max_steps) standard normal drift innovations; empty without a drifting error
    heading_error: np.ndarray  # (k, 2) rad: the reference's offset and its drift's start
    disturbance_streams: list[np.random.Generator]  # per task, for the disturbances' draws

    def __post_init__(self) -> None:
        self._quiet = np.zeros((len(self.heading), 3))  # the noise past the horizon, or of a noise-free config

    @classmethod
    def draw(cls, generators: list[np.random.Generator], config: NavConfig, heading_sigma: tuple[float, float],
             drifting: bool, heading_error: bool) -> TaskDraws:
        """Draw everything for the tasks of ``generators``; ``heading_sigma``: the reference's offset and
        drift σ (rad); ``drifting``: whether its drift has innovations; ``heading_error``: whether it errs."""
        k, steps = len(generators), config.max_steps
        sigma = np.asarray(config.noise.sigma_nT, dtype=np.float64)
        noisy, scales = config.noise.is_noisy, np.asarray(config.noise_scales, dtype=np.float64)
        # The derived streams first, from each task's fresh stream: they are then the same whatever the
        # task's own stream draws (with or without noise).
        streams = [derived_generator(g) for g in generators] if config.disturbed else []
        errors, drift = np.zeros((k, 2)), np.zeros((k, steps if drifting else 0))
        if heading_error:
            for j, g in enumerate(generators):
                own = derived_generator(g, "heading error")
                errors[j] = own.standard_normal(2) * heading_sigma
                if drifting:
                    drift[j] = own.standard_normal(steps)
        heading, scale = np.empty(k), np.ones(k)
        noise = np.zeros((k, steps + 1 if noisy else 0, 3))
        for j, g in enumerate(generators):
            heading[j] = g.uniform(-math.pi, math.pi)
            if noisy and len(scales):
                scale[j] = g.choice(scales)
            if noisy:
                noise[j] = g.standard_normal((steps + 1, 3)) * (sigma * scale[j])
        return cls(heading, scale, noise, drift, errors, streams)

    def noise_at(self, step: int) -> np.ndarray:
        """(k, 3) nT: the noise of the measurement after ``step`` steps (zeros past the horizon, where
        every vehicle is frozen)."""
        return self.noise[:, step] if step < self.noise.shape[1] else self._quiet

    def drift_at(self, step: int) -> np.ndarray:
        """(k,): the drift innovations of the ``step``-th step (1-based; zeros past the horizon)."""
        return self.drift[:, step - 1] if 1 <= step <= self.drift.shape[1] else np.zeros(len(self.drift))
