"""`FieldGrid`: the field model (IGRF-14 or WMMHR2025) on a regular grid of the projected plane, cached on disk.

A direct ppigrf call costs ~20 µs a point; navigation needs millions of lookups a second, so the
field is synthesised once on a grid and interpolated bilinearly (error ~0.003 nT at 2 km
spacing, since the main field's curvature is ~0.01 nT/km²). Latitude and longitude are stored as
two more channels so that the navigable-area test needs no inverse projection in the hot loop.

Building: the model is synthesised on a coarser grid of the same plane (:attr:`GridSpec.synthesis_km`)
and a bicubic spline through it (scipy's ``RectBivariateSpline``) gives the values and the 3×2 plane
gradient at the 2 km nodes. Storing the gradient as channels, rather than differentiating the
bilinear surface, keeps its interpolation error second order too.

- IGRF-14 (ppigrf, one vectorized call per chunk, :data:`SYNTHESIS_SPACING_KM` = 10 km): the main
  field (degree 13: wavelengths of 3000 km and more) is so smooth that the spline adds at most 2e-6 nT
  to the values and 4e-7 nT/km to the gradient (measured against direct ppigrf at random points in
  three 10°×10° regions, equator to 69°S; ``tests/field/test_grid.py`` checks 1e-4 nT at the nodes),
  far below the bilinear lookup's own error, and a 10°×10° region builds in about a second instead of
  ~9 s for ppigrf at every node (``docs/environment.md``).
- WMMHR2025 (:mod:`geomagnav.field.wmmhr`, :data:`WMMHR_SYNTHESIS_SPACING_KM` = 5 km): degree 133
  reaches wavelengths of ~300 km. Against direct synthesis at 3000 random points in each of 5°S–5°N,
  20°E–30°E; 55°N–65°N, 0°–10°E; 69°S–60°S, 130°E–140°E the spline's worst error is, values / gradient:
  10 km 3.4e-4 nT / 9.5e-5 nT/km, **5 km 2.1e-5 nT / 1.2e-5 nT/km**, 4 km 8.3e-6 nT / 6.3e-6 nT/km
  (``python -m analysis.wmmhr_check``). 5 km keeps it a thousandth of the 2 km bilinear
  lookup's own error, which the crust's curvature raises to 0.017 nT (values) and 2e-4 nT/km (gradient)
  in the paper's region, worst of 3000 random points; ``tests/field/test_wmmhr.py`` checks 1e-4 nT at
  the nodes and 0.05 nT for lookups. A 10°×10° region (5°S–5°N, 20°E–30°E, 335,241 nodes from 57,000
  synthesis points at ~11 µs each) builds and caches in 1.1–1.7 s.

Channel layout of ``nodes[i, j, :]`` (node at n = n0 + i·h, e = e0 + j·h):

| channel | quantity       | unit   |
|---------|----------------|--------|
| 0, 1, 2 | X, Y, Z (NED)  | nT     |
| 3, 4    | ∂X/∂n, ∂X/∂e   | nT/km  |
| 5, 6    | ∂Y/∂n, ∂Y/∂e   | nT/km  |
| 7, 8    | ∂Z/∂n, ∂Z/∂e   | nT/km  |
| 9, 10   | latitude, longitude | degrees |
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
from dataclasses import dataclass, field
from datetime import date, datetime
from pathlib import Path
from typing import Any

import numba
import numpy as np
from scipy.interpolate import RectBivariateSpline

from geomagnav.atomic import OutputPathError, check_output, write_atomic
from geomagnav.cache import default_cache_dir
from geomagnav.field.igrf import FieldElements
from geomagnav.field.models import DEFAULT_FIELD, FieldModel, check_field, check_field_date, field_ned
from geomagnav.field.region import Region, check_latitude, check_longitude

N_CHANNELS = 11
VALUES = slice(0, 3)
GRADIENT = slice(3, 9)
LATLON = slice(9, 11)
# 2: values from the spline through the coarse synthesis grid; full-precision region keys.
CACHE_FORMAT = 2
MODEL = "IGRF-14/ppigrf"
#: Spacing of the ppigrf synthesis grid (km); see the module docstring for its error.
SYNTHESIS_SPACING_KM = 10.0
#: Spacing of the WMMHR synthesis grid (km): degree 133 reaches wavelengths of ~300 km, so the spline
#: needs finer support than IGRF's degree 13 (the module docstring has the measured errors).
WMMHR_SYNTHESIS_SPACING_KM = 5.0
_PPIGRF_VERSION = importlib.metadata.version("ppigrf")  # its coefficient file ships with each release
_WMMHR_VERSION = importlib.metadata.version("wmmhr")  # likewise WMMHR.COF
_NODE_DTYPE = np.dtype(np.float64).str
# Synthesis nodes beyond the node grid on every side, so that no node needs the spline's end rows.
_SYNTHESIS_PAD = 3


class GridBoundsError(ValueError):
    """A lookup fell outside the grid."""


@dataclass(frozen=True)
class GridSpec:
    """Everything a grid depends on; its cache key is derived from these fields alone."""

    region: Region = field(default_factory=Region)
    when: date = date(2025, 1, 1)
    height_km: float = 0.0
    spacing_km: float = 2.0
    margin_km: float = 20.0
    field: FieldModel = DEFAULT_FIELD
    """The field model (:mod:`geomagnav.field.models`): ``igrf14`` or ``wmmhr``."""

    def __post_init__(self) -> None:
        check_field(self.field)
        check_field_date(self.field, self.when)
        if not np.isfinite(self.spacing_km) or self.spacing_km <= 0:
            raise ValueError(f"grid spacing must be positive, got {self.spacing_km} km")
        if self.spacing_km > 2.0:
            raise ValueError(f"grid spacing must be at most 2 km for the stated accuracy, got {self.spacing_km} km")
        if not np.isfinite(self.margin_km) or self.margin_km < 0:
            raise ValueError(f"grid margin must be non-negative, got {self.margin_km} km")
        if not np.isfinite(self.height_km) or not -10.0 <= self.height_km <= 1000.0:
            raise ValueError(f"height {self.height_km} km outside [-10, 1000] km")

    @property
    def synthesis_km(self) -> float:
        """Spacing of the model's synthesis grid (km)."""
        return WMMHR_SYNTHESIS_SPACING_KM if self.field == "wmmhr" else SYNTHESIS_SPACING_KM

    def describe(self) -> dict[str, Any]:
        """Everything that changes the nodes, as JSON-ready values: the region's box and CRS, date,
        height, spacing, margin, the synthesis spacing, the build's format, the model and the release of
        the package that ships its coefficients. The cache key hashes it; a cache file stores it."""
        model, package = (("WMMHR2025", {"wmmhr": _WMMHR_VERSION}) if self.field == "wmmhr"
                          else (MODEL, {"ppigrf": _PPIGRF_VERSION}))
        return {"format": CACHE_FORMAT, "model": model, **package, "date": self.when.isoformat(),
                "height_km": float(self.height_km), "region": self.region.key(), "spacing_km": float(self.spacing_km),
                "margin_km": float(self.margin_km), "synthesis_km": self.synthesis_km}

    def key(self) -> str:
        """Cache key: a digest of :meth:`describe`."""
        return hashlib.sha256(json.dumps(self.describe(), sort_keys=True).encode()).hexdigest()[:20]


