"""The figures of the WMMHR field model (``docs/environment.md``, "Field models").

1. Our synthesis (``geomagnav.field.wmmhr``) against the package's calculator ``wmmhr.wmmhr_calc`` at
   random points worldwide (latitude within ±89°, heights −1 to 1000 km, dates across the model's span).
2. The grid's spline against direct synthesis at random points of three 10°×10° boxes, for several
   synthesis spacings: values (nT) and the plane gradient (nT/km, against central differences).
3. The 2 km grid's bilinear lookup error (values and gradient channels) in the paper's region.
4. The crust (WMMHR minus its degree-15 core) in the paper's region: range, RMS and gradient, beside
   the core's gradient and WMMHR minus IGRF-14.
5. The build of a new 10°×10° WMMHR grid into an empty cache.

``python -m analysis.wmmhr_check [--points K] [--seed S]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from datetime import date, timedelta

import numpy as np

from geomagnav.field import FieldGrid, GridSpec, Region, igrf_ned
from geomagnav.field.grid import node_axes, plane_splines
from geomagnav.field.wmmhr import WMMHR_CORE_DEGREE, WMMHR_LAST, wmmhr_coefficients, wmmhr_ned

#: The boxes of the spline measurement: the widest 10°×10° box (on the equator), a northern and a
#: southern one at high latitude (as the IGRF-14 figures of the grid's docstring).
BOXES = ((-5.0, 5.0, 20.0, 30.0), (55.0, 65.0, 0.0, 10.0), (-69.0, -60.0, 130.0, 140.0))
PAPER = Region()


def against_package(points: int, rng: np.random.Generator, dates: int = 10) -> None:
    """``points`` random points worldwide over ``dates`` random dates, one vectorized call a date for
    each side (the calculator takes one date a call)."""
    from wmmhr import wmmhr_calc

    first = wmmhr_coefficients().first_date
    worst, ours_s, theirs_s = 0.0, 0.0, 0.0
    wmmhr_ned(0.0, 0.0, 0.0, first)  # warm-up: numba's cached kernel
    calc = wmmhr_calc()
    calc.setup_time(first.year, first.month, first.day)  # warm-up: its coefficient file
    for d in rng.integers(0, (WMMHR_LAST - first).days, dates):
        when, k = first + timedelta(days=int(d)), points // dates
        lat, lon, height = rng.uniform(-89.0, 89.0, k), rng.uniform(-180.0, 180.0, k), rng.uniform(-1.0, 1000.0, k)
        t = time.perf_counter()
        got = wmmhr_ned(lat, lon, height, when)
        ours_s += time.perf_counter() - t
        t = time.perf_counter()
        calc.setup_time(when.year, when.month, when.day)
        calc.setup_env(lat, lon, height)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # its blackout-zone and altitude notes
            ref = np.column_stack(calc.forward_base())
        theirs_s += time.perf_counter() - t
        worst = max(worst, float(np.max(np.abs(got - ref))))
    n = dates * (points // dates)
    print(f"1. against wmmhr_calc at {n} random points worldwide, {dates} dates, heights -1 to 1000 km: max "
          f"|ΔX, ΔY, ΔZ| {worst:.2e} nT; {1e6 * ours_s / n:.1f} µs a point here against {1e6 * theirs_s / n:.0f} µs "
          f"({theirs_s / ours_s:.0f}×)")


def _direct(region: Region, when: date, n: np.ndarray, e: np.ndarray) -> np.ndarray:
    return wmmhr_ned(*region.to_latlon(n, e), 0.0, when)


def _central(region: Region, when: date, n: np.ndarray, e: np.ndarray, h: float = 0.05) -> np.ndarray:
    """∂(X, Y, Z)/∂(n, e) by central differences of direct synthesis (nT/km), array (N, 3, 2)."""
    dn = (_direct(region, when, n + h, e) - _direct(region, when, n - h, e)) / (2 * h)
    de = (_direct(region, when, n, e + h) - _direct(region, when, n, e - h)) / (2 * h)
    return np.stack([dn, de], axis=-1)


def spline_error(points: int, rng: np.random.Generator, spacings: tuple[float, ...] = (10.0, 5.0, 4.0)) -> None:
    print(f"2. the spline against direct synthesis, {points} random points a box: max error of values (nT) / "
          "gradient (nT/km)")
    print("| box | " + " | ".join(f"{s:g} km" for s in spacings) + " |")
    print("|---|" + "---|" * len(spacings))
    for box in BOXES:
        spec = GridSpec(region=Region(*box), field="wmmhr")
        lat, lon = rng.uniform(box[0], box[1], points), rng.uniform(box[2], box[3], points)
        n, e = spec.region.to_plane(lat, lon)
        ref, grad = wmmhr_ned(lat, lon, 0.0, spec.when), _central(spec.region, spec.when, n, e)
        cells = []
        for step in spacings:
            splines = plane_splines(spec, *node_axes(spec), synthesis_km=step)
            value = max(float(np.max(np.abs(s.ev(n, e) - ref[:, c]))) for c, s in enumerate(splines))
            slope = max(float(np.max(np.abs(s.ev(n, e, dx=dx, dy=1 - dx) - grad[:, c, 1 - dx])))
                        for c, s in enumerate(splines) for dx in (0, 1))
            cells.append(f"{value:.1e} / {slope:.1e}")
        print(f"| {spec.region.label()} | " + " | ".join(cells) + " |")


def lookup_error(points: int, rng: np.random.Generator) -> FieldGrid:
    with tempfile.TemporaryDirectory() as cache:
        grid = FieldGrid.load(GridSpec(field="wmmhr"), cache)
    lat, lon = rng.uniform(-15.0, -5.0, points), rng.uniform(10.0, 20.0, points)
    n, e = grid.region.to_plane(lat, lon)
    value = np.abs(grid.values(n, e) - wmmhr_ned(lat, lon, 0.0, grid.spec.when))
    slope = np.abs(grid.gradients(n, e) - _central(grid.region, grid.spec.when, n, e))
    i, j = rng.integers(0, grid.shape[0], points), rng.integers(0, grid.shape[1], points)
    node = np.abs(grid.nodes[i, j, :3] - wmmhr_ned(grid.nodes[i, j, 9], grid.nodes[i, j, 10], 0.0, grid.spec.when))
    print(f"3. the 2 km grid in {grid.region.label()}, {points} random points: bilinear values max {value.max():.3f} "
          f"nT (RMS {np.sqrt(np.mean(value ** 2)):.4f}), gradient max {slope.max():.4f} nT/km; the nodes against "
          f"direct synthesis max {node.max():.1e} nT")
    return grid


def crust(grid: FieldGrid) -> None:
    step = max(1, round(10.0 / grid.h))
    nodes = grid.nodes[::step, ::step]
    inside = grid.region.contains(nodes[..., 9], nodes[..., 10])
    lat, lon, when = nodes[..., 9][inside], nodes[..., 10][inside], grid.spec.when
    part = wmmhr_ned(lat, lon, 0.0, when, n_min=WMMHR_CORE_DEGREE + 1)
    core = wmmhr_ned(lat, lon, 0.0, when, n_max=WMMHR_CORE_DEGREE)
    igrf = igrf_ned(lat, lon, 0.0, when)
    total_f = np.linalg.norm(core + part, axis=-1) - np.linalg.norm(core, axis=-1)
    print(f"4. the crust (degrees {WMMHR_CORE_DEGREE + 1}-133) in {grid.region.label()}, {lat.size} points 10 km "
          "apart:")
    for c, name in enumerate("XYZ"):
        diff = core[:, c] + part[:, c] - igrf[:, c]
        print(f"   {name}: {part[:, c].min():+.1f} to {part[:, c].max():+.1f} nT, RMS "
              f"{np.sqrt(np.mean(part[:, c] ** 2)):.1f}; WMMHR minus IGRF-14 {diff.min():+.1f} to {diff.max():+.1f} nT")
    print(f"   F anomaly (|core + crust| - |core|): {total_f.min():+.1f} to {total_f.max():+.1f} nT")
    # gradients on the plane: the grid's channels (whole model) and central differences of the crust alone
    sub = np.flatnonzero(inside.ravel())[:: max(1, inside.sum() // 2000)]
    n = (grid.n0 + np.arange(grid.shape[0])[::step] * grid.h)[:, None] + 0 * nodes[..., 0]
    e = (grid.e0 + np.arange(grid.shape[1])[::step] * grid.h)[None, :] + 0 * nodes[..., 0]
    n, e = n.ravel()[sub], e.ravel()[sub]
    h = 0.5

    def crust_at(dn: float, de: float) -> np.ndarray:
        return wmmhr_ned(*grid.region.to_latlon(n + dn, e + de), 0.0, when, n_min=WMMHR_CORE_DEGREE + 1)

    g_crust = np.stack([(crust_at(h, 0) - crust_at(-h, 0)) / (2 * h), (crust_at(0, h) - crust_at(0, -h)) / (2 * h)],
                       axis=-1)
    g_total = grid.gradients(n, e)
    for c, name in enumerate("XYZ"):
        mag_c = np.hypot(g_crust[:, c, 0], g_crust[:, c, 1])
        mag_t = np.hypot(g_total[:, c, 0] - g_crust[:, c, 0], g_total[:, c, 1] - g_crust[:, c, 1])
        print(f"   |∇{name}| of the crust: median {np.median(mag_c):.2f}, p95 {np.percentile(mag_c, 95):.2f}, max "
              f"{mag_c.max():.2f} nT/km; of the core: median {np.median(mag_t):.2f} nT/km ({n.size} points)")


def build_time() -> None:
    region = Region(*BOXES[0])
    with tempfile.TemporaryDirectory() as cache:
        t = time.perf_counter()
        grid = FieldGrid.load(GridSpec(region=region, field="wmmhr"), cache)
        seconds = time.perf_counter() - t
    print(f"5. a new WMMHR grid of {region.label()} ({grid.shape[0]} x {grid.shape[1]} nodes) built and cached in "
          f"{seconds:.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=3000, help="random points of each measurement (default 3000)")
    parser.add_argument("--package-points", type=int, default=2000,
                        help="random points of the comparison with wmmhr_calc (default 2000)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    against_package(args.package_points, rng)
    spline_error(args.points, rng)
    crust(lookup_error(args.points, rng))
    build_time()


if __name__ == "__main__":
    main()
