"""The batched navigation core: N vehicles stepped at once (the one implementation of the dynamics).

The Gymnasium env (:mod:`geomagnav.envs.gym_env`) and the Stable-Baselines3 VecEnv
(:mod:`geomagnav.envs.vec_env`) are thin views of this class. Its step is one numba kernel over
the vehicles: NumPy alone needs ~70 small array operations a step, which costs ~50 µs for a single
vehicle and misses both the single-env and the batched speed targets.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from gymnasium.utils import seeding

from geomagnav.envs.config import NavConfig
from geomagnav.envs.external import (
    DAY_S,
    EXTERNAL_CODE,
    S_PER_DEG_LON,
    STORM_INITIAL_H,
    STORM_MAIN_H,
    external_ned,
    sq_latitude_factors,
    storm_axes,
)
from geomagnav.envs.guidance import mpsc_displacement, wrap_angle
from geomagnav.envs.identifiability import SignatureSets
from geomagnav.envs.sensor import MEASURE_BODY, MEASURE_NED, MEASURE_REFERENCED, get_sensor, ned_from_body
from geomagnav.envs.tasks import TaskSampler
from geomagnav.field import FieldGrid
from geomagnav.field.grid import LATLON, N_CHANNELS, interp_point

OBS_DIM = 6
ACT_DIM = 2
TASK_POOL_BLOCK = 64
#: Pool refills one draw may take before it gives up (only ``identifiable_tasks`` leaves a refill short).
MAX_TASK_REFILLS = 1000


@numba.njit(cache=True)
def _normalized_distance(bt: np.ndarray, b: np.ndarray, inv_d: np.ndarray) -> float:
    s = 0.0
    for i in range(3):
        r = (bt[i] - b[i]) * inv_d[i]
        s += r * r
    return math.sqrt(s)


@numba.njit(cache=True)
def _segment_min_distance(b0: np.ndarray, b1: np.ndarray, bt: np.ndarray, inv_d: np.ndarray) -> tuple[float, float]:
    """Smallest normalized distance to ``bt`` along a step whose field goes linearly from b0 to b1.

    Returns (d_min, t*) with t* in [0, 1] the fraction of the step where it is reached. Over a
    3-5 km step the main field is linear to ~0.1 nT, so this is the minimum a magnetometer
    sampling continuously along the step would see.
    """
    num = 0.0
    den = 0.0
    for i in range(3):
        wa = (b1[i] - b0[i]) * inv_d[i]
        num += (bt[i] - b0[i]) * inv_d[i] * wa
        den += wa * wa
    t = min(max(num / den, 0.0), 1.0) if den > 0.0 else 1.0
    s = 0.0
    for i in range(3):
        r = (bt[i] - b0[i] - t * (b1[i] - b0[i])) * inv_d[i]
        s += r * r
    return math.sqrt(s), t


@numba.njit(cache=True)
def _measure(meas: np.ndarray, b: np.ndarray, noise: np.ndarray, heading: float, hull_fixed: bool) -> None:
    """The measured field in NED: ``b`` plus the noise, drawn per NED axis, or for a hull-fixed
    magnetometer per body axis (forward, right, down) and rotated into NED here by the true heading, so
    that :func:`_write_obs` returns the rotated field plus exactly that body-axis draw."""
    if hull_fixed:
        c, s = math.cos(heading), math.sin(heading)
        meas[0] = b[0] + (c * noise[0] - s * noise[1])
        meas[1] = b[1] + (s * noise[0] + c * noise[1])
        meas[2] = b[2] + noise[2]
    else:
        for i in range(3):
            meas[i] = b[i] + noise[i]


@numba.njit(cache=True)
def _write_obs(obs: np.ndarray, meas: np.ndarray, bt: np.ndarray, heading: float, measure: float,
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
def _disturb(meas: np.ndarray, s: np.ndarray, p: np.ndarray, hull_fixed: bool, scratch: np.ndarray) -> None:
    """Add the disturbances to a measurement ``meas`` (NED, nT) of the vehicle of state row ``s`` at the
    time it has flown to (``s[S_PATH]`` km at ``1 / p[P_S_PER_KM]`` km/s after its start): the external
    variation (NED) and the bias (sensor axes: rotated by the heading for a hull-fixed magnetometer, as
    :func:`_measure` does the noise). ``scratch``: (3,) room for the external field."""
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
def _disturb_rows(meas: np.ndarray, state: np.ndarray, idx: np.ndarray, p: np.ndarray,
                  hull_fixed: bool) -> None:  # pragma: no cover - compiled
    """:func:`_disturb` of the measurements ``meas`` (k, 3) of vehicles ``idx`` (k,)."""
    scratch = np.empty(3)
    for j in range(idx.shape[0]):
        _disturb(meas[j], state[idx[j]], p, hull_fixed, scratch)


# Columns of the packed per-vehicle state (one array keeps numba's per-argument dispatch cost low).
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
#: Columns of checkpoints written by older versions (restored with the later columns at zero).
N_STATE_BEFORE_DISTURBANCES, N_STATE_BEFORE_HEADING_ERROR = 20, 32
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


@numba.njit(cache=True)
def _step_kernel(nodes, params, actions, active, noise, drift_noise, state, obs, reward, out):  # pragma: no cover
    """Advance every active vehicle by one action; see :class:`NavCore` for the semantics.

    ``nodes`` (R, NI, NJ, C): the grids of the R regions (NaN-padded to one shape); ``params`` (R, N_PARAMS);
    ``drift_noise`` (N,): standard normal draws of the heading reference's drift (zeros without one)."""
    buf = np.empty(N_CHANNELS)
    meas = np.empty(3)
    db = np.empty(3)
    p = params[0]
    absolute_turn, success_on_true = p[P_ABSOLUTE] > 0, p[P_SUCCESS_TRUE] > 0
    measure = p[P_MEASURE]
    hull_fixed = measure != MEASURE_NED
    disturbed = p[P_EXTERNAL] > 0 or p[P_BIASED] > 0
    drifting = measure == MEASURE_REFERENCED and p[P_DRIFT_SIGMA] > 0
    for k in range(state.shape[0]):
        if not (np.isfinite(actions[k, 0]) and np.isfinite(actions[k, 1])):
            out[0, O_BAD_ACTION] = True
            return
    for k in range(state.shape[0]):
        s = state[k]
        reward[k] = 0.0
        out[k, O_TERMINATED] = False
        out[k, O_TRUNCATED] = False
        out[k, O_SUCCESS] = False
        if not active[k]:
            continue
        a0 = min(max(actions[k, 0], -1.0), 1.0)
        a1 = min(max(actions[k, 1], -1.0), 1.0)
        psi = p[P_MAX_TURN] * a0
        phi = wrap_angle(psi if absolute_turn else s[S_HEADING] + psi)
        length = p[P_STEP_MID] + p[P_STEP_HALF] * a1
        n_prev, e_prev = s[S_N], s[S_E]
        s[S_N] += length * math.cos(phi)
        s[S_E] += length * math.sin(phi)
        s[S_HEADING] = phi
        s[S_PATH] += length
        s[S_STEPS] += 1.0
        s[S_DIST] = math.hypot(s[S_TN] - s[S_N], s[S_TE] - s[S_E])
        if drifting:  # Gauss-Markov over the distance flown (geomagnav.envs.sensor.heading_reference)
            rho = math.exp(-length / p[P_DRIFT_KM])
            innovation = math.sqrt(1.0 - rho * rho) * p[P_DRIFT_SIGMA] * drift_noise[k]
            s[S_HEADING_DRIFT] = rho * s[S_HEADING_DRIFT] + innovation
        r = int(s[S_REGION])  # the grid and box of the vehicle's region; the other constants are shared
        # a NaN lat/lon is padding beyond the region's own grid: off the grid as much as past its edge
        on_grid = (interp_point(nodes[r], params[r, P_N0], params[r, P_E0], params[r, P_INV_H], s[S_N], s[S_E], 0,
                                N_CHANNELS, buf)
                   and not math.isnan(buf[9]))
        inside = (on_grid and params[r, P_BOX] <= buf[9] <= params[r, P_BOX + 1]
                  and params[r, P_BOX + 2] <= buf[10] <= params[r, P_BOX + 3])
        if not on_grid:  # only reachable with a grid margin smaller than a step
            buf[:] = 0.0
        _measure(meas, buf, noise[k], phi, hull_fixed)
        if disturbed:  # at the time of the step's end; db is free until the reward below
            _disturb(meas, s, p, hull_fixed, db)
        bt, inv_d, b_prev = s[S_BT:S_BT + 3], s[S_INV_D:S_INV_D + 3], s[S_B:S_B + 3]
        d_true = _normalized_distance(bt, buf, inv_d)
        if success_on_true:
            d_test, t_hit = _segment_min_distance(b_prev, buf, bt, inv_d)
        else:
            d_test, t_hit = _normalized_distance(bt, meas, inv_d), 1.0
        if d_test < p[P_ZETA] and (inside or t_hit < 1.0):
            if t_hit < 1.0:  # the signature was met inside this step: the vehicle stops there
                s[S_N] = n_prev + t_hit * (s[S_N] - n_prev)
                s[S_E] = e_prev + t_hit * (s[S_E] - e_prev)
                s[S_PATH] -= (1.0 - t_hit) * length
                s[S_DIST] = math.hypot(s[S_TN] - s[S_N], s[S_TE] - s[S_E])
                for i in range(3):
                    buf[i] = b_prev[i] + t_hit * (buf[i] - b_prev[i])
                _measure(meas, buf, noise[k], phi, hull_fixed)
                if disturbed:  # at the time the vehicle reached the stop (its path just shortened)
                    _disturb(meas, s, p, hull_fixed, db)
            out[k, O_SUCCESS] = True
            out[k, O_TERMINATED] = True
            r = p[P_R_GOAL]
        else:
            for i in range(3):
                db[i] = bt[i] - buf[i]
            dn, de = mpsc_displacement(buf[3:9], db, inv_d)
            heading_term = 0.0 if math.isnan(dn) else math.pi / 4 - abs(wrap_angle(phi - math.atan2(de, dn)))
            r = p[P_ALPHA] * (s[S_D_PREV] - d_true) + p[P_BETA] * heading_term
            if not inside:
                out[k, O_TERMINATED] = True
            elif s[S_STEPS] >= p[P_MAX_STEPS]:
                out[k, O_TRUNCATED] = True
        s[S_D_PREV] = d_true
        for i in range(3):
            b_prev[i] = buf[i]
        reward[k] = r
        s[S_RETURN] += r
        _write_obs(obs[k], meas, bt, phi, measure, s[S_HEADING_OFFSET] + s[S_HEADING_DRIFT])


