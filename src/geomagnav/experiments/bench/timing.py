"""The clock of the benchmarks: the median of repeated timings after a warm-up."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_time(fn: Callable[[], object], repeats: int = 5) -> float:
    """The median wall time (s, ``time.perf_counter``) of ``repeats`` calls of ``fn`` after one untimed call."""
    fn()  # warm-up (numba compilation, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def interleaved_walls(runs: dict[str, Callable[[], float]], repeats: int) -> dict[str, list[float]]:
    """Each run's own timings (each run returns its seconds), ``repeats`` passes over all of them, every
    other pass in reverse order: on a shared machine a slow spell then falls on each run alike."""
    walls: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(repeats):
        for name in runs if r % 2 == 0 else list(runs)[::-1]:
            walls[name].append(runs[name]())
    return walls
