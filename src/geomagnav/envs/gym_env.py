"""`GeoMagNav-v0`: the single-vehicle Gymnasium view of :class:`~geomagnav.envs.core.NavCore`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from geomagnav.envs.config import NavConfig
from geomagnav.envs.core import ACT_DIM, NavCore
from geomagnav.envs.sensor import SensorName
from geomagnav.envs.tasks import Task
from geomagnav.field import FieldGrid

# Field components stay within ±70,000 nT on Earth; the bound leaves room for sensor noise.
OBS_BOUND_NT = 100_000.0


#: The keys ``GeoMagNavEnv.reset(options=...)`` accepts.
RESET_OPTIONS = ("task",)


def _task_option(options: object) -> Task | None:
    """The task of ``reset``'s options (None: a random one); ValueError for anything but None or a dict of
    :data:`RESET_OPTIONS`."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}; "
                         f"accepted keys: {', '.join(RESET_OPTIONS)}")
    unknown = sorted(map(repr, set(options) - set(RESET_OPTIONS)))
    if unknown:
        raise ValueError(f"unknown reset option(s) {', '.join(unknown)}; accepted keys: {', '.join(RESET_OPTIONS)}")
    task = options.get("task")
    if task is not None and not isinstance(task, Task):
        raise ValueError(f"options['task'] must be a geomagnav Task, got {type(task).__name__}")
    return task


