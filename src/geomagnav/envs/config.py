"""Every constant of the navigation POMDP in one documented dataclass."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

from geomagnav.envs.noise import MAX_SIGMA_NT, NoiseModel, parse_noise
from geomagnav.envs.tasks import DEFAULT_MAX_KM, DEFAULT_MIN_KM
from geomagnav.field import GridSpec


@dataclass(frozen=True)
class NavConfig:
    """Configuration of :class:`geomagnav.envs.core.NavCore` and the envs built on it.

    Units: km, radians, nT. The defaults are the paper's protocol (section 3.2) with the choices
    the paper leaves open made as documented in ``docs/environment.md``.
    """

    grid: GridSpec = field(default_factory=GridSpec)
    """The field grid (region, date, height, spacing)."""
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
    measurement_frame: Literal["ned", "body"] = "ned"
    """``ned``: the measurement is resolved in NED (paper); ``body``: in the frame of a strapdown
    magnetometer (x forward, y right), i.e. the horizontal components rotated by the heading."""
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

    def __post_init__(self) -> None:
        lo, hi = self.step_km
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"step_km must satisfy 0 < min <= max, got {self.step_km}")
        if self.turn_mode not in ("relative", "absolute"):
            raise ValueError(f"turn_mode must be 'relative' or 'absolute', got {self.turn_mode!r}")
        if self.measurement_frame not in ("ned", "body"):
            raise ValueError(f"measurement_frame must be 'ned' or 'body', got {self.measurement_frame!r}")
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
        lo, hi = self.task_km
        if not 0 <= lo < hi:
            raise ValueError(f"task_km must satisfy 0 <= min < max, got {self.task_km}")

    def replace(self, **changes: Any) -> NavConfig:
        """A copy with some fields changed; ``noise`` accepts anything :func:`parse_noise` does."""
        if "noise" in changes:
            changes["noise"] = parse_noise(changes["noise"])
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        if unknown:
            raise ValueError(f"unknown NavConfig field(s): {', '.join(sorted(unknown))}")
        return NavConfig(**{**{f.name: getattr(self, f.name) for f in fields(self)}, **changes})

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["grid"]["when"] = self.grid.when.isoformat()
        return out