def _synthesis_axis(axis: np.ndarray, step: float) -> np.ndarray:
    """The synthesis grid's nodes along one axis of the node grid: ``step`` km apart,
    :data:`_SYNTHESIS_PAD` nodes beyond both ends (km)."""
    count = int(np.ceil((axis[-1] - axis[0]) / step)) + 1 + 2 * _SYNTHESIS_PAD
    return axis[0] - _SYNTHESIS_PAD * step + step * np.arange(count)


def node_axes(spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """The node grid's n and e axes (km): the box's image on the plane plus the margin, on multiples
    of the spacing."""
    n_min, n_max, e_min, e_max = spec.region.plane_bounds()
    h, m = spec.spacing_km, spec.margin_km
    n0, e0 = np.floor((n_min - m) / h) * h, np.floor((e_min - m) / h) * h
    return np.arange(n0, n_max + m + h, h), np.arange(e0, e_max + m + h, h)


def plane_splines(spec: GridSpec, n_axis: np.ndarray, e_axis: np.ndarray,
                  synthesis_km: float | None = None) -> list[RectBivariateSpline]:
    """Bicubic splines of X, Y, Z (nT over plane km) through the model synthesised on a grid
    ``synthesis_km`` apart (default the model's, :attr:`GridSpec.synthesis_km`) that covers the
    node axes with :data:`_SYNTHESIS_PAD` nodes to spare. Another spacing is for measuring the
    scheme's error only: the cache key knows the default one."""
    step = spec.synthesis_km if synthesis_km is None else synthesis_km
    ns_axis, es_axis = _synthesis_axis(n_axis, step), _synthesis_axis(e_axis, step)
    nn_s, ee_s = np.meshgrid(ns_axis, es_axis, indexing="ij")
    when = datetime(spec.when.year, spec.when.month, spec.when.day)
    xyz = field_ned(spec.field, *spec.region.to_latlon(nn_s, ee_s), spec.height_km, when)
    return [RectBivariateSpline(ns_axis, es_axis, xyz[..., c], kx=3, ky=3) for c in range(3)]


@numba.njit(cache=True, inline="always")
def interp_point(nodes: np.ndarray, n0: float, e0: float, inv_h: float,
                 n: float, e: float, c0: int, c1: int, out: np.ndarray) -> bool:
    """Bilinear interpolation of channels [c0, c1) at one point (n, e) km into ``out``.

    Returns False (and writes nothing) when the point is off the grid or not finite.
    """
    ni, nj = nodes.shape[0], nodes.shape[1]
    fi = (n - n0) * inv_h
    fj = (e - e0) * inv_h
    if not (fi >= 0.0 and fj >= 0.0 and fi <= ni - 1 and fj <= nj - 1):
        return False
    i = min(int(fi), ni - 2)
    j = min(int(fj), nj - 2)
    u = fi - i
    v = fj - j
    w00 = (1.0 - u) * (1.0 - v)
    w01 = (1.0 - u) * v
    w10 = u * (1.0 - v)
    w11 = u * v
    for c in range(c0, c1):
        out[c - c0] = (w00 * nodes[i, j, c] + w01 * nodes[i, j + 1, c]
                       + w10 * nodes[i + 1, j, c] + w11 * nodes[i + 1, j + 1, c])
    return True


@numba.njit(cache=True)
def bilinear(nodes: np.ndarray, n0: float, e0: float, inv_h: float,
             n: np.ndarray, e: np.ndarray, c0: int, c1: int, out: np.ndarray) -> bool:
    """Bilinear interpolation of channels [c0, c1) at points (n, e) km into ``out`` (N, c1 - c0).

    Hand-written (numba) because no library interpolates a few channels at scattered points in
    well under a microsecond: scipy's RegularGridInterpolator costs ~10 µs a call of overhead and
    ~0.5 µs a point. Returns False, leaving ``out`` partly written, if a point is off the grid.
    """
    for k in range(n.shape[0]):
        if not interp_point(nodes, n0, e0, inv_h, n[k], e[k], c0, c1, out[k]):
            return False
    return True


class FieldGrid:
    """IGRF-14 X/Y/Z, their plane gradient and lat/lon on a regular (n, e) grid.

    Build or load with :meth:`load`; look up with :meth:`values` / :meth:`gradients`
    (vectorized, points in km) or :meth:`value` / :meth:`gradient` (one point).
    """

    def __init__(self, spec: GridSpec, n0: float, e0: float, nodes: np.ndarray) -> None:
        self.spec = spec
        self.region = spec.region
        self.n0 = float(n0)
        self.e0 = float(e0)
        self.h = float(spec.spacing_km)
        self.inv_h = 1.0 / self.h
        self.nodes = np.ascontiguousarray(nodes, dtype=np.float64)
        self.shape = self.nodes.shape[:2]
        self.n1 = self.n0 + (self.shape[0] - 1) * self.h
        self.e1 = self.e0 + (self.shape[1] - 1) * self.h

    # ------------------------------------------------------------------ construction and cache
    @classmethod
    def build(cls, spec: GridSpec) -> FieldGrid:
        """Synthesise the grid: the model on the coarse synthesis grid, a bicubic spline to the nodes
        (IGRF-14: about 1 s for a 10°×10° region at the equator, 580 × 580 nodes of 2 km; WMMHR:
        a few seconds, see the module docstring)."""
        n_axis, e_axis = node_axes(spec)
        nn, ee = np.meshgrid(n_axis, e_axis, indexing="ij")
        nodes = np.empty((*nn.shape, N_CHANNELS))
        for c, spline in enumerate(plane_splines(spec, n_axis, e_axis)):
            nodes[..., c] = spline(n_axis, e_axis)
            nodes[..., 3 + 2 * c] = spline(n_axis, e_axis, dx=1)
            nodes[..., 4 + 2 * c] = spline(n_axis, e_axis, dy=1)
        nodes[..., 9], nodes[..., 10] = spec.region.to_latlon(nn, ee)
        return cls(spec, n_axis[0], e_axis[0], nodes)

    @classmethod
    def load(cls, spec: GridSpec | None = None, cache_dir: Path | str | None = None) -> FieldGrid:
        """The grid for ``spec`` from the disk cache, built and cached first if missing or bad."""
        spec = spec or GridSpec()
        path = Path(cache_dir or default_cache_dir()) / f"fieldgrid-{spec.key()}.npz"
        grid = cls._read_cache(path, spec)
        if grid is None:
            try:  # before the build: a cache that cannot be written would waste it and fail after
                check_output(path, what="field grid cache")
            except OutputPathError as exc:
                raise OutputPathError(f"{exc} (the cache folder is $GEOMAGNAV_CACHE_DIR, default "
                                      "~/.cache/geomagnav)") from None
            grid = cls.build(spec)
            grid._write_cache(path)
        return grid

    @staticmethod
    def _cache_meta(spec: GridSpec, n0: float, e0: float, shape: tuple[int, ...]) -> dict[str, Any]:
        """What a cache file records and must agree on with the spec it is read for: the spec itself
        and the georeference (origin, spacing, shape and dtype of the nodes)."""
        return {"key": spec.key(), "spec": spec.describe(), "n0": float(n0), "e0": float(e0),
                "spacing_km": float(spec.spacing_km), "shape": [int(k) for k in shape], "dtype": _NODE_DTYPE}

    @staticmethod
    def _checksum(meta: dict[str, Any], nodes: np.ndarray) -> str:
        """SHA-256 over the metadata (canonical JSON, without the checksum) and the nodes' bytes."""
        head = json.dumps({k: v for k, v in meta.items() if k != "sha256"}, sort_keys=True).encode()
        return hashlib.sha256(head + b"\0" + np.ascontiguousarray(nodes).tobytes()).hexdigest()

    def _write_cache(self, path: Path) -> None:
        meta = self._cache_meta(self.spec, self.n0, self.e0, self.nodes.shape)
        meta["sha256"] = self._checksum(meta, self.nodes)
        write_atomic(path, lambda fh: np.savez(fh, nodes=self.nodes, meta=np.array(json.dumps(meta))))

    @classmethod
    def _read_cache(cls, path: Path, spec: GridSpec) -> FieldGrid | None:
        """The cached grid, or None (so that it is rebuilt, never trusted) when the file is missing,
        damaged, or records anything other than what ``spec`` determines.

        The checksum covers the metadata and the nodes; beyond it, the metadata must equal
        :meth:`_cache_meta` of the spec's own :func:`node_axes` exactly (a build takes its origin from
        them) and the nodes must have its shape and dtype, so an edited file with a recomputed checksum
        cannot load with a moved origin, another spacing or a stale spec either."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                nodes = data["nodes"]
            if not isinstance(meta, dict) or meta.get("sha256") != cls._checksum(meta, nodes):
                return None
            n_axis, e_axis = node_axes(spec)
            expected = cls._cache_meta(spec, n_axis[0], e_axis[0], (n_axis.size, e_axis.size, N_CHANNELS))
            if ({k: v for k, v in meta.items() if k != "sha256"} != expected
                    or list(nodes.shape) != expected["shape"] or nodes.dtype.str != _NODE_DTYPE):
                return None
            return cls(spec, meta["n0"], meta["e0"], nodes)
        except Exception:  # OSError, ValueError, EOFError, zipfile.BadZipFile...: a damaged file is never trusted
            return None

    # ------------------------------------------------------------------ lookups
    def contains(self, n: np.ndarray | float, e: np.ndarray | float) -> np.ndarray:
        n, e = np.asarray(n), np.asarray(e)
        return (n >= self.n0) & (n <= self.n1) & (e >= self.e0) & (e <= self.e1)

    def sample(self, n: np.ndarray, e: np.ndarray, channels: slice = slice(0, N_CHANNELS)) -> np.ndarray:
        """Channels at points (n, e) in km, array (N, channels); GridBoundsError off the grid."""
        n = np.ascontiguousarray(n, dtype=np.float64).ravel()
        e = np.ascontiguousarray(e, dtype=np.float64).ravel()
        if n.shape != e.shape:
            raise ValueError(f"n and e differ in size: {n.size} vs {e.size}")
        c0, c1, _ = channels.indices(N_CHANNELS)
        out = np.empty((n.size, c1 - c0))
        if not bilinear(self.nodes, self.n0, self.e0, self.inv_h, n, e, c0, c1, out):
            bad = ~self.contains(n, e) | ~np.isfinite(n) | ~np.isfinite(e)
            k = int(np.flatnonzero(bad)[0])
            raise GridBoundsError(
                f"point (n={n[k]:.3f}, e={e[k]:.3f}) km is outside the field grid "
                f"(n {self.n0:.0f}..{self.n1:.0f}, e {self.e0:.0f}..{self.e1:.0f} km)"
            )
        return out

    def values(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        """X, Y, Z in nT at plane points (km): array (N, 3)."""
        return self.sample(n, e, VALUES)

    def gradients(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        """∂(X, Y, Z)/∂(n, e) in nT/km at plane points: array (N, 3, 2)."""
        return self.sample(n, e, GRADIENT).reshape(-1, 3, 2)

    def value(self, n: float, e: float) -> np.ndarray:
        """X, Y, Z in nT at one plane point (km): array (3,)."""
        return self.sample(np.array([n]), np.array([e]), VALUES)[0]

    def gradient(self, n: float, e: float) -> np.ndarray:
        """∂(X, Y, Z)/∂(n, e) in nT/km at one plane point: array (3, 2)."""
        return self.sample(np.array([n]), np.array([e]), GRADIENT).reshape(3, 2)

    def elements_at(self, lat: float, lon: float) -> FieldElements:
        """X, Y, Z, F, H, D, I at a geodetic point (degrees), interpolated from the grid."""
        check_latitude(lat)
        check_longitude(lon)
        n, e = self.region.to_plane(lat, lon)
        return FieldElements.from_xyz(self.value(float(n), float(e)))
