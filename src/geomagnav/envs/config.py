"""Every constant of the navigation POMDP in one documented dataclass."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

from geomagnav.envs.external import External, check_external
from geomagnav.envs.noise import MAX_SIGMA_NT, NoiseModel, parse_noise
from geomagnav.envs.sensor import SENSORS, SensorName, check_sensor, get_sensor, parse_bias
from geomagnav.envs.sensor.heading_reference import DRIFT_FRACTION, DRIFT_KM
from geomagnav.envs.tasks import DEFAULT_MAX_KM, DEFAULT_MIN_KM
from geomagnav.field import GridSpec, Region

#: The range of ``NavConfig.speed_m_s`` (m/s): slower, a task lasts years; faster than any vehicle
#: that navigates by 3-5 km steps near the ground (the clock then barely moves).
MIN_SPEED_M_S, MAX_SPEED_M_S = 0.01, 1000.0
#: The largest heading error accepted (degrees, 1σ): beyond it a heading reference tells nothing.
MAX_HEADING_ERROR_DEG = 30.0


@dataclass(frozen=True)
class NavConfig:
    """Configuration of :class:`geomagnav.envs.core.NavCore` and the envs built on it.

    Units: km, radians, nT. The defaults are the paper's protocol (section 3.2) with the choices
    the paper leaves open made as documented in ``docs/environment.md``.
    """

    grid: GridSpec = field(default_factory=GridSpec)
    """The field grid (region, field model, date, height, spacing)."""
    regions: tuple[Region, ...] = ()
    """Several regions (world training): each episode begins in one of them, drawn uniformly, on
    its own grid, which takes its date, height and spacing from ``grid``; empty: ``grid``'s region."""
    noise: NoiseModel = field(default_factory=NoiseModel)
    """Magnetometer noise added to every measurement (the target signature is exact)."""
    noise_scales: tuple[float, ...] = ()
    """Training curriculum: each episode draws one of these factors (uniformly) and scales the
    noise σ by it, e.g. (0, 0.25, 0.5, 1) with ``noise`` 100 nT; empty = always the full σ."""
    step_km: tuple[float, float] = (3.0, 5.0)
    """Step length range: a1 in [-1, 1] maps linearly onto it (paper: 3 to 5 km)."""
    max_turn_rad: float = math.pi
    """a0 in [-1, 1] maps to a heading change ψ = max_turn · a0 (paper: ψ in [-π, π))."""
    turn_mode: Literal["relative", "absolute"] = "relative"
    """``relative``: φ ← φ + ψ (paper eq. 14); ``absolute``: φ ← ψ, a compass heading command."""
    sensor: SensorName = "ned"
    """The magnetometer, by its registered name (:mod:`geomagnav.envs.sensor`). ``ned``: the measurement is
    resolved in NED, the paper's literal reading; ``strapdown``: a level magnetometer fixed to the hull reads
    (forward, right, down) body components, its noise drawn per body axis; ``heading-ref``: that reading
    resolved into NED by a heading reference with an error, its heading observed too."""
    heading_error_deg: float = 0.0
    """The heading reference's error (``heading-ref`` only; :mod:`geomagnav.envs.sensor.heading_reference`):
    1σ of the per-episode offset, degrees; a Gauss–Markov drift of stationary 1σ ``DRIFT_FRACTION`` of it
    comes on top. 0: the reference is exact."""
    heading_drift_km: float = DRIFT_KM
    """Correlation distance of the heading reference's drift (km flown)."""
    zeta: float = 0.008
    """Success threshold on the normalized geomagnetic distance (paper eq. 6)."""
    denominator_floor_nT: float = 100.0
    """Floor on each per-component denominator |B_t,i − B_0,i| of eq. (6), nT."""
    success_on: Literal["measured", "true"] = "true"
    """What the success test reads. ``true``: the true field along the step just flown (the
    vehicle stops where it meets the target signature; a simulator's arrival check, which no
    observation carries). ``measured``: the vehicle's noisy measurement at the end of the step,
    the paper's literal reading, which in this region cannot confirm arrival under 100 nT noise
    (docs/environment.md)."""
    r_goal: float = 10.0
    """Reward on success."""
    alpha: float = 10.0
    """Weight of the progress term α(d_{j−1} − d_j), d the normalized distance of the true field."""
    beta: float = 0.1
    """Weight of the heading term β(π/4 − |wrap(φ_j − φ*_j)|), φ* the MPSC heading of the true
    local gradient (a trainer signal; no navigator sees it)."""
    max_steps: int = 400
    """Step budget (truncation): 3.2× the steps of the longest task flown straight at 4 km."""
    task_km: tuple[float, float] = (DEFAULT_MIN_KM, DEFAULT_MAX_KM)
    """Straight-line distance range of random tasks."""
    identifiable_tasks: bool = False
    """Random tasks only where the target's H and Z do not recur farther than 25 km from it (no ghost,
    :mod:`geomagnav.envs.identifiability`: the tasks a map-free strapdown navigator can tell apart). A
    training option (``geomagnav train --identifiable-tasks``): it reads the field map to choose tasks,
    which no navigator sees. ~2 ms a task to look, most draws rejected where most tasks have a ghost: a
    world DAgger run trains 1.6–5× as long (CHANGELOG.md)."""
    # Disturbances of the measurement: none of them changes the target signature, the
    # success test or the reward, which read the static field (docs/environment.md, "Disturbances").
    external: External = "none"
    """External variation added to every measurement (:mod:`geomagnav.envs.external`): ``none``,
    ``quiet`` (the Sq daily variation) or ``storm`` (a geomagnetic storm on top of it)."""
    speed_m_s: float = 2.0
    """Vehicle speed (m/s): the clock of the external variation, t = t0 + path_km · 1000 / speed
    (an AUV's 2 m/s by default: a 4 km step lasts 33 min)."""
    bias_nT: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Constant sensor bias magnitude per sensor axis (nT; hard iron), unknown to the navigator, in the
    sensor's own axes (NED for ``ned``, forward/right/down for ``strapdown``); each episode draws its
    sign per axis (:mod:`geomagnav.envs.sensor`)."""

    def __post_init__(self) -> None:
        lo, hi = self.step_km
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"step_km must satisfy 0 < min <= max, got {self.step_km}")
        if self.turn_mode not in ("relative", "absolute"):
            raise ValueError(f"turn_mode must be 'relative' or 'absolute', got {self.turn_mode!r}")
        check_sensor(self.sensor)
        if not (isinstance(self.heading_error_deg, int | float)
                and 0.0 <= self.heading_error_deg <= MAX_HEADING_ERROR_DEG):
            raise ValueError(f"heading error must be a number of degrees from 0 to {MAX_HEADING_ERROR_DEG:g}, "
                             f"got {self.heading_error_deg}")
        if self.heading_error_deg > 0 and not get_sensor(self.sensor).observes_heading:
            with_reference = ", ".join(s.name for s in SENSORS.values() if s.observes_heading)
            raise ValueError(f"a heading error needs a sensor with a heading reference ({with_reference}), "
                             f"not {self.sensor}")
        if not (isinstance(self.heading_drift_km, int | float) and math.isfinite(self.heading_drift_km)
                and self.heading_drift_km > 0):
            raise ValueError(f"heading_drift_km must be a positive number of km, got {self.heading_drift_km}")
        object.__setattr__(self, "heading_error_deg", float(self.heading_error_deg))
        object.__setattr__(self, "heading_drift_km", float(self.heading_drift_km))
        if self.success_on not in ("measured", "true"):
            raise ValueError(f"success_on must be 'measured' or 'true', got {self.success_on!r}")
        for name in ("zeta", "denominator_floor_nT", "max_turn_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if any(not (math.isfinite(f) and f >= 0) for f in self.noise_scales):
            raise ValueError(f"noise_scales must be non-negative numbers, got {self.noise_scales}")
        if self.noise_scales and max(self.noise_scales) * max(self.noise.sigma_nT) > MAX_SIGMA_NT:
            raise ValueError(f"noise_scales {self.noise_scales} scale the noise beyond {MAX_SIGMA_NT:g} nT")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {self.max_steps}")
        if not all(isinstance(r, Region) for r in self.regions):
            raise ValueError("regions must be a tuple of Region")
        lo, hi = self.task_km
        if not 0 <= lo < hi:
            raise ValueError(f"task_km must satisfy 0 <= min < max, got {self.task_km}")
        check_external(self.external)
        if not (isinstance(self.speed_m_s, int | float) and MIN_SPEED_M_S <= self.speed_m_s <= MAX_SPEED_M_S):
            raise ValueError(f"speed must be a number of m/s from {MIN_SPEED_M_S:g} to {MAX_SPEED_M_S:g}, "
                             f"got {self.speed_m_s}")
        object.__setattr__(self, "speed_m_s", float(self.speed_m_s))
        object.__setattr__(self, "bias_nT", parse_bias(self.bias_nT))  # a stored env's list -> tuple

    @property
    def heading_drift_deg(self) -> float:
        """The heading reference's drift, stationary 1σ (degrees)."""
        return DRIFT_FRACTION * self.heading_error_deg

    @property
    def disturbed(self) -> bool:
        """Whether the measurement carries an external variation or a bias (beyond the noise)."""
        return self.external != "none" or any(b > 0 for b in self.bias_nT)

    def grid_specs(self) -> list[GridSpec]:
        """The grid of every region episodes begin in (:attr:`regions`, or just :attr:`grid`)."""
        return [dataclasses.replace(self.grid, region=r) for r in self.regions] if self.regions else [self.grid]

    def replace(self, **changes: Any) -> NavConfig:
        """A copy with some fields changed; ``noise`` accepts anything :func:`parse_noise` does."""
        if "noise" in changes:
            changes["noise"] = parse_noise(changes["noise"])
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        if unknown:
            raise ValueError(f"unknown NavConfig field(s): {', '.join(sorted(unknown))}")
        return NavConfig(**{**{f.name: getattr(self, f.name) for f in fields(self)}, **changes})

    def env_record(self) -> dict[str, Any]:
        """The environment a run flew in, as ``evaluate --json`` records it under ``"env"``: the
        region ``[lat_min, lat_max, lon_min, lon_max]`` (degrees), the plane's ``crs``, the field's
        ``date`` (ISO), ``height_km``, the ``sensor``, the ``field`` model and the disturbances: ``external``,
        ``speed_m_s`` and ``bias_nT`` ([bx, by, bz] magnitudes). Built here alone, so every writer records the
        same keys."""
        region = self.grid.region
        return {"region": [region.lat_min, region.lat_max, region.lon_min, region.lon_max], "crs": region.crs,
                "date": self.grid.when.isoformat(), "height_km": self.grid.height_km, "sensor": self.sensor,
                "field": self.grid.field, **self._disturbance_record()}

    def _disturbance_record(self) -> dict[str, Any]:
        heading = ({"heading_error_deg": self.heading_error_deg, "heading_drift_km": self.heading_drift_km}
                   if get_sensor(self.sensor).observes_heading else {})
        return {"external": self.external, "speed_m_s": self.speed_m_s, "bias_nT": list(self.bias_nT), **heading}

    def as_dict(self) -> dict[str, Any]:
        """The config as JSON-ready values (a model card's ``env``); ``regions`` only when there are some and
        ``identifiable_tasks`` only when set, so other envs read as they did before those fields existed."""
        out = asdict(self)
        out["grid"]["when"] = self.grid.when.isoformat()
        if not self.regions:
            del out["regions"]
        if not self.identifiable_tasks:
            del out["identifiable_tasks"]
        if not get_sensor(self.sensor).observes_heading:  # as before the heading reference existed
            del out["heading_error_deg"], out["heading_drift_km"]
        return out


#: What a stored env without the heading reference's keys means: an exact reference.
HEADING_DEFAULTS: dict[str, Any] = {"heading_error_deg": NavConfig.heading_error_deg,
                                    "heading_drift_km": NavConfig.heading_drift_km}


def stored_disturbances(env: Mapping[str, Any]) -> dict[str, Any]:
    """The NavConfig fields ``external``, ``speed_m_s``, ``bias_nT`` and the heading reference's error of a
    stored env (:meth:`NavConfig.as_dict`, e.g. a model card's ``env``); the heading reference's defaults for
    a sensor without one, whose env leaves them out."""
    return {"external": env["external"], "speed_m_s": env["speed_m_s"], "bias_nT": tuple(env["bias_nT"]),
            **{k: env.get(k, v) for k, v in HEADING_DEFAULTS.items()}}