class GeoMagNavEnv(gym.Env[np.ndarray, np.ndarray]):
    """Map-free geomagnetic navigation (Zhang et al., Sensors 2025, section 3.2).

    A vehicle in the 15°S–5°S, 10°E–20°E region must reach a destination of which it knows only
    the IGRF-14 field signature. It sees its magnetometer and that signature, nothing else.

    ## Plane and heading convention

    Positions are (n, e) km on the region's plane (grid northing, easting): EPSG:32333 in the
    paper's region, the UTM zone of the box's centre elsewhere (``geomagnav.field.region``). The
    heading φ is measured **clockwise from grid north** (0 = north, π/2 = east), wrapped to
    [-π, π); it starts uniform at random and is never observed.

    ## Action space: `Box(-1, 1, (2,), float32)`

    | index | meaning | mapping |
    |-------|---------|---------|
    | 0 | heading change ψ | ψ = π·a0 rad (``turn_mode="absolute"``: the new heading itself) |
    | 1 | step length L | L = 4 km + 1 km·a1, i.e. 3 to 5 km |

    Finite actions outside [-1, 1] are clipped; NaN, inf or a wrong shape raise ValueError.
    Kinematics (paper eq. 14): φ ← φ + ψ; n ← n + L cos φ; e ← e + L sin φ.

    ## Observation space: `Box(-1e5, 1e5, (6,), float32)`; (7,) with ``sensor="heading-ref"``

    | index | observation | unit |
    |-------|-------------|------|
    | 0, 1, 2 | ``sensor="ned"`` (default): measured X (north), Y (east), Z (down) | nT |
    |         | ``sensor="strapdown"``: measured B_fwd, B_right, B_down (below) | nT |
    |         | ``sensor="heading-ref"``: X, Y, Z resolved by the heading reference (its error ε turns X, Y) | nT |
    | 3, 4, 5 | X_t, Y_t, Z_t: the destination's signature in NED (exact), every sensor | nT |
    | 6 | ``sensor="heading-ref"`` only: the reference's heading φ + ε in [-π, π), bounded by ±π | rad |

    The measurement is the static field of the grid (IGRF-14) plus sensor noise (``noise``: none,
    Gaussian σ, RM3100), a fresh draw every step, plus the disturbances where configured (below).

    ## Sensor: `ned`, `strapdown` or `heading-ref`

    ``ned`` resolves the measurement in NED: the reading is the same whichever way the vehicle
    points, so it carries no heading. ``strapdown`` is a level three-axis magnetometer fixed to the
    hull, its axes forward, right and down; with the heading φ above (clockwise from grid north)

        B_fwd = X cos φ + Y sin φ,   B_right = −X sin φ + Y cos φ,   B_down = Z,

    and the noise σ of each axis of the noise model (e.g. RM3100's 44.3, 62.8, 117.2 nT) applies to
    the forward, right and down axes in that order. X, Y are geographic north and east while φ is a
    grid heading: the rotation neglects the meridian convergence between them (≤ 1.3° in the paper's
    region), which acts like a small addition to the declination.

    What the declination means for a map-free navigator: with X = H cos D, Y = H sin D the reading
    is (H cos(φ − D), −H sin(φ − D), Z), so its horizontal components give the vehicle its
    **magnetic** heading φ − D = atan2(−B_right, B_fwd). Its geographic (grid) heading differs by the
    local declination D, which it does not know without a map; D varies slowly (−6.5° to −0.2° over
    the paper's region). Rotating its reading by its magnetic heading puts it in the magnetic frame,
    (H, 0, Z), which it can compare with the target's H_t = hypot(X_t, Y_t) and Z_t; the target's
    own declination D_t = atan2(Y_t, X_t) follows from its signature, but the vehicle's does not,
    so the Y (declination) part of the signature no longer locates the vehicle. The target
    signature stays NED [X_t, Y_t, Z_t].

    ``heading-ref`` is that hull-fixed magnetometer resolved into NED by a heading reference with an
    error ε (``heading_error_deg``, ``--heading-error``; :mod:`geomagnav.envs.sensor.heading_reference`):
    the reading is the NED field turned by ε, X̂ = X cos ε − Y sin ε, Ŷ = X sin ε + Y cos ε, Ẑ = Z, and
    observation 6 is the reference's heading φ + ε. With ε = 0 its reading is ``ned``'s exactly.

    ## Disturbances of the measurement (all off by default)

    | option (default) | added to the measurement (indices 0-2) | unit |
    |------------------|----------------------------------------|------|
    | ``external="quiet"`` | the Sq daily variation (ΔX, ΔY, ΔZ) of local time and latitude, below | nT |
    | ``external="storm"`` | Sq plus a storm: ΔH = D cos λ_m along magnetic north, ΔZ = −0.362 D sin λ_m | nT |
    | ``speed_m_s`` (2) | none itself: the clock t = t0 + path_km · 1000 / speed of the variation | m/s |
    | ``bias_nT`` (0, 0, 0) | ± each axis's magnitude in the sensor's axes (NED; strapdown: fwd, right, down) | nT |

    Sq: ΔX = 30 cos λ cos 3λ · cos² φ, ΔY = −15 cos λ sin 3λ · sin 2φ, ΔZ = −20 cos λ sin 3λ · cos² φ
    (nT), φ = π (LT − 11.5 h) / 14 h within 4.5–18.5 LT, 0 at night; LT = UT + longitude / 15°.
    Storm: D = +20 nT for 3 h after the onset, down to −150 nT over 6 h (half a cosine), then
    −150 nT · e^(−t / 12 h); λ_m the geomagnetic latitude (IGRF-14 2025 dipole). Drawn per episode
    (from a stream of their own, derived from ``np_random`` without drawing from it): t0, the UTC time
    of day at the start, uniform in [0, 24 h); the time of the storm's minimum, uniform over the
    task's straight flight time from the start; the bias's sign on each axis, + or − with
    probability 1/2.

    λ, the longitude of LT and the declination the storm follows are those of the task's start: the
    variation is uniform over a task and changes with time only, evaluated at the time of each
    measurement (the end of the step, or the stop inside it; the start at reset). Formulas,
    amplitudes and sources: :mod:`geomagnav.envs.external`.

    What they change: **only the measurement**. The destination's signature (indices 3-5) is the
    static field of the grid (the model's core field, and its crust where the model has one) at the
    destination; the arrival test (``success_on="true"``) reads the static field along the step; the
    reward reads the static field. (``success_on="measured"``, the paper's literal reading, tests the
    measurement, disturbances included.) Same task, same actions: same positions,
    arrival and rewards with or without them. A navigator misled by them shows in the final true
    distance and the false-success rate (a declared success far from the target), which evaluation
    reports. With none of them, the env draws exactly what it drew before they existed.

    ## Reward

    | event | reward |
    |-------|--------|
    | success | r_goal (10) |
    | otherwise | α(d_{j−1} − d_j) + β(π/4 − \\|wrap(φ_j − φ*_j)\\|), α = 10, β = 0.1 |

    d is the normalized geomagnetic distance (eq. 6) of the true field, φ* the MPSC heading of
    the true local gradient: trainer signals that no observation carries.

    ## Episode end

    - terminated, success: the normalized distance (eq. 6, denominators max(|B_t,i − B_0,i|,
      100 nT)) of the **true** field to the target signature falls below ζ = 0.008 somewhere
      along the step just flown; the vehicle stops at that point (``success_on="measured"``:
      the noisy measurement at the step's end, the paper's literal reading);
    - terminated, failure: the vehicle left the navigable area;
    - truncated, failure: the step budget (400 steps) ran out.

    ## Info (the truth, for evaluation only — navigators never read it)

    ``position_km`` (n, e), ``heading_rad``, ``distance_km`` to the target, ``steps``, ``path_km``,
    ``success``.

    ## Arguments

    ``config`` (:class:`NavConfig`; ``external``, ``speed_m_s``, ``bias_nT`` above), ``grid`` (a prebuilt
    :class:`FieldGrid`), ``noise``
    (shortcut for ``config.noise``), ``sensor`` (shortcut for ``config.sensor``: ``"ned"`` or
    ``"strapdown"``, e.g. ``gym.make("GeoMagNav-v0", sensor="strapdown")``).
    ``reset(options={"task": Task})`` runs a given task (ValueError when its start already meets the
    target's signature); ``options`` None, ``{}`` or ``{"task": None}`` draws a random one. Any other key,
    or options that are not a dict, raise ValueError naming the accepted keys: a misspelt option never
    runs a random task unnoticed. ``step`` before the first successful ``reset`` raises
    ``gymnasium.error.ResetNeeded`` (also when the env is used without gym.make's order check).
    ``gym.make("geomagnav:GeoMagNav-v0")`` needs no prior ``import geomagnav``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, config: NavConfig | None = None, grid: FieldGrid | None = None,
                 noise: str | float | None = None, sensor: SensorName | None = None) -> None:
        config = config or NavConfig()
        if noise is not None:
            config = config.replace(noise=noise)
        if sensor is not None:
            config = config.replace(sensor=sensor)
        self.core = NavCore(1, config, grid, autoreset=False)
        self.config = config
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
        bound = np.full(self.core.obs_dim, OBS_BOUND_NT, dtype=np.float32)
        bound[6:] = np.pi  # the observed heading (rad)
        self.observation_space = gym.spaces.Box(-bound, bound, dtype=np.float32)
        self._needs_reset = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        task = _task_option(options)
        self._needs_reset = True  # until this reset succeeds: a refused task leaves no episode to step
        super().reset(seed=seed)
        if seed is not None or self.core.np_random is not self.np_random:
            self.core.use_generator(self.np_random)  # every draw comes from the env's own generator
        if task is None:
            obs = self.core.reset()
        else:
            region = self.core.grid.region
            start, target = region.to_plane(*task.start), region.to_plane(*task.target)
            obs = self.core.reset(starts=np.array([start]), targets=np.array([target]))
        self._needs_reset = False
        return obs[0], self._info(False)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._needs_reset:  # the core's state before any reset is no episode: it would report one ended
            raise gym.error.ResetNeeded("GeoMagNav-v0: step() before reset(); call reset() first")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (ACT_DIM,):
            raise ValueError(f"action must have shape ({ACT_DIM},), got {action.shape}")
        obs, reward, terminated, truncated, info = self.core.step(action[None])
        # Gymnasium leaves stepping past an episode's end undefined; here the vehicle just moves on.
        self.core.active[0] = True
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), self._info(bool(info["success"][0]))

    def _info(self, success: bool) -> dict[str, Any]:
        core = self.core
        return {"position_km": core.pos[0].copy(), "heading_rad": float(core.heading[0]),
                "distance_km": float(core.dist_km[0]), "steps": int(core.steps[0]),
                "path_km": float(core.path[0]), "success": success}
