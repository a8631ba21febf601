"""Two navigators' ``geomagnav evaluate --json`` results on the same tasks, paired task by task.

``python -m analysis.compare_runs DIR_A DIR_B``: every ``NAME.json`` that both folders hold (one evaluation each,
the same region, tasks and seed) is paired by task. Per file and pooled: each side's SR and SPL (%), the SPL
difference A − B with its 95 % paired-bootstrap interval (tasks resampled, seed 0), and McNemar's exact p for
the arrivals. This is how "no worse beyond its interval" is read: the interval of the difference on the same
tasks, not two intervals side by side.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geomagnav.experiments.stats import mcnemar_p, paired_bootstrap_interval


@dataclass(frozen=True)
class Tasks:
    """One evaluation's tasks: where each started and was bound for, whether it arrived, its SPL term."""

    keys: list[tuple[float, ...]]
    success: np.ndarray
    spl: np.ndarray


def load_tasks(path: Path) -> Tasks:
    """The tasks of one ``evaluate --json`` result; SPL term S · l / max(p, l) (paper eq. 9), l the straight
    distance and p the path flown (km)."""
    episodes = json.loads(path.read_text())["episodes"]
    success = np.array([bool(e["success"]) for e in episodes])
    straight = np.array([float(e["straight_km"]) for e in episodes])
    path_km = np.array([float(e["path_km"]) for e in episodes])
    spl = success * straight / np.maximum(np.maximum(path_km, straight), 1e-9)
    return Tasks([tuple(e["start"]) + tuple(e["target"]) for e in episodes], success, spl)


def paired(a: Tasks, b: Tasks, name: str) -> None:
    """Refuse two evaluations that are not of the same tasks (one line)."""
    if len(a.keys) != len(b.keys) or not np.allclose(np.array(a.keys), np.array(b.keys), rtol=0, atol=1e-9):
        sys.exit(f"compare_runs: {name}: the two results are not of the same tasks")


def row(name: str, a: Tasks, b: Tasks) -> str:
    """One table row: SR / SPL of each, the SPL difference and its interval, McNemar's p."""
    d = paired_bootstrap_interval(a.spl, b.spl)
    return (f"| {name} | {len(a.spl)} | {100 * a.success.mean():.1f} / {100 * a.spl.mean():.1f} | "
            f"{100 * b.success.mean():.1f} / {100 * b.spl.mean():.1f} | {100 * d.value:+.1f} "
            f"[{100 * d.low:+.1f}, {100 * d.high:+.1f}] | {mcnemar_p(a.success, b.success):.2f} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path, help="folder of evaluate --json results (A)")
    parser.add_argument("b", type=Path, help="folder of the same evaluations of another navigator (B)")
    args = parser.parse_args(argv)
    names = sorted({p.name for p in args.a.glob("*.json")} & {p.name for p in args.b.glob("*.json")})
    if not names:
        sys.exit(f"compare_runs: {args.a} and {args.b} hold no result of the same name")
    print("| result | tasks | A: SR / SPL % | B: SR / SPL % | SPL A − B [95 %] | McNemar p |")
    print("|---|---|---|---|---|---|")
    pooled_a, pooled_b = [], []
    for name in names:
        a, b = load_tasks(args.a / name), load_tasks(args.b / name)
        paired(a, b, name)
        print(row(name.removesuffix(".json"), a, b))
        pooled_a.append(a)
        pooled_b.append(b)

    def pool(ts: list[Tasks]) -> Tasks:
        return Tasks([k for t in ts for k in t.keys], np.concatenate([t.success for t in ts]),
                     np.concatenate([t.spl for t in ts]))

    print(row("**pooled**", pool(pooled_a), pool(pooled_b)))


if __name__ == "__main__":
    main()
