"""The field models a grid is built from (``--field``; ``GridSpec.field``).

| name | model | degrees | dates |
|---|---|---|---|
| ``igrf14`` (default, the paper's) | IGRF-14 through ppigrf | 1–13 (core) | 1900-01-01 to 2030-01-01 |
| ``wmmhr`` | NOAA WMMHR2025 from the ``wmmhr`` package | 1–15 core, 16–133 crust | 2024-11-13 to 2029-12-31 |

Both give X north, Y east, Z down in nT at geodetic points (degrees, km above the WGS 84 ellipsoid).
"""

from __future__ import annotations

from datetime import date, datetime
from typing import Literal, cast

import numpy as np

from geomagnav.field.igrf import check_date, igrf_ned
from geomagnav.field.wmmhr import WMMHR_CORE_DEGREE, check_wmmhr_date, wmmhr_ned

FieldModel = Literal["igrf14", "wmmhr"]
FIELD_MODELS: tuple[FieldModel, ...] = ("igrf14", "wmmhr")
DEFAULT_FIELD: FieldModel = "igrf14"
#: How figures and printouts name each model.
FIELD_LABELS: dict[str, str] = {"igrf14": "IGRF-14", "wmmhr": "WMMHR2025"}


def check_field(name: object) -> FieldModel:
    """The model's name, or ValueError naming the choices."""
    if name not in FIELD_MODELS:
        raise ValueError(f"unknown field model {name!r}; choose from {', '.join(FIELD_MODELS)}")
    return cast(FieldModel, name)


def check_field_date(model: FieldModel, when: date | datetime) -> None:
    """ValueError when ``model`` does not cover the date."""
    if model == "wmmhr":
        check_wmmhr_date(when)
    else:
        check_date(when)


def field_ned(model: FieldModel, lat: np.ndarray | float, lon: np.ndarray | float, height_km: float,
              when: date | datetime) -> np.ndarray:
    """The model's field at geodetic points: array (..., 3) of X, Y, Z in nT."""
    if model == "wmmhr":
        return wmmhr_ned(lat, lon, height_km, when)
    return igrf_ned(lat, lon, height_km, when)


def has_crust(model: FieldModel) -> bool:
    """Whether the model holds a crustal field (WMMHR2025) rather than the core alone (IGRF-14)."""
    return model == "wmmhr"


def crust_ned(model: FieldModel, lat: np.ndarray | float, lon: np.ndarray | float, height_km: float,
              when: date | datetime) -> np.ndarray | None:
    """The model's crustal part (X, Y, Z in nT, array (..., 3)): WMMHR's degrees 16 to 133, i.e. the
    model minus its own degree-15 core; None for a core-only model (IGRF-14)."""
    if not has_crust(model):
        return None
    return wmmhr_ned(lat, lon, height_km, when, n_min=WMMHR_CORE_DEGREE + 1)
