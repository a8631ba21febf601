"""Where the path is long: how far past the straight line the navigators fly, and where.

SPL = S · L*/max(L, L*), so on a reached target what SPL loses is the path flown beyond the straight
distance. This splits that excess, for every reached target, into the part flown before the vehicle first
comes within ``--near`` km of the target (the approach) and the part flown after (the end game), and reports
the median path ratio L/L*, the two parts' shares of all excess path, the share of steps flown within
``--near`` km, and the mean turn per step. The runs: the default ``ppo-lstm``, ``mpsc`` and the privileged
``filter-oracle`` in the paper's region, noise-free and at 100 nT, with the paper's NED reading and with a
heading reference of ``--error`` degrees (random tasks of seed ``--seed``, 100–500 km).

``python -m analysis.path_length [--tasks 300] [--seed 0] [--near 20] [--error 0.3]``
"""

from __future__ import annotations

import argparse

import numpy as np

from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.guidance import wrap_angles
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.metrics import Episode, segment_headings
from geomagnav.field import FieldGrid

AGENTS = ("ppo-lstm", "mpsc", "filter-oracle")


def excess_split(e: Episode, near_km: float) -> tuple[float, float]:
    """The path (km) flown beyond the straight distance, before and after the first point within ``near_km``
    of the target: the approach's excess is the path to that point less the straight distance it closed, the end
    game's the rest of the path less the distance left at that point (each at least 0)."""
    flown, distance = e.flown_km, e.distance_km
    inside = np.flatnonzero(distance <= near_km)
    if not len(inside):
        return max(e.path_km - e.straight_km, 0.0), 0.0
    i = int(inside[0])
    approach = max(flown[i] - (e.straight_km - distance[i]), 0.0)
    return approach, max(flown[-1] - flown[i] - distance[i], 0.0)


def mean_turn_rad(e: Episode) -> float:
    """Mean absolute change of the track direction between consecutive steps (rad)."""
    if e.steps < 2:
        return 0.0
    return float(np.mean(np.abs(wrap_angles(np.diff(segment_headings(e.trajectory))))))


def row(episodes: list[Episode], near_km: float) -> dict[str, float]:
    """The statistics of the module docstring over the reached targets of ``episodes``."""
    reached = [e for e in episodes if e.success]
    if not reached:
        return {"reached": 0.0}
    split = np.array([excess_split(e, near_km) for e in reached])
    total = max(split.sum(), 1e-9)  # km; all-straight flights have no excess to share out
    near = [np.mean(e.distance_km[1:] <= near_km) for e in reached]
    return {"reached": len(reached) / len(episodes),
            "ratio_median": float(np.median([e.path_km / e.straight_km for e in reached])),
            "approach_share": float(split[:, 0].sum() / total), "end_share": float(split[:, 1].sum() / total),
            "near_steps": float(np.mean(near)), "turn_rad": float(np.mean([mean_turn_rad(e) for e in reached]))}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--near", type=float, default=20.0, help="the end game's radius, km (default 20)")
    parser.add_argument("--error", type=float, default=0.3, help="the heading reference's error, deg (default 0.3)")
    args = parser.parse_args(argv)
    grid = FieldGrid.load()
    tasks = random_tasks(grid, args.tasks, args.seed)
    print(f"| sensor | noise | navigator | reached % | median L/L* | excess before {args.near:g} km % | "
          f"after % | steps within {args.near:g} km % | mean turn a step, rad |")
    print("|---|---|---|---|---|---|---|---|---|")
    for sensor, error in (("ned", 0.0), ("heading-ref", args.error)):
        for noise in ("none", "100"):
            config = NavConfig(grid=grid.spec, sensor=sensor, noise=parse_noise(noise),
                               **({"heading_error_deg": error} if sensor == "heading-ref" else {}))
            for agent in AGENTS:
                run = run_tasks(make_navigator(agent, sensor=sensor), tasks, config, grid, args.seed, progress=False)
                r = row(run.episodes, args.near)
                label = sensor if sensor == "ned" else f"{sensor} {error:g}°"
                if not r["reached"]:
                    print(f"| {label} | {noise} | `{agent}` | 0 | | | | | |")
                    continue
                print(f"| {label} | {noise} | `{agent}` | {100 * r['reached']:.1f} | {r['ratio_median']:.2f} | "
                      f"{100 * r['approach_share']:.0f} | {100 * r['end_share']:.0f} | {100 * r['near_steps']:.0f} | "
                      f"{r['turn_rad']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
