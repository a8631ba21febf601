"""Performance benchmarks: ours against the reference library, side by side in one run, as ratios.

Timings are medians of repeats (``time.perf_counter``; :mod:`.timing`); every figure names what it
measures. Nothing here is a test: machines are shared and noisy, so the numbers are reported, not
asserted. The suites (:data:`SUITES`, ``geomagnav bench --suite``): the field (:mod:`.field`), the env
(:mod:`.env`), a decision (:mod:`.decision`) and training (:mod:`.training`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from geomagnav.experiments.bench.decision import bench_decision, shipped_decision_s
from geomagnav.experiments.bench.env import bench_env
from geomagnav.experiments.bench.field import (
    NEW_REGION,
    NEW_REGION_BUILD_TARGET_S,
    WMMHR_BUILD_TARGET_S,
    bench_field,
    bench_region_build,
    bench_wmmhr,
)
from geomagnav.experiments.bench.training import DAGGER_CARD, SKRL_SCRIPT, bench_dagger, bench_train

__all__ = ["DAGGER_CARD", "NEW_REGION", "NEW_REGION_BUILD_TARGET_S", "SKRL_SCRIPT", "SUITES", "WMMHR_BUILD_TARGET_S",
           "bench_dagger", "bench_decision", "bench_env", "bench_field", "bench_region_build", "bench_train",
           "bench_wmmhr", "shipped_decision_s"]

SUITES: dict[str, Callable[[], dict[str, Any]]] = {"field": bench_field, "wmmhr": bench_wmmhr, "env": bench_env,
                                                    "decision": bench_decision, "train": bench_train,
                                                    "dagger": bench_dagger}
