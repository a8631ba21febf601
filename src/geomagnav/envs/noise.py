"""Magnetometer noise models (paper section 4.4): independent Gaussian noise on each NED axis."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Per-axis standard deviations of a stationary RM3100 measured by the paper's authors (nT).
RM3100_SIGMA_NT = (44.3, 62.8, 117.2)
#: Largest σ accepted (nT): the Earth's field is under 70,000 nT, so noise beyond this buries it
#: entirely, and far beyond it the float32 observations overflow.
MAX_SIGMA_NT = 1e5


@dataclass(frozen=True)
class NoiseModel:
    """Zero-mean Gaussian noise with per-axis standard deviation ``sigma_nT`` (X, Y, Z in nT).

    A fresh draw is added to every measurement; the destination signature is exact.
    """

    name: str = "none"
    sigma_nT: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if len(self.sigma_nT) != 3 or not all(np.isfinite(s) and s >= 0 for s in self.sigma_nT):
            raise ValueError(f"noise sigma must be three non-negative numbers of nT, got {self.sigma_nT}")
        if max(self.sigma_nT) > MAX_SIGMA_NT:
            raise ValueError(f"noise sigma must be at most {MAX_SIGMA_NT:g} nT (the field itself is under "
                             f"70,000 nT), got {max(self.sigma_nT):g}")

    @property
    def is_noisy(self) -> bool:
        return any(s > 0 for s in self.sigma_nT)

    @property
    def spec(self) -> str:
        """The text :func:`parse_noise` (and ``--noise``) turns back into this model."""
        if not self.is_noisy:
            return "none"
        return self.name if self.name == "rm3100" else f"{self.sigma_nT[0]:g}"

    def as_dict(self) -> dict[str, object]:
        return {"name": self.name, "sigma_nT": list(self.sigma_nT)}


def parse_noise(spec: str | float | NoiseModel | None) -> NoiseModel:
    """``none``, a number (Gaussian σ in nT on all axes) or ``rm3100``; ValueError otherwise."""
    if isinstance(spec, NoiseModel):
        return spec
    if spec is None:
        return NoiseModel()
    if isinstance(spec, int | float):
        sigma = float(spec)
    else:
        text = str(spec).strip().lower()
        if text in ("none", "0", ""):
            return NoiseModel()
        if text == "rm3100":
            return NoiseModel("rm3100", RM3100_SIGMA_NT)
        try:
            sigma = float(text)
        except ValueError:
            raise ValueError(f"unknown noise {spec!r}: use 'none', a sigma in nT (e.g. 100) or 'rm3100'") from None
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"noise sigma must be a non-negative number of nT, got {spec!r}")
    if sigma == 0:
        return NoiseModel()
    return NoiseModel(f"gaussian-{sigma:g}nT", (sigma, sigma, sigma))
