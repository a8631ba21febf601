"""What a declared success means in true distance: the success test must mean arrival.

Runs privileged reference navigators (``straight-oracle``, ``mpsc-oracle``) and the map-free
``mpsc`` on the Table 2 task set with and without noise, for both readings of the success test,
and prints SR, false-success rate and the distribution of the true distance to the target at the
declared successes. ``python -m analysis.success_check [--tasks K] [--seed S]``.

``--zetas 0.008,0.012,... --agents ppo-lstm,filter-oracle --noises 100 --readings true`` instead
prints SR, SPL and false successes of any navigators (learned ones: the shipped models) against ζ:
what a looser success test buys in SPL and costs in false successes.
"""

from __future__ import annotations

import argparse

import numpy as np

from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--zetas", default=str(NavConfig().zeta), help="ζ values, comma-separated")
    parser.add_argument("--agents", default="straight-oracle,mpsc-oracle,mpsc")
    parser.add_argument("--noises", default="none,100")
    parser.add_argument("--readings", default="true,measured", help="success tests: true and/or measured field")
    args = parser.parse_args()
    grid = FieldGrid.load()
    tasks = random_tasks(grid, args.tasks, seed=args.seed)
    print(f"floor {NavConfig().denominator_floor_nT:g} nT, {args.tasks} tasks, seed {args.seed}")
    print("| navigator | ζ | success test | noise | SR % | SPL % | false-success % | true distance at success: "
          "median / p95 / max km |")
    print("|---|---|---|---|---|---|---|---|")
    for zeta in (float(z) for z in args.zetas.split(",")):
        for success_on in args.readings.split(","):
            for noise in args.noises.split(","):
                if success_on == "measured" and noise == "none":
                    continue  # identical to the true-field test without noise, except along the step
                config = NavConfig(zeta=zeta, success_on=success_on).replace(noise=noise)
                for agent in args.agents.split(","):
                    run = run_tasks(make_navigator(agent), tasks, config, grid, seed=args.seed, progress=False)
                    m = run.metrics()
                    err = np.array([e.final_error_km for e in run.episodes if e.success])
                    dist = f"{np.median(err):.1f} / {np.percentile(err, 95):.1f} / {err.max():.1f}" if len(err) else "-"
                    print(f"| {agent} | {zeta:g} | {success_on} | {config.noise.name} | {100 * m['sr']:.1f} | "
                          f"{100 * m['spl']:.1f} | {100 * m['false_success_rate']:.1f} | {dist} |", flush=True)


if __name__ == "__main__":
    main()
