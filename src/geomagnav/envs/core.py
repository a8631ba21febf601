"""The batched navigation core: N vehicles stepped at once (the one implementation of the dynamics).

The Gymnasium env (:mod:`geomagnav.envs.gym_env`) and the Stable-Baselines3 VecEnv
(:mod:`geomagnav.envs.vec_env`) are thin views of this class. Its step is one numba kernel over
the vehicles (:mod:`geomagnav.envs.step_kernel`) on packed arrays (:mod:`geomagnav.envs.layout`);
an episode's start measures through the same kernels (:mod:`geomagnav.envs.measurement`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from geomagnav.envs.config import NavConfig
from geomagnav.envs.episode_draws import derived_generator, disturbance_record, start_disturbances
from geomagnav.envs.identifiability import SignatureSets
from geomagnav.envs.layout import (
    N_STATE,
    O_BAD_ACTION,
    O_SUCCESS,
    O_TERMINATED,
    O_TRUNCATED,
    P_DRIFT_SIGMA,
    S_B,
    S_BT,
    S_D_PREV,
    S_DIST,
    S_E,
    S_HEADING,
    S_HEADING_DRIFT,
    S_HEADING_OFFSET,
    S_INV_D,
    S_N,
    S_ONSET,
    S_PATH,
    S_REGION,
    S_RETURN,
    S_STEPS,
    S_T0,
    S_TE,
    S_TN,
    pack_params,
    stack_nodes,
)
from geomagnav.envs.measurement import disturb_rows, write_obs
from geomagnav.envs.sensor import get_sensor, ned_from_body
from geomagnav.envs.step_kernel import step_kernel
from geomagnav.envs.task_streams import TaskDraws, task_generators
from geomagnav.envs.tasks import TaskSampler, refuse_arrived
from geomagnav.field import FieldGrid

OBS_DIM = 6
ACT_DIM = 2
TASK_POOL_BLOCK = 64
#: Pool refills one draw may take before it gives up (only ``identifiable_tasks`` leaves a refill short).
MAX_TASK_REFILLS = 1000

# The core, its constants and the layout's columns that readers of a core's state and checkpoints import.
__all__ = ["ACT_DIM", "MAX_TASK_REFILLS", "N_STATE", "OBS_DIM", "S_HEADING_DRIFT", "S_HEADING_OFFSET", "S_ONSET",
           "S_T0", "TASK_POOL_BLOCK", "NavCore"]


class NavCore:
    """N geomagnetic-navigation episodes stepped together; implements :class:`BatchedEnv`.

    With ``autoreset=True`` (training) a vehicle whose episode ended starts a new random task in
    the same call, and ``info["final_obs"]`` keeps its last observation. With ``autoreset=False``
    (evaluation on fixed tasks) a vehicle whose episode ended is frozen: its later actions are
    ignored and it reports zero reward and no further ends.

    All randomness (tasks, initial headings, noise) comes from ``self.np_random``, seeded by
    :meth:`reset`; with ``task_streams=True`` (evaluation) each episode draws its heading, noise,
    disturbances and heading error from a stream of its own, keyed by that stream and its task
    (:mod:`geomagnav.envs.task_streams`), so that a task flies the same in any set of tasks. The
    state (``pos``, ``heading``, ``target``…) is the truth; navigators never see it.

    With several regions (``config.regions``) every episode begins in one of them, drawn uniformly,
    and the vehicle's position is on that region's plane (``region_index`` says which); one kernel
    call steps the vehicles of all regions. ``grid`` is then the grid of the first region.
    """

    obs_dim = OBS_DIM
    act_dim = ACT_DIM

    def __init__(self, num_envs: int, config: NavConfig | None = None,
                 grid: FieldGrid | Sequence[FieldGrid] | None = None, autoreset: bool = True,
                 task_streams: bool = False) -> None:
        """``grid``: the grid of ``config.grid`` (or, with ``config.regions``, one grid per region, in
        order); loaded from the cache when not given. ``task_streams``: a stream per task (evaluation;
        only without ``autoreset``, where every episode starts at :meth:`reset`)."""
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if task_streams and autoreset:
            raise ValueError("task_streams are for evaluation: they need autoreset=False")
        self.task_streams, self._draws, self._t = task_streams, None, 0  # _t: steps since the reset
        self.num_envs = int(num_envs)
        self.config = config or NavConfig()
        self.sensor = get_sensor(self.config.sensor)
        self.obs_dim = self.sensor.obs_dim
        specs = self.config.grid_specs()
        if grid is None:
            grids = [FieldGrid.load(spec) for spec in specs]
        else:
            grids = [grid] if isinstance(grid, FieldGrid) else list(grid)
        if [g.spec for g in grids] != specs:
            raise ValueError("the field grid does not match config.grid" if len(specs) == 1 else
                             "the field grids do not match config.regions")
        self.grids, self.grid = grids, grids[0]
        self.autoreset = autoreset
        self.samplers = [TaskSampler(g, *self.config.task_km) for g in grids]
        self._signature_sets: dict[int, SignatureSets] = {}  # per region, built at its first task
        self.sampler = self.samplers[0]
        self.seed(None)
        cfg = self.config
        self._p = pack_params(grids, cfg, self.sensor.measure)  # the kernel's constants, one row per region
        self._heading_sigma = (math.radians(cfg.heading_error_deg), math.radians(cfg.heading_drift_deg))
        self._bias = np.asarray(cfg.bias_nT, dtype=np.float64)
        self._nodes = stack_nodes(grids)
        self._sigma = np.asarray(cfg.noise.sigma_nT, dtype=np.float64)
        self._scales = np.asarray(cfg.noise_scales, dtype=np.float64)
        n = self.num_envs
        self.noise_scale = np.ones(n)  # per vehicle: this episode's factor on σ
        self.state = np.zeros((n, N_STATE))
        # Named views of the packed state (the truth: navigators never see it).
        self.pos = self.state[:, S_N:S_E + 1]
        self.heading = self.state[:, S_HEADING]
        self.target = self.state[:, S_TN:S_TE + 1]
        self.bt = self.state[:, S_BT:S_BT + 3]
        self.inv_d = self.state[:, S_INV_D:S_INV_D + 3]
        self.steps = self.state[:, S_STEPS]
        self.path = self.state[:, S_PATH]
        self.d_prev = self.state[:, S_D_PREV]
        self.ep_return = self.state[:, S_RETURN]
        self.dist_km = self.state[:, S_DIST]
        self.region_index = self.state[:, S_REGION]
        self.start = np.zeros((n, 2))
        self.active = np.ones(n, dtype=bool)
        self.obs = np.zeros((n, self.obs_dim))
        self._zero_noise = np.zeros((n, 3))
        self._zero_drift = np.zeros(n)
        self._no_return = np.zeros(n)
        self._no_length = np.zeros(n, dtype=np.int64)
        self._no_return.flags.writeable = False
        self._no_length.flags.writeable = False

    # ------------------------------------------------------------------ episodes
    def seed(self, seed: int | None) -> None:
        self.use_generator(seeding.np_random(seed)[0])

    def use_generator(self, rng: np.random.Generator) -> None:
        """Draw all randomness from ``rng`` from now on (a fresh stream: pooled tasks are dropped)."""
        self.np_random = rng
        self._pools = [(np.empty((0, 2)), np.empty((0, 2))) for _ in self.samplers]
        self._disturbance_random = derived_generator(rng) if self.config.disturbed else None
        self._heading_random = derived_generator(rng, "heading error") if self._heading_error else None

    @property
    def _heading_error(self) -> bool:
        """Whether the sensor's heading reference has an error (draws are made only then)."""
        return self.sensor.observes_heading and self.config.heading_error_deg > 0

    @property
    def _drifting(self) -> bool:  # whether that error drifts (a draw every step)
        return self._heading_error and self._p[0, P_DRIFT_SIGMA] > 0

    def reset(self, seed: int | None = None, starts: np.ndarray | None = None,
              targets: np.ndarray | None = None, regions: np.ndarray | None = None) -> np.ndarray:
        """Start all N episodes: random tasks, or the given plane points (N, 2) km (on the planes of
        ``regions`` (N,), indices into ``config.regions``; default the first). Returns obs."""
        if seed is not None:
            self.seed(seed)
        self.active[:] = True
        self._t = 0
        self._begin(np.arange(self.num_envs), starts, targets, regions)
        return self.obs.astype(np.float32)

    def _begin(self, idx: np.ndarray, starts: np.ndarray | None = None, targets: np.ndarray | None = None,
               regions: np.ndarray | None = None) -> None:
        """(Re)start the episodes of vehicles ``idx`` on new tasks."""
        k = len(idx)
        given = starts is not None and targets is not None
        key = repr(self.np_random.bit_generator.state) if self.task_streams else ""  # the seed's, before any draw
        if not given:
            regions, starts, targets = self._draw_tasks(k)
        regions = np.zeros(k, dtype=np.int64) if regions is None else np.asarray(regions, dtype=np.int64).reshape(k)
        if np.any((regions < 0) | (regions >= len(self.grids))):
            raise ValueError(f"region indices must lie in [0, {len(self.grids)})")
        starts = np.asarray(starts, dtype=np.float64).reshape(k, 2)
        targets = np.asarray(targets, dtype=np.float64).reshape(k, 2)
        b0, bt = np.empty((k, 3)), np.empty((k, 3))
        for r in np.unique(regions):
            rows = regions == r
            for label, pts in (("start", starts[rows]), ("target", targets[rows])):
                if not np.all(self.samplers[r].inside(pts[:, 0], pts[:, 1])):
                    raise ValueError(f"a task {label} lies outside the navigable area")
            b0[rows] = self.grids[r].values(starts[rows, 0], starts[rows, 1])
            bt[rows] = self.grids[r].values(targets[rows, 0], targets[rows, 1])
        draws = self._task_draws(key, regions, starts, targets) if self.task_streams else None
        heading = self.np_random.uniform(-math.pi, math.pi, k) if draws is None else draws.heading
        denom = np.maximum(np.abs(bt - b0), self.config.denominator_floor_nT)
        d0 = np.sqrt((((bt - b0) / denom) ** 2).sum(axis=1))
        if given:
            refuse_arrived(idx, d0, np.hypot(*(targets - starts).T), self.config.zeta)
        if len(self._scales) and self.config.noise.is_noisy:
            self.noise_scale[idx] = self.np_random.choice(self._scales, k) if draws is None else draws.scale
        noise = self._noise(k, idx) if draws is None else draws.noise_at(0)
        hull_fixed = self.sensor.hull_fixed
        meas = b0 + (ned_from_body(noise, heading) if hull_fixed else noise)  # as the kernel's measured_field
        self.pos[idx], self.start[idx], self.target[idx], self.heading[idx] = starts, starts, targets, heading
        self.bt[idx], self.inv_d[idx], self.state[idx, S_B:S_B + 3] = bt, 1.0 / denom, b0
        self.steps[idx], self.path[idx], self.ep_return[idx], self.region_index[idx] = 0, 0.0, 0.0, regions
        self.d_prev[idx] = d0
        self.dist_km[idx] = np.hypot(*(targets - starts).T)
        if self.config.disturbed:  # only then: without disturbances the stream of draws is what it was
            self._begin_disturbances(idx, regions, starts, b0, draws)
            disturb_rows(meas, self.state, np.asarray(idx, dtype=np.int64), self._p[0], hull_fixed)
        self.state[idx, S_HEADING_OFFSET:S_HEADING_DRIFT + 1] = 0.0
        if self._heading_error:  # the offset and the drift's start, stationary (their own stream)
            assert self._heading_random is not None
            self.state[idx, S_HEADING_OFFSET:S_HEADING_DRIFT + 1] = \
                self._heading_random.standard_normal((k, 2)) * self._heading_sigma if draws is None \
                else draws.heading_error
        error = self.state[idx, S_HEADING_OFFSET] + self.state[idx, S_HEADING_DRIFT]
        for j, i in enumerate(idx):
            write_obs(self.obs[i], meas[j], bt[j], heading[j], self.sensor.measure, error[j])

    def _begin_disturbances(self, idx: np.ndarray, regions: np.ndarray, starts: np.ndarray, b0: np.ndarray,
                            draws: TaskDraws | None) -> None:
        """Draw the disturbances of vehicles ``idx``'s episodes from their own stream (with task streams, each
        task's) and fix their constants of the start (:func:`~geomagnav.envs.episode_draws.start_disturbances`)."""
        assert self._disturbance_random is not None
        rng = self._disturbance_random if draws is None else draws.disturbance_streams
        self.state[idx] = start_disturbances(self.state[idx], rng, self.config, self._p[0], self.grids, regions,
                                             starts, b0, self._bias)

    def _task_draws(self, key: str, regions: np.ndarray, starts: np.ndarray, targets: np.ndarray) -> TaskDraws:
        """Every draw of these episodes, each task's from a stream of its own (evaluation)."""
        generators = task_generators(key, regions, starts, targets)
        self._draws = TaskDraws.draw(generators, self.config, self._heading_sigma, self._drifting, self._heading_error)
        return self._draws

    def _draw_tasks(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """k random tasks (regions, starts, targets), each region's from a pool refilled in blocks: one
        rejection-sampling pass costs ~300 µs of NumPy overhead whatever its size, and training
        restarts a few vehicles every step. One region draws no region (the same stream as ever)."""
        regions = (np.zeros(k, dtype=np.int64) if len(self.samplers) == 1
                   else self.np_random.integers(0, len(self.samplers), k))
        starts, targets = np.empty((k, 2)), np.empty((k, 2))
        for r in np.unique(regions):
            rows = np.flatnonzero(regions == r)
            pool = self._pools[r]
            refills = 0
            while len(pool[0]) < len(rows):
                if refills == MAX_TASK_REFILLS:  # only identifiable_tasks leaves a refill short
                    raise ValueError(f"region {self.grids[r].region.label()}: too few tasks without a ghost in "
                                     f"{refills} draws of {TASK_POOL_BLOCK}; train it without identifiable_tasks")
                fresh = self._fresh_tasks(r, max(len(rows), TASK_POOL_BLOCK))
                pool = (np.concatenate([pool[0], fresh[0]]), np.concatenate([pool[1], fresh[1]]))
                refills += 1
            starts[rows], targets[rows] = pool[0][:len(rows)], pool[1][:len(rows)]
            self._pools[r] = (pool[0][len(rows):], pool[1][len(rows):])
        return regions, starts, targets

    def _fresh_tasks(self, r: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``k`` new random tasks of region ``r``; with ``identifiable_tasks`` those with a ghost are
        dropped (~2 ms a task to look, and most draws rejected in a region where most tasks have one)."""
        starts, targets = self.samplers[r].sample(self.np_random, k)
        if not self.config.identifiable_tasks:
            return starts, targets
        if r not in self._signature_sets:
            self._signature_sets[r] = SignatureSets(self.samplers[r].grid, self.config)
        keep = ~self._signature_sets[r].ghosts(starts, targets).ghost
        return starts[keep], targets[keep]

    def _step_draws(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """This step's noise (n, 3) nT and heading-drift innovations (n,)."""
        if self._draws is not None:
            return self._draws.noise_at(self._t), self._draws.drift_at(self._t) if self._drifting else self._zero_drift
        drift = self._zero_drift
        if self._drifting:
            assert self._heading_random is not None
            drift = self._heading_random.standard_normal(n)
        return self._noise(n), drift

    def _noise(self, k: int, idx: np.ndarray | None = None) -> np.ndarray:
        """Noise for k vehicles (``idx``; default all), nT."""
        if not self.config.noise.is_noisy:
            return self._zero_noise[:k]
        draw = self.np_random.standard_normal((k, 3)) * self._sigma
        if len(self._scales):
            draw *= (self.noise_scale if idx is None else self.noise_scale[idx])[:, None]
        return draw

    # ------------------------------------------------------------------ stepping
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply actions (N, 2) in [-1, 1] (finite values outside are clipped). See BatchedEnv."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, ACT_DIM):
            raise ValueError(f"actions must have shape ({self.num_envs}, {ACT_DIM}), got {actions.shape}")
        n = self.num_envs
        reward, out = np.empty(n), np.zeros((n, 4), dtype=bool)
        self._t += 1
        noise, drift = self._step_draws(n)
        step_kernel(self._nodes, self._p, actions, self.active, noise, drift, self.state,
                     self.obs, reward, out)
        if out[0, O_BAD_ACTION]:
            raise ValueError("actions must be finite (got NaN or inf)")
        terminated, truncated, success = out[:, O_TERMINATED], out[:, O_TRUNCATED], out[:, O_SUCCESS]
        done = terminated | truncated
        final_obs = self.obs.astype(np.float32)
        info: dict[str, Any] = {"success": success, "final_obs": final_obs,
                                "episode_return": self._no_return, "episode_length": self._no_length}
        if not done.any():
            return final_obs, reward.astype(np.float32), terminated, truncated, info
        info["episode_return"] = np.where(done, self.ep_return, 0.0)
        info["episode_length"] = np.where(done, self.steps, 0).astype(np.int64)
        info["final_position"] = self.pos.copy()
        info["final_distance_km"] = np.where(done, self.dist_km, np.nan)
        ended = np.flatnonzero(done)
        if self.autoreset:
            self._begin(ended)
        else:
            self.active[ended] = False
        return self.obs.astype(np.float32), reward.astype(np.float32), terminated, truncated, info

    # ------------------------------------------------------------------ checkpointing
    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue exactly where this core is (for training checkpoints)."""
        return {"state": self.state.copy(), "obs": self.obs.copy(), "active": self.active.copy(),
                "start": self.start.copy(), "noise_scale": self.noise_scale.copy(),
                "pool_starts": np.concatenate([p[0] for p in self._pools]),
                "pool_targets": np.concatenate([p[1] for p in self._pools]),
                "pool_sizes": np.array([len(p[0]) for p in self._pools]), "rng": self.np_random.bit_generator.state,
                **({} if self._disturbance_random is None
                   else {"disturbance_rng": self._disturbance_random.bit_generator.state}),
                **({} if self._heading_random is None else {"heading_rng": self._heading_random.bit_generator.state})}

    def set_state(self, saved: dict[str, Any]) -> None:
        """Restore :meth:`get_state` of a core of this version (same number of vehicles; ValueError for a state of
        another shape, e.g. an older geomagnav's)."""
        state = np.asarray(saved["state"], dtype=np.float64)
        if state.shape != self.state.shape:
            raise ValueError(f"saved core state has shape {state.shape}, expected {self.state.shape}")
        self.state[:] = state
        self.obs[:] = saved["obs"]
        self.active[:] = saved["active"]
        self.start[:] = saved["start"]
        self.noise_scale[:] = saved["noise_scale"]
        starts = np.asarray(saved["pool_starts"], dtype=float).reshape(-1, 2)
        targets = np.asarray(saved["pool_targets"], dtype=float).reshape(-1, 2)
        sizes = np.asarray(saved["pool_sizes"], dtype=np.int64)
        if len(sizes) != len(self._pools) or sizes.sum() != len(starts):
            raise ValueError(f"saved task pools are for {len(sizes)} regions, this core has {len(self._pools)}")
        cuts = np.cumsum(sizes)[:-1]
        self._pools = list(zip(np.split(starts, cuts), np.split(targets, cuts), strict=True))
        self.np_random.bit_generator.state = saved["rng"]
        if self.config.disturbed:
            self._disturbance_random = derived_generator(self.np_random)
            if "disturbance_rng" in saved:
                self._disturbance_random.bit_generator.state = saved["disturbance_rng"]
        if self._heading_error:
            self._heading_random = derived_generator(self.np_random, "heading error")
            if "heading_rng" in saved:
                self._heading_random.bit_generator.state = saved["heading_rng"]

    # ------------------------------------------------------------------ truth, for evaluation only
    def true_field(self) -> np.ndarray:
        """The true field (X, Y, Z) (N, 3) nT at every vehicle, without the sensor's noise (privileged)."""
        return self.state[:, S_B:S_B + 3].copy()

    def true_gradients(self) -> np.ndarray:
        """The true field gradient ∂(X, Y, Z)/∂(n, e) (N, 3, 2) nT/km at every vehicle (privileged)."""
        if len(self.grids) == 1:
            return self.grid.gradients(self.pos[:, 0], self.pos[:, 1])
        out = np.empty((self.num_envs, 3, 2))
        for r in np.unique(self.region_index).astype(np.int64):
            rows = self.region_index == r
            out[rows] = self.grids[r].gradients(self.pos[rows, 0], self.pos[rows, 1])
        return out

    def disturbance(self) -> dict[str, np.ndarray]:
        """The disturbances of every vehicle's latest measurement (privileged, for evaluation and tests):
        ``elapsed_s`` since its start and the UTC time of day ``t_utc_s`` (s; the start time drawn
        per episode), the ``external`` field (N, 3) NED nT and the ``bias`` (N, 3) nT in the sensor's
        axes; zeros where disabled."""
        return disturbance_record(self.state, self.config, self._p[0])

    def heading_error(self) -> np.ndarray:
        """The heading reference's error ε (N,) rad of every vehicle's latest observation (privileged; zeros
        under a sensor without a reference or without an error)."""
        return self.state[:, S_HEADING_OFFSET] + self.state[:, S_HEADING_DRIFT]

    def truth(self) -> dict[str, np.ndarray]:
        """Copies of the true state: position (N, 2) km, heading rad, distance to target km, steps, path km."""
        return {"position": self.pos.copy(), "heading": self.heading.copy(), "distance_km": self.dist_km.copy(),
                "steps": self.steps.copy(), "path_km": self.path.copy(), "active": self.active.copy()}