def _derived_generator(rng: np.random.Generator, purpose: str = "") -> np.random.Generator:
    """A stream of its own (the disturbances', or with ``purpose`` another's), derived from ``rng``'s state
    without drawing from it: the env's other draws (tasks, headings, noise) are the same with and without
    disturbances or a heading error, so that runs with and without them are paired, and without them the
    env is what it always was."""
    digest = hashlib.sha256((repr(rng.bit_generator.state) + purpose).encode()).digest()
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int.from_bytes(digest[:16], "little"))))


def _stack_nodes(grids: list[FieldGrid]) -> np.ndarray:
    """The grids' nodes as one (R, NI, NJ, C) array for the kernel, NaN-padded to the largest shape
    (one region: a view, no copy)."""
    if len(grids) == 1:
        return grids[0].nodes[None]
    ni, nj = max(g.shape[0] for g in grids), max(g.shape[1] for g in grids)
    nodes = np.full((len(grids), ni, nj, N_CHANNELS), np.nan)
    for r, g in enumerate(grids):
        nodes[r, :g.shape[0], :g.shape[1]] = g.nodes
    return nodes


class NavCore:
    """N geomagnetic-navigation episodes stepped together; implements :class:`BatchedEnv`.

    With ``autoreset=True`` (training) a vehicle whose episode ended starts a new random task in
    the same call, and ``info["final_obs"]`` keeps its last observation. With ``autoreset=False``
    (evaluation on fixed tasks) a vehicle whose episode ended is frozen: its later actions are
    ignored and it reports zero reward and no further ends.

    All randomness (tasks, initial headings, noise) comes from ``self.np_random``, seeded by
    :meth:`reset`. The state (``pos``, ``heading``, ``target``…) is the truth; navigators never see it.

    With several regions (``config.regions``) every episode begins in one of them, drawn uniformly,
    and the vehicle's position is on that region's plane (``region_index`` says which); one kernel
    call steps the vehicles of all regions. ``grid`` is then the grid of the first region.
    """

    obs_dim = OBS_DIM
    act_dim = ACT_DIM

    def __init__(self, num_envs: int, config: NavConfig | None = None,
                 grid: FieldGrid | Sequence[FieldGrid] | None = None, autoreset: bool = True) -> None:
        """``grid``: the grid of ``config.grid`` (or, with ``config.regions``, one grid per region, in
        order); loaded from the cache when not given."""
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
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
        lo, hi = cfg.step_km
        self._p = np.zeros((len(grids), N_PARAMS))
        for p, g in zip(self._p, grids, strict=True):
            p[[P_N0, P_E0, P_INV_H]] = g.n0, g.e0, g.inv_h
            p[P_BOX:P_BOX + 4] = g.region.lat_min, g.region.lat_max, g.region.lon_min, g.region.lon_max
        self._p[:, P_STEP_MID:P_MAX_STEPS + 1] = ((lo + hi) / 2, (hi - lo) / 2, cfg.max_turn_rad, cfg.zeta,
                                                  cfg.r_goal, cfg.alpha, cfg.beta, cfg.max_steps)
        self._p[:, [P_ABSOLUTE, P_MEASURE, P_SUCCESS_TRUE]] = (cfg.turn_mode == "absolute", self.sensor.measure,
                                                               cfg.success_on == "true")
        self._heading_sigma = (math.radians(cfg.heading_error_deg), math.radians(cfg.heading_drift_deg))
        self._p[:, [P_DRIFT_SIGMA, P_DRIFT_KM]] = self._heading_sigma[1], cfg.heading_drift_km
        self._p[:, [P_EXTERNAL, P_S_PER_KM, P_BIASED]] = (EXTERNAL_CODE[cfg.external], 1000.0 / cfg.speed_m_s,
                                                          any(b > 0 for b in cfg.bias_nT))
        self._bias = np.asarray(cfg.bias_nT, dtype=np.float64)
        self._nodes = _stack_nodes(grids)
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
        self._disturbance_random = _derived_generator(rng) if self.config.disturbed else None
        self._heading_random = _derived_generator(rng, "heading error") if self._heading_error else None

    @property
    def _heading_error(self) -> bool:
        """Whether the sensor's heading reference has an error (draws are made only then)."""
        return self.sensor.observes_heading and self.config.heading_error_deg > 0

    def reset(self, seed: int | None = None, starts: np.ndarray | None = None,
              targets: np.ndarray | None = None, regions: np.ndarray | None = None) -> np.ndarray:
        """Start all N episodes: random tasks, or the given plane points (N, 2) km (on the planes of
        ``regions`` (N,), indices into ``config.regions``; default the first). Returns obs."""
        if seed is not None:
            self.seed(seed)
        self.active[:] = True
        self._begin(np.arange(self.num_envs), starts, targets, regions)
        return self.obs.astype(np.float32)

    def _begin(self, idx: np.ndarray, starts: np.ndarray | None = None, targets: np.ndarray | None = None,
               regions: np.ndarray | None = None) -> None:
        """(Re)start the episodes of vehicles ``idx`` on new tasks."""
        k = len(idx)
        given = starts is not None and targets is not None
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
        heading = self.np_random.uniform(-math.pi, math.pi, k)
        denom = np.maximum(np.abs(bt - b0), self.config.denominator_floor_nT)
        d0 = np.sqrt((((bt - b0) / denom) ** 2).sum(axis=1))
        if given:
            self._check_not_arrived(idx, d0, np.hypot(*(targets - starts).T))
        if len(self._scales) and self.config.noise.is_noisy:
            self.noise_scale[idx] = self.np_random.choice(self._scales, k)
        noise = self._noise(k, idx)
        hull_fixed = self.sensor.hull_fixed
        meas = b0 + (ned_from_body(noise, heading) if hull_fixed else noise)  # as the kernel's _measure
        self.pos[idx], self.start[idx], self.target[idx], self.heading[idx] = starts, starts, targets, heading
        self.bt[idx], self.inv_d[idx], self.state[idx, S_B:S_B + 3] = bt, 1.0 / denom, b0
        self.steps[idx], self.path[idx], self.ep_return[idx], self.region_index[idx] = 0, 0.0, 0.0, regions
        self.d_prev[idx] = d0
        self.dist_km[idx] = np.hypot(*(targets - starts).T)
        if self.config.disturbed:  # only then: without disturbances the stream of draws is what it was
            self._begin_disturbances(idx, regions, starts, b0)
            _disturb_rows(meas, self.state, np.asarray(idx, dtype=np.int64), self._p[0], hull_fixed)
        self.state[idx, S_HEADING_OFFSET:S_HEADING_DRIFT + 1] = 0.0
        if self._heading_error:  # the offset and the drift's start, stationary (their own stream)
            assert self._heading_random is not None
            self.state[idx, S_HEADING_OFFSET:S_HEADING_DRIFT + 1] = \
                self._heading_random.standard_normal((k, 2)) * self._heading_sigma
        error = self.state[idx, S_HEADING_OFFSET] + self.state[idx, S_HEADING_DRIFT]
        for j, i in enumerate(idx):
            _write_obs(self.obs[i], meas[j], bt[j], heading[j], self.sensor.measure, error[j])

    def _begin_disturbances(self, idx: np.ndarray, regions: np.ndarray, starts: np.ndarray, b0: np.ndarray) -> None:
        """Draw this episode's start time, storm onset and bias signs (each only where enabled, in that
        order, from the disturbances' own stream: :func:`_derived_generator`) and fix the external
        variation's constants of the task's start (its latitude, longitude and declination)."""
        cfg, k, rows, rng = self.config, len(idx), self.state[idx], self._disturbance_random
        assert rng is not None
        if cfg.external != "none":
            t0 = rng.uniform(0.0, DAY_S, k)
            rows[:, S_T0] = t0
            if cfg.external == "storm":  # its minimum uniform over the task's straight flight time
                straight_s = rows[:, S_DIST] * self._p[0, P_S_PER_KM]
                rows[:, S_ONSET] = rng.uniform(0.0, 1.0, k) * straight_s - (STORM_INITIAL_H + STORM_MAIN_H) * 3600.0
            latlon = np.empty((k, 2))
            for r in np.unique(regions):
                at = regions == r
                latlon[at] = self.grids[r].sample(starts[at, 0], starts[at, 1], LATLON)
            rows[:, S_LT0] = t0 + latlon[:, 1] * S_PER_DEG_LON
            rows[:, S_SQ:S_SQ + 3] = sq_latitude_factors(latlon[:, 0])
            rows[:, S_STORM:S_STORM + 3] = storm_axes(latlon[:, 0], latlon[:, 1], np.arctan2(b0[:, 1], b0[:, 0]))
        if self._p[0, P_BIASED] > 0:
            rows[:, S_BIAS:S_BIAS + 3] = np.where(rng.random((k, 3)) < 0.5, -1.0, 1.0) * self._bias
        self.state[idx] = rows

    def _check_not_arrived(self, idx: np.ndarray, d0: np.ndarray, km: np.ndarray) -> None:
        """Refuse given tasks whose start already passes the success test (start == target, or under
        ~0.1–0.9 km apart, docs/environment.md): they would "succeed" in one step with an undefined
        SPL. Random tasks are ``task_km`` apart and never arrive at the start."""
        arrived = np.flatnonzero(d0 < self.config.zeta)
        if len(arrived):
            j = int(arrived[0])
            raise ValueError(f"task {int(idx[j])}: its start already meets the target's signature (normalized "
                             f"distance {d0[j]:.3g} < zeta {self.config.zeta:g}; start and target {km[j]:.3g} km "
                             "apart): nothing to navigate")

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
        drift = self._zero_drift
        if self._heading_error and self._p[0, P_DRIFT_SIGMA] > 0:
            assert self._heading_random is not None
            drift = self._heading_random.standard_normal(n)
        _step_kernel(self._nodes, self._p, actions, self.active, self._noise(n), drift, self.state,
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
        """Restore :meth:`get_state` (same number of vehicles)."""
        state = np.asarray(saved["state"], dtype=np.float64)
        older = {N_STATE_BEFORE_DISTURBANCES: not self.config.disturbed, N_STATE_BEFORE_HEADING_ERROR: True}
        if state.ndim == 2 and len(state) == self.num_envs and older.get(state.shape[1], False) \
                and not self._heading_error:
            state = np.concatenate([state, np.zeros((self.num_envs, N_STATE - state.shape[1]))], axis=1)
        if state.shape != self.state.shape:
            raise ValueError(f"saved core state has shape {state.shape}, expected {self.state.shape}")
        self.state[:] = state
        self.obs[:] = saved["obs"]
        self.active[:] = saved["active"]
        self.start[:] = saved["start"]
        self.noise_scale[:] = saved.get("noise_scale", 1.0)  # absent in checkpoints before the curriculum
        starts = np.asarray(saved["pool_starts"], dtype=float).reshape(-1, 2)
        targets = np.asarray(saved["pool_targets"], dtype=float).reshape(-1, 2)
        sizes = np.asarray(saved.get("pool_sizes", [len(starts)]), dtype=np.int64)  # one pool before regions
        if len(sizes) != len(self._pools) or sizes.sum() != len(starts):
            raise ValueError(f"saved task pools are for {len(sizes)} regions, this core has {len(self._pools)}")
        cuts = np.cumsum(sizes)[:-1]
        self._pools = list(zip(np.split(starts, cuts), np.split(targets, cuts), strict=True))
        self.np_random.bit_generator.state = saved["rng"]
        if self.config.disturbed:
            self._disturbance_random = _derived_generator(self.np_random)
            if "disturbance_rng" in saved:
                self._disturbance_random.bit_generator.state = saved["disturbance_rng"]
        if self._heading_error:
            self._heading_random = _derived_generator(self.np_random, "heading error")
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
        cfg, s = self.config, self.state
        elapsed = s[:, S_PATH] * self._p[0, P_S_PER_KM]
        external = np.zeros((self.num_envs, 3))
        if cfg.external != "none":
            for k in range(self.num_envs):
                external_ned(external[k], s[k, S_LT0], elapsed[k], s[k, S_ONSET], s[k, S_SQ:S_SQ + 3],
                             s[k, S_STORM:S_STORM + 3], cfg.external == "storm")
        on = cfg.external != "none"
        return {"elapsed_s": elapsed, "t_utc_s": (s[:, S_T0] + elapsed) % DAY_S if on else np.zeros(self.num_envs),
                "external": external,
                "bias": s[:, S_BIAS:S_BIAS + 3].copy() if self._p[0, P_BIASED] > 0 else np.zeros((self.num_envs, 3))}

    def heading_error(self) -> np.ndarray:
        """The heading reference's error ε (N,) rad of every vehicle's latest observation (privileged; zeros
        under a sensor without a reference or without an error)."""
        return self.state[:, S_HEADING_OFFSET] + self.state[:, S_HEADING_DRIFT]

    def truth(self) -> dict[str, np.ndarray]:
        """Copies of the true state: position (N, 2) km, heading rad, distance to target km, steps, path km."""
        return {"position": self.pos.copy(), "heading": self.heading.copy(), "distance_km": self.dist_km.copy(),
                "steps": self.steps.copy(), "path_km": self.path.copy(), "active": self.active.copy()}
