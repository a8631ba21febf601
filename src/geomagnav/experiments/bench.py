"""Performance benchmarks: ours against the reference library, side by side in one run, as ratios.

Timings are medians of repeats (``time.perf_counter``); every figure names what it measures.
Nothing here is a test: machines are shared and noisy, so the numbers are reported, not asserted.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from datetime import datetime
from typing import Any

import numpy as np

from geomagnav.field import FieldGrid, GridSpec, igrf_ned


def _median_time(fn: Callable[[], object], repeats: int = 5) -> float:
    fn()  # warm-up (numba compilation, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def bench_field(points: int = 20_000, seed: int = 0) -> dict[str, Any]:
    """Grid lookups vs direct ppigrf synthesis at the same random points of the region."""
    spec = GridSpec()
    grid = FieldGrid.load(spec)
    rng = np.random.default_rng(seed)
    lat, lon = rng.uniform(-15, -5, points), rng.uniform(10, 20, points)
    n, e = grid.region.to_plane(lat, lon)
    when = datetime(spec.when.year, spec.when.month, spec.when.day)
    ppigrf_s = _median_time(lambda: igrf_ned(lat, lon, 0.0, when), repeats=3)
    vector_s = _median_time(lambda: grid.values(n, e))
    gradient_s = _median_time(lambda: grid.gradients(n, e))
    k = 2000

    def scalar() -> None:
        for i in range(k):
            grid.value(n[i], e[i])

    scalar_s = _median_time(scalar)
    load_s = _median_time(lambda: FieldGrid.load(spec), repeats=3)
    ppigrf_us = ppigrf_s / points * 1e6
    return {
        "points": points,
        "ppigrf_vectorized_us_per_point": ppigrf_us,
        "grid_vectorized_us_per_point": vector_s / points * 1e6,
        "grid_gradient_vectorized_us_per_point": gradient_s / points * 1e6,
        "grid_scalar_us_per_lookup": scalar_s / k * 1e6,
        "grid_cached_load_s": load_s,
        "speedup_vectorized_vs_ppigrf": ppigrf_s / vector_s,
        "speedup_scalar_vs_ppigrf_vectorized": ppigrf_us / (scalar_s / k * 1e6),
        "targets": {"grid_vectorized_us_per_point": 1.0, "grid_scalar_us_per_lookup": 5.0,
                    "grid_cached_load_s": 0.2, "speedup_vectorized_vs_ppigrf": 25.0},
    }


def bench_env(num_envs: int = 1024, steps: int = 300, single_steps: int = 30_000, seed: int = 0) -> dict[str, Any]:
    """Single Gymnasium env, the batched core, and Gymnasium's SyncVectorEnv of the single env."""
    import gymnasium as gym

    import geomagnav  # noqa: F401 - registers GeoMagNav-v0
    from geomagnav.envs.core import NavCore
    from geomagnav.envs.gym_env import GeoMagNavEnv

    grid = FieldGrid.load()
    rng = np.random.default_rng(seed)

    env = gym.make("GeoMagNav-v0", grid=grid)
    env.reset(seed=seed)
    single_actions = rng.uniform(-0.3, 0.3, (single_steps, 2)).astype(np.float32)

    def run_single() -> None:
        for a in single_actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    single_s = _median_time(run_single, repeats=3)

    core = NavCore(num_envs, grid=grid)
    core.reset(seed=seed)
    batch_actions = rng.uniform(-0.3, 0.3, (steps, num_envs, 2))

    def run_core() -> None:
        for a in batch_actions:
            core.step(a)

    core_s = _median_time(run_core, repeats=3)

    sync = gym.vector.SyncVectorEnv([lambda: GeoMagNavEnv(grid=grid) for _ in range(num_envs)])
    sync.reset(seed=seed)
    sync_steps = max(10, steps // 10)

    def run_sync() -> None:
        for a in batch_actions[:sync_steps]:
            sync.step(a.astype(np.float32))

    sync_s = _median_time(run_sync, repeats=3)
    core_rate = num_envs * steps / core_s
    sync_rate = num_envs * sync_steps / sync_s
    return {
        "single_env_steps_per_s": single_steps / single_s,
        "batched_core_vehicle_steps_per_s": core_rate,
        "sync_vector_env_vehicle_steps_per_s": sync_rate,
        "num_envs": num_envs,
        "speedup_core_vs_sync_vector_env": core_rate / sync_rate,
        "targets": {"single_env_steps_per_s": 50_000, "batched_core_vehicle_steps_per_s": 2_000_000},
    }


SUITES: dict[str, Callable[[], dict[str, Any]]] = {"field": bench_field, "env": bench_env}
