"""The navigation region and its projected plane.

Positions on the plane are ``(n, e)`` in kilometres: grid northing and grid easting of the
projected CRS. Putting north first makes the plane a local north-east frame, so the kinematics of
the paper (``n += L cos φ``, ``e += L sin φ``) use a compass heading φ measured clockwise from grid
north, and the field gradient ∂(X, Y, Z)/∂(n, e) lines up with the NED components.

The paper's region (15°S–5°S, 10°E–20°E) keeps the paper's plane, EPSG:32333 (WGS 72 / UTM zone
33S). Any other box gets the WGS 84 UTM zone of its centre (EPSG:326zz north of the equator,
327zz south) unless a CRS is given. Limits, checked when a region is made (``docs/environment.md``):

- |latitude| ≤ 70° (:data:`MAX_ABS_LAT`): poleward of that a transverse Mercator zone no longer holds
  a navigable box with a small grid-north/true-north convergence.
- at most 20° of longitude (:data:`MAX_LON_SPAN`), and no box across the antimeridian.
- the plane must be a projected CRS in metres whose point scale stays within 3 % of 1 over the
  whole box (:data:`MAX_SCALE_ERROR`). A UTM zone of the box's centre always passes for a box of
  ≤ 20°: its edges lie at most 13° from the zone's central meridian, where the scale is at most
  0.9996 / cos 13° = 1.026; a CRS far from the box (``--crs EPSG:32633`` for a box in America)
  does not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pyproj

GEODETIC_CRS = "EPSG:4326"
#: The paper's box (section 4.1), (lat_min, lat_max, lon_min, lon_max) in degrees, and its plane.
PAPER_BOX = (-15.0, -5.0, 10.0, 20.0)
PAPER_CRS = "EPSG:32333"
MAX_ABS_LAT = 70.0
MAX_LON_SPAN = 20.0
MAX_SCALE_ERROR = 0.03
#: A region built around points (:meth:`Region.around`) extends this far beyond them on every side,
#: or half the points' largest separation if that is more: room for a navigator's detours.
AROUND_MARGIN_KM = 200.0
# Lower bounds of the length of one degree on WGS 84 (km): a meridian degree is 110.57 km at the
# equator and longer poleward; a parallel degree is a bit more than 111.32 km · cos(lat). Dividing a
# margin by them gives at least that margin.
_KM_PER_DEG_LAT = 110.57
_KM_PER_DEG_LON_EQUATOR = 111.32


@lru_cache(maxsize=8)
def _transformers(crs: str) -> tuple[pyproj.Transformer, pyproj.Transformer]:
    """One cached forward/inverse transformer pair per CRS (creating one costs milliseconds)."""
    try:
        forward = pyproj.Transformer.from_crs(GEODETIC_CRS, crs, always_xy=True)
    except pyproj.exceptions.CRSError as exc:
        raise ValueError(f"unknown CRS {crs!r}: {str(exc).splitlines()[0]}") from None
    inverse = pyproj.Transformer.from_crs(crs, GEODETIC_CRS, always_xy=True)
    return forward, inverse


def utm_crs(lat: float, lon: float) -> str:
    """The WGS 84 UTM zone holding (lat, lon) in degrees: ``EPSG:326zz`` north of the equator
    (the equator included), ``EPSG:327zz`` south of it.

    The regular 6° zones (zone 1 starts at 180°W), without the Norway and Svalbard exceptions of
    the military grid: the same zone EPSG's area of use gives (``pyproj.database.query_utm_crs_info``).
    """
    check_latitude(lat)
    check_longitude(lon)
    zone = int((lon + 180.0) // 6.0) % 60 + 1  # 180°E is 180°W: zone 1
    return f"EPSG:{32600 + zone if lat >= 0 else 32700 + zone}"


@lru_cache(maxsize=64)
def _check_plane(crs: str, lat_min: float, lat_max: float, lon_min: float, lon_max: float) -> None:
    """ValueError unless ``crs`` is a projected CRS in metres that maps the box with a point scale
    within :data:`MAX_SCALE_ERROR` of 1 (checked densely along the box's edges and centre lines)."""
    forward, _ = _transformers(crs)
    target = forward.target_crs
    if target is None or not target.is_projected:
        raise ValueError(f"CRS {crs} is not a projected CRS (the plane must be in metres, e.g. a UTM zone)")
    axes = target.axis_info[:2]
    if any(a.unit_name not in ("metre", "meter") for a in axes) or {a.direction for a in axes} != {"east", "north"}:
        raise ValueError(f"CRS {crs} must have easting and northing axes in metres")
    t = np.linspace(0.0, 1.0, 41)
    lat = np.concatenate([np.full_like(t, v) for v in (lat_min, lat_max, 0.5 * (lat_min + lat_max))]
                         + [lat_min + t * (lat_max - lat_min)] * 3)
    lon = np.concatenate([lon_min + t * (lon_max - lon_min)] * 3
                         + [np.full_like(t, v) for v in (lon_min, lon_max, 0.5 * (lon_min + lon_max))])
    factors = pyproj.Proj(target).get_factors(lon, lat)
    scale = np.concatenate([np.asarray(factors.meridional_scale), np.asarray(factors.parallel_scale)])
    worst = float(np.max(np.abs(scale - 1.0))) if np.all(np.isfinite(scale)) else math.inf
    if not worst <= MAX_SCALE_ERROR:
        raise ValueError(f"CRS {crs} distorts the box by {100 * worst:.1f} % (limit {100 * MAX_SCALE_ERROR:g} %): "
                         "give the UTM zone of the box (the default when no CRS is given)")


@dataclass(frozen=True)
class Region:
    """A latitude/longitude box (degrees, geodetic) and the projected CRS of its plane.

    The defaults are the paper's region (section 4.1): 15°S–5°S, 10°E–20°E, on EPSG:32333. With
    ``crs`` None the plane is the paper's for the paper's box and the WGS 84 UTM zone of the box's
    centre (:func:`utm_crs`) for any other; after construction ``crs`` is always a string. The
    navigable area is the box itself: a plane point is inside when its inverse projection falls
    inside the box. Bad boxes and planes raise ValueError (limits: the module docstring).
    """

    lat_min: float = PAPER_BOX[0]
    lat_max: float = PAPER_BOX[1]
    lon_min: float = PAPER_BOX[2]
    lon_max: float = PAPER_BOX[3]
    crs: str | None = None

    def __post_init__(self) -> None:
        for name in ("lat_min", "lat_max", "lon_min", "lon_max"):
            try:
                value = float(getattr(self, name))
            except (TypeError, ValueError):
                value = math.nan
            if not np.isfinite(value):
                raise ValueError(f"region {name} must be a finite number of degrees, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)  # 10 and 10.0 make the same region and cache key
        for lat in (self.lat_min, self.lat_max):
            if not -MAX_ABS_LAT <= lat <= MAX_ABS_LAT:
                raise ValueError(f"region latitude {lat:g} outside ±{MAX_ABS_LAT:g}° (the regions geomagnav "
                                 "supports)")
        for lon in (self.lon_min, self.lon_max):
            check_longitude(lon)
        if not self.lat_min < self.lat_max:
            raise ValueError(f"empty or inverted region: lat_min {self.lat_min:g} >= lat_max {self.lat_max:g}")
        if self.lon_min > self.lon_max:
            raise ValueError(_across_antimeridian(self.lat_min, self.lat_max, self.lon_min, self.lon_max))
        if not self.lon_min < self.lon_max:
            raise ValueError(f"empty or inverted region: lon_min {self.lon_min:g} >= lon_max {self.lon_max:g}")
        if self.lon_max - self.lon_min > MAX_LON_SPAN:
            raise ValueError(f"region {self.lon_max - self.lon_min:g}° wide in longitude; at most {MAX_LON_SPAN:g}° "
                             "fit one projected plane (and none may cross the antimeridian)")
        if self.crs is None:
            box = (self.lat_min, self.lat_max, self.lon_min, self.lon_max)
            crs = PAPER_CRS if box == PAPER_BOX else utm_crs(*self.centre)
            object.__setattr__(self, "crs", crs)
        _check_plane(self.crs, self.lat_min, self.lat_max, self.lon_min, self.lon_max)

    @classmethod
    def around(cls, lat: Sequence[float], lon: Sequence[float], margin_km: float | None = None,
               crs: str | None = None) -> Region:
        """The box around geodetic points (degrees) with ``margin_km`` to spare on every side.

        ``margin_km`` None: :data:`AROUND_MARGIN_KM` or half the points' largest separation, whichever
        is more. The box is clipped to ±:data:`MAX_ABS_LAT` and ±180°; ValueError when the points lie
        outside those or the box would be wider than :data:`MAX_LON_SPAN`.
        """
        lat_arr, lon_arr = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
        if lat_arr.size == 0 or lat_arr.shape != lon_arr.shape:
            raise ValueError("a region around points needs one or more (lat, lon) pairs")
        for la, lo in zip(lat_arr, lon_arr, strict=True):
            check_longitude(lo)
            if not np.isfinite(la) or abs(la) > MAX_ABS_LAT:
                raise ValueError(f"latitude {la:g} outside ±{MAX_ABS_LAT:g}° (the regions geomagnav supports)")
        if margin_km is None:
            geod = pyproj.Geod(ellps="WGS84")
            i, j = np.triu_indices(lat_arr.size, 1)
            spread_m = geod.inv(lon_arr[i], lat_arr[i], lon_arr[j], lat_arr[j])[2] if i.size else np.zeros(1)
            margin_km = max(AROUND_MARGIN_KM, 0.5 * float(np.max(spread_m)) / 1000.0)
        if not (np.isfinite(margin_km) and margin_km >= 0):
            raise ValueError(f"margin must be a non-negative number of km, got {margin_km}")
        dlat = margin_km / _KM_PER_DEG_LAT
        lat_min = max(-MAX_ABS_LAT, float(lat_arr.min()) - dlat)
        lat_max = min(MAX_ABS_LAT, float(lat_arr.max()) + dlat)
        widest = math.radians(max(abs(lat_min), abs(lat_max)))
        dlon = margin_km / (_KM_PER_DEG_LON_EQUATOR * math.cos(widest))
        lon_min = max(-180.0, float(lon_arr.min()) - dlon)
        lon_max = min(180.0, float(lon_arr.max()) + dlon)
        # Round outward to 0.01° so that the box, and with it the grid's cache key, reads cleanly.
        box = (math.floor(lat_min * 100) / 100, math.ceil(lat_max * 100) / 100,
               math.floor(lon_min * 100) / 100, math.ceil(lon_max * 100) / 100)
        across = _band_across_antimeridian(lon_arr)
        if box[3] - box[2] > MAX_LON_SPAN and across is not None and across + 2 * dlon <= MAX_LON_SPAN:
            raise ValueError("the points lie on both sides of the antimeridian (±180° longitude), and a box across it "
                             "is not supported (a region's plane is one UTM zone): give points on one side of it")
        if box[3] - box[2] > MAX_LON_SPAN:
            raise ValueError(
                f"a region around the points with a {margin_km:.0f} km margin would span {box[3] - box[2]:.1f}° of "
                f"longitude; one holds at most {MAX_LON_SPAN:g}°: give a region (--region) or points closer together")
        return cls(*box, crs)

    @property
    def centre(self) -> tuple[float, float]:
        """(lat, lon) of the box's centre in degrees."""
        return 0.5 * (self.lat_min + self.lat_max), 0.5 * (self.lon_min + self.lon_max)

    def widened(self, margin_deg: float, crs: str | None = None) -> Region:
        """The box grown by ``margin_deg`` degrees on every side, clipped to ±:data:`MAX_ABS_LAT` latitude and, in
        longitude, to :data:`MAX_LON_SPAN` about its centre; on the plane ``crs`` (None: its own, as any new box's).
        Raises ValueError where ``crs`` cannot hold the wider box."""
        lon_half = min((self.lon_max - self.lon_min) / 2 + margin_deg, MAX_LON_SPAN / 2)
        lon_centre = (self.lon_min + self.lon_max) / 2
        return Region(max(self.lat_min - margin_deg, -MAX_ABS_LAT), min(self.lat_max + margin_deg, MAX_ABS_LAT),
                      lon_centre - lon_half, lon_centre + lon_half, crs)

    def label(self) -> str:
        """The box in words, e.g. ``15°S–5°S, 10°E–20°E``."""
        def deg(v: float, pos: str, neg: str) -> str:
            return f"{abs(v):g}°{pos if v > 0 else neg if v < 0 else ''}"

        return (f"{deg(self.lat_min, 'N', 'S')}–{deg(self.lat_max, 'N', 'S')}, "
                f"{deg(self.lon_min, 'E', 'W')}–{deg(self.lon_max, 'E', 'W')}")

    def as_dict(self) -> dict[str, object]:
        """The box (degrees) and the plane's CRS, as ``evaluate --json`` records them."""
        return {"lat_min": self.lat_min, "lat_max": self.lat_max, "lon_min": self.lon_min,
                "lon_max": self.lon_max, "crs": self.crs}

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
        """The box and plane as text for cache keys: full precision (``repr``), so two boxes that
        differ anywhere get different keys."""
        return "_".join(repr(v) for v in (self.lat_min, self.lat_max, self.lon_min, self.lon_max)) + f"_{self.crs}"


def check_latitude(lat: float) -> float:
    if not np.isfinite(lat) or not -90.0 <= lat <= 90.0:
        raise ValueError(f"latitude {lat} out of range [-90, 90] degrees")
    return float(lat)


def _across_antimeridian(lat_min: float, lat_max: float, lon_min: float, lon_max: float) -> str:
    """The refusal of a box with ``lon_min > lon_max``: one across the antimeridian when it would be
    narrow enough that way (170, -170), else most likely an inverted one (20, 10). Boxes are named as
    ``--region`` takes them."""
    unsupported = "a box across the antimeridian (±180° longitude) is not supported (a region's plane is one UTM zone)"
    if 360.0 - (lon_min - lon_max) > MAX_LON_SPAN:
        return (f"empty or inverted region: lon_min {lon_min:g} > lon_max {lon_max:g}; give lon_min < lon_max within "
                f"[-180, 180] (swap them), as {unsupported}")
    lat = f"{lat_min:g},{lat_max:g}"
    parts = [f"{lat},{lon_min:g},180"] * (lon_min < 180.0) + [f"{lat},-180,{lon_max:g}"] * (lon_max > -180.0)
    how = f"split this one into {parts[0]} and {parts[1]}" if len(parts) > 1 else f"this one is {parts[0]}"
    return (f"region lon_min {lon_min:g} > lon_max {lon_max:g}: {unsupported}; give a box on one side of it, with "
            f"lon_min < lon_max within [-180, 180]: {how}")


def _band_across_antimeridian(lon: np.ndarray) -> float | None:
    """The width (degrees) of the narrowest band of longitudes holding ``lon`` if that band crosses ±180°
    (the widest gap between neighbouring longitudes is not the one across the antimeridian), else None."""
    east = np.sort(lon)
    widest = float(np.max(np.diff(east))) if east.size > 1 else 0.0
    return 360.0 - widest if widest > 360.0 - float(east[-1] - east[0]) else None


def check_longitude(lon: float) -> float:
    if not np.isfinite(lon) or not -180.0 <= lon <= 180.0:
        raise ValueError(f"longitude {lon} out of range [-180, 180] degrees")
    return float(lon)
