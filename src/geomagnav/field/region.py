"""The navigation region and its projected plane.

Positions on the plane are ``(n, e)`` in kilometres: grid northing and grid easting of the
projected CRS (EPSG:32333, WGS 72 / UTM zone 33S, by default). Putting north first makes the plane
a local north-east frame, so the kinematics of the paper (``n += L cos φ``, ``e += L sin φ``) use a
compass heading φ measured clockwise from grid north, and the field gradient ∂(X, Y, Z)/∂(n, e)
lines up with the NED components.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pyproj

GEODETIC_CRS = "EPSG:4326"


@lru_cache(maxsize=8)
def _transformers(crs: str) -> tuple[pyproj.Transformer, pyproj.Transformer]:
    """One cached forward/inverse transformer pair per CRS (creating one costs milliseconds)."""
    try:
        forward = pyproj.Transformer.from_crs(GEODETIC_CRS, crs, always_xy=True)
    except pyproj.exceptions.CRSError as exc:
        raise ValueError(f"unknown CRS {crs!r}: {exc}") from None
    inverse = pyproj.Transformer.from_crs(crs, GEODETIC_CRS, always_xy=True)
    return forward, inverse


@dataclass(frozen=True)
class Region:
    """A latitude/longitude box (degrees, geodetic) and the projected CRS of its plane.

    The defaults are the paper's region (section 4.1): 15°S–5°S, 10°E–20°E, on EPSG:32333.
    The navigable area is the box itself: a plane point is inside when its inverse projection
    falls inside the box.
    """

    lat_min: float = -15.0
    lat_max: float = -5.0
    lon_min: float = 10.0
    lon_max: float = 20.0
    crs: str = "EPSG:32333"

    def __post_init__(self) -> None:
        for name in ("lat_min", "lat_max", "lon_min", "lon_max"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"region {name} must be a finite number of degrees")
        for lat in (self.lat_min, self.lat_max):
            check_latitude(lat)
        for lon in (self.lon_min, self.lon_max):
            check_longitude(lon)
        if not self.lat_min < self.lat_max:
            raise ValueError(f"empty or inverted region: lat_min {self.lat_min} >= lat_max {self.lat_max}")
        if not self.lon_min < self.lon_max:
            raise ValueError(f"empty or inverted region: lon_min {self.lon_min} >= lon_max {self.lon_max}")
        _transformers(self.crs)  # fail early on an unknown CRS

    def contains(self, lat: np.ndarray | float, lon: np.ndarray | float) -> np.ndarray:
        """True where (lat, lon) in degrees lies in the box (edges included)."""
        lat, lon = np.asarray(lat), np.asarray(lon)
        return (lat >= self.lat_min) & (lat <= self.lat_max) & (lon >= self.lon_min) & (lon <= self.lon_max)

    def to_plane(self, lat: np.ndarray | float, lon: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Geodetic (lat, lon) in degrees -> plane (n, e) in km."""
        forward, _ = _transformers(self.crs)
        east_m, north_m = forward.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return np.asarray(north_m) / 1000.0, np.asarray(east_m) / 1000.0

    def to_latlon(self, n_km: np.ndarray | float, e_km: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Plane (n, e) in km -> geodetic (lat, lon) in degrees."""
        _, inverse = _transformers(self.crs)
        lon, lat = inverse.transform(np.asarray(e_km, dtype=float) * 1000.0, np.asarray(n_km, dtype=float) * 1000.0)
        return np.asarray(lat), np.asarray(lon)

    def plane_bounds(self, samples: int = 201) -> tuple[float, float, float, float]:
        """(n_min, n_max, e_min, e_max) in km of the box's image on the plane.

        The box edges are curves on a transverse Mercator plane, so the bounds come from points
        sampled densely along all four edges.
        """
        t = np.linspace(0.0, 1.0, samples)
        lats = np.concatenate([
            np.full_like(t, self.lat_min), np.full_like(t, self.lat_max),
            self.lat_min + t * (self.lat_max - self.lat_min), self.lat_min + t * (self.lat_max - self.lat_min),
        ])
        lons = np.concatenate([
            self.lon_min + t * (self.lon_max - self.lon_min), self.lon_min + t * (self.lon_max - self.lon_min),
            np.full_like(t, self.lon_min), np.full_like(t, self.lon_max),
        ])
        n, e = self.to_plane(lats, lons)
        return float(n.min()), float(n.max()), float(e.min()), float(e.max())

    def key(self) -> str:
        return f"{self.lat_min:g}_{self.lat_max:g}_{self.lon_min:g}_{self.lon_max:g}_{self.crs}"


def check_latitude(lat: float) -> float:
    if not np.isfinite(lat) or not -90.0 <= lat <= 90.0:
        raise ValueError(f"latitude {lat} out of range [-90, 90] degrees")
    return float(lat)


def check_longitude(lon: float) -> float:
    if not np.isfinite(lon) or not -180.0 <= lon <= 180.0:
        raise ValueError(f"longitude {lon} out of range [-180, 180] degrees")
    return float(lon)
