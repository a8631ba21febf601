"""Benchmarks of the field: grid lookups against ppigrf's synthesis, our WMMHR synthesis against the
``wmmhr`` package's, and a new region's grid built from nothing."""

from __future__ import annotations

import tempfile
import time
from datetime import datetime
from typing import Any

import numpy as np

from geomagnav.experiments.bench.timing import median_time
from geomagnav.field import FieldGrid, GridSpec, Region, igrf_ned
from geomagnav.field.models import FieldModel

#: A new 10°×10° region's grid is built and cached in at most this long (s).
NEW_REGION_BUILD_TARGET_S = 10.0
#: The 10°×10° box of the build benchmark: on the equator, where 10° of longitude is widest (the
#: most nodes of any 10°×10° box).
NEW_REGION = Region(-5.0, 5.0, 20.0, 30.0)


def bench_field(points: int = 20_000, seed: int = 0) -> dict[str, Any]:
    """Grid lookups vs direct ppigrf synthesis at the same random points of the region."""
    spec = GridSpec()
    grid = FieldGrid.load(spec)
    rng = np.random.default_rng(seed)
    lat, lon = rng.uniform(-15, -5, points), rng.uniform(10, 20, points)
    n, e = grid.region.to_plane(lat, lon)
    when = datetime(spec.when.year, spec.when.month, spec.when.day)
    ppigrf_s = median_time(lambda: igrf_ned(lat, lon, 0.0, when), repeats=3)
    vector_s = median_time(lambda: grid.values(n, e))
    gradient_s = median_time(lambda: grid.gradients(n, e))
    k = 2000

    def scalar() -> None:
        for i in range(k):
            grid.value(n[i], e[i])

    scalar_s = median_time(scalar)
    load_s = median_time(lambda: FieldGrid.load(spec), repeats=3)
    ppigrf_us = ppigrf_s / points * 1e6
    build = bench_region_build()
    return {
        "points": points,
        "ppigrf_vectorized_us_per_point": ppigrf_us,
        "grid_vectorized_us_per_point": vector_s / points * 1e6,
        "grid_gradient_vectorized_us_per_point": gradient_s / points * 1e6,
        "grid_scalar_us_per_lookup": scalar_s / k * 1e6,
        "grid_cached_load_s": load_s,
        "speedup_vectorized_vs_ppigrf": ppigrf_s / vector_s,
        "speedup_scalar_vs_ppigrf_vectorized": ppigrf_us / (scalar_s / k * 1e6),
        **build,
        # ppigrf at every node instead of the synthesis grid: the nodes times ppigrf's measured rate.
        "new_region_build_ppigrf_every_node_estimate_s": build["new_region_nodes"] * ppigrf_us * 1e-6,
        "targets": {"grid_vectorized_us_per_point": 1.0, "grid_scalar_us_per_lookup": 5.0,
                    "grid_cached_load_s": 0.2, "speedup_vectorized_vs_ppigrf": 25.0,
                    "new_region_build_s": NEW_REGION_BUILD_TARGET_S},
    }



def bench_region_build(region: Region = NEW_REGION, field: FieldModel = "igrf14",
                       target_s: float = NEW_REGION_BUILD_TARGET_S) -> dict[str, Any]:
    """Build and cache a region's grid of the ``field`` model from nothing, into an empty temporary
    cache (one run: a second would find the cache). Reports the time and its ratio to the target."""
    spec = GridSpec(region=region, field=field)
    with tempfile.TemporaryDirectory() as cache:
        t = time.perf_counter()
        grid = FieldGrid.load(spec, cache)
        build_s = time.perf_counter() - t
    return {"new_region": region.label(), "new_region_crs": region.crs,
            "new_region_nodes": int(grid.shape[0] * grid.shape[1]), "new_region_build_s": build_s,
            "new_region_build_s_over_target": build_s / target_s}


#: A new 10°×10° WMMHR grid (degree 133) is built and cached in at most this long (s).
WMMHR_BUILD_TARGET_S = 60.0


def bench_wmmhr(points: int = 2000, seed: int = 0) -> dict[str, Any]:
    """WMMHR2025: our synthesis (``geomagnav.field.wmmhr``) vs the ``wmmhr`` package's calculator at
    the same random points of the paper's region, one vectorized call each, and a new 10°×10°
    WMMHR grid built from nothing."""
    from wmmhr import wmmhr_calc

    from geomagnav.field.wmmhr import wmmhr_ned

    when = GridSpec().when
    rng = np.random.default_rng(seed)
    lat, lon = rng.uniform(-15, -5, points), rng.uniform(10, 20, points)
    result: dict[str, np.ndarray] = {}

    def package() -> None:
        calc = wmmhr_calc()
        calc.setup_time(when.year, when.month, when.day)
        calc.setup_env(lat, lon, np.zeros(points))
        result["package"] = np.column_stack(calc.forward_base())

    def ours() -> None:
        result["ours"] = wmmhr_ned(lat, lon, 0.0, when)

    package_s = median_time(package, repeats=2)  # ~1.5 s a call
    ours_s = median_time(ours)
    return {
        "points": points,
        "wmmhr_calc_vectorized_us_per_point": package_s / points * 1e6,
        "ours_vectorized_us_per_point": ours_s / points * 1e6,
        "speedup_ours_vs_wmmhr_calc": package_s / ours_s,
        "max_abs_difference_nT": float(np.max(np.abs(result["ours"] - result["package"]))),
        **bench_region_build(field="wmmhr", target_s=WMMHR_BUILD_TARGET_S),
        "targets": {"new_region_build_s": WMMHR_BUILD_TARGET_S, "max_abs_difference_nT": 0.1},
    }
