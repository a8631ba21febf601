"""IGRF-14 main field in NED components, through ppigrf, and the elements derived from it."""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from datetime import date, datetime

import numpy as np
import ppigrf

# ppigrf's shipped IGRF-14 coefficient file spans these epochs (decimal years).
IGRF14_FIRST_YEAR = 1900.0
IGRF14_LAST_YEAR = 2030.0
# ppigrf's generic matrix needs ~1.5 kB per point per intermediate; chunks keep memory flat.
_CHUNK = 20_000


def check_date(when: date | datetime) -> datetime:
    """The date as a datetime, or ValueError when IGRF-14 does not cover it."""
    if not isinstance(when, datetime):
        when = datetime(when.year, when.month, when.day)
    year = when.year + (when.timetuple().tm_yday - 1) / 365.25
    if not IGRF14_FIRST_YEAR <= year <= IGRF14_LAST_YEAR:
        raise ValueError(
            f"date {when.date()} outside IGRF-14's span ({IGRF14_FIRST_YEAR:.0f}-01-01 to {IGRF14_LAST_YEAR:.0f}-01-01)"
        )
    return when


def igrf_ned(lat: np.ndarray, lon: np.ndarray, height_km: float, when: date | datetime) -> np.ndarray:
    """IGRF-14 field at geodetic points: array (..., 3) of X north, Y east, Z down in nT.

    ``lat``, ``lon`` in degrees (broadcast together), ``height_km`` above the WGS84 ellipsoid.
    """
    when = check_date(when)
    lat, lon = np.broadcast_arrays(np.asarray(lat, dtype=float), np.asarray(lon, dtype=float))
    flat_lat, flat_lon = lat.ravel(), lon.ravel()
    out = np.empty((flat_lat.size, 3))
    for start in range(0, flat_lat.size, _CHUNK):
        sl = slice(start, start + _CHUNK)
        # ppigrf prints (instead of raising) on dates outside its file; check_date has covered that.
        with contextlib.redirect_stdout(io.StringIO()):
            be, bn, bu = ppigrf.igrf(flat_lon[sl], flat_lat[sl], height_km, when)
        out[sl, 0] = bn.ravel()
        out[sl, 1] = be.ravel()
        out[sl, 2] = -bu.ravel()
    return out.reshape((*lat.shape, 3))


@dataclass(frozen=True)
class FieldElements:
    """The seven geomagnetic elements of paper section 2.1 (nT and degrees)."""

    X: float
    Y: float
    Z: float
    F: float
    H: float
    D: float
    I: float  # noqa: E741 - the standard symbol for inclination

    @classmethod
    def from_xyz(cls, xyz: np.ndarray) -> FieldElements:
        x, y, z = (float(v) for v in xyz)
        h = float(np.hypot(x, y))
        return cls(
            X=x, Y=y, Z=z, F=float(np.sqrt(x * x + y * y + z * z)), H=h,
            D=float(np.degrees(np.arctan2(y, x))), I=float(np.degrees(np.arctan2(z, h))),
        )

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in ("X", "Y", "Z", "F", "H", "D", "I")}
