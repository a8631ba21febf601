"""Where the heading reference's world default should fly the hull's reading: the selection set by stated error.

The world's selection set (:mod:`geomagnav.paper.validation`: every fourth training region, 60 random tasks each,
task and env seed 1) without the paper's region, whose own pair and thresholds are chosen on its own tasks.
Flown under ``--sensor heading-ref --heading-error E`` at each noise by the three things the default
(:class:`~geomagnav.agents.referenced.ReferencedChoice`) can fly away from home:

- ``hull``: the strapdown pair through the hull's reading (the same at any error: the error cancels);
- ``direct``: the world pair ``ppo-lstm-heading-ref-world`` on the reading resolved with the reference;
- ``choice``: both, each vehicle steered by the strapdown pair once its gate calls the sensor quiet, else by the
  world pair (the default's ``split`` band, here at every error).

Prints SR / SPL % pooled over the regions per noise, and their sums over the noises: the hull reading should
fly alone from the error where its sums overtake the choice's
(:data:`~geomagnav.agents.referenced.HULL_ALWAYS_WORLD_DEG`). Selection figures by design.

``--held-out`` checks a choice made so: on the world protocol's held-out tasks (14 regions, ``--tasks`` 100 a
region, seed 0) the default ``ppo-lstm`` against ``choice`` at each error, paired task by task (the tasks only
one reached, McNemar's exact p, the SPL difference with its paired bootstrap interval).

``python -m analysis.heading_thresholds [--errors 0.02,0.05,0.06,0.07,0.1] [--noises none,5,30,100] [--tasks 60]
[--held-out]``
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

import numpy as np

from geomagnav.agents.base import Navigator
from geomagnav.agents.loading import at_home, load_learned_navigator
from geomagnav.agents.referenced import ReferencedChoice
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.stats import mcnemar_p, paired_bootstrap_interval
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions
from geomagnav.paper.validation import validate, validation_regions

WORLD_PAIR, HULL_PAIR = "ppo-lstm-heading-ref-world", "ppo-lstm-strapdown"
NOISES = ("none", "5", "30", "100")


def choice() -> Navigator:
    """The world default's per-vehicle choice at any stated error (its hull-always threshold out of reach)."""
    direct = load_learned_navigator("ppo-lstm", WORLD_PAIR, "heading-ref")
    body = load_learned_navigator("ppo-lstm", HULL_PAIR, "heading-ref")
    return ReferencedChoice(direct.name, direct, body, hull_always_deg=90.0)


def pooled_away(agent: str | Callable[[], Navigator], model: str | None, error: float, noises: Sequence[str],
                tasks: int) -> list[tuple[float, float]]:
    """(SR, SPL) % per noise, pooled over the selection set's regions other than the paper's."""
    away = {name for name, region in validation_regions() if not at_home(region)}
    result = validate(agent, model, "heading-ref", noises, tasks=tasks, heading_error_deg=error)
    out = []
    for noise in noises:
        rows = [r for name, r in result[noise]["regions"].items() if name in away]
        n = sum(r["n_tasks"] for r in rows)
        out.append((100 * sum(r["n_tasks"] * r["sr"] for r in rows) / n,
                    100 * sum(r["n_tasks"] * r["spl"] for r in rows) / n))
    return out


def held_out(error: float, noise: str, tasks: int) -> str:
    """The default against :func:`choice` on the held-out regions' world tasks at ``error`` and ``noise``."""
    default, chosen = [], []
    for _, region in world_regions("held_out"):
        grid = FieldGrid.load(GridSpec(region=region))
        task_set = random_tasks(grid, tasks, seed=0)
        config = NavConfig(grid=grid.spec, sensor="heading-ref", heading_error_deg=error).replace(noise=noise)
        for out, navigator in ((default, make_navigator("ppo-lstm", sensor="heading-ref", region=region)),
                               (chosen, choice())):
            out += run_tasks(navigator, task_set, config, grid, seed=0, progress=False).episodes
    a, b = (np.array([e.success for e in r]) for r in (default, chosen))
    spl_a, spl_b = (np.array([e.spl for e in r]) for r in (default, chosen))
    d = paired_bootstrap_interval(spl_a, spl_b)
    return (f"| {error:g}° | {noise} | {100 * a.mean():.1f} / {100 * spl_a.mean():.1f} | "
            f"{100 * b.mean():.1f} / {100 * spl_b.mean():.1f} | {int((a & ~b).sum())} / {int((~a & b).sum())} | "
            f"{mcnemar_p(a, b):.3f} | {100 * d.value:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}] |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--errors", default="0.02,0.05,0.06,0.07,0.1", help="stated errors, degrees")
    parser.add_argument("--noises", default=",".join(NOISES))
    parser.add_argument("--tasks", type=int, default=None,
                        help="tasks a region (default 60, the selection set's; with --held-out 100)")
    parser.add_argument("--held-out", action="store_true", help="check the default on the held-out regions")
    args = parser.parse_args(argv)
    noises = args.noises.split(",")
    errors = [float(e) for e in args.errors.split(",")]
    if args.held_out:
        print("| error | noise | default SR / SPL | choice SR / SPL | only one (default / choice) | p | SPL diff |")
        print("|---|---|---|---|---|---|---|")
        for error in errors:
            for noise in noises:
                print(held_out(error, noise, args.tasks or 100), flush=True)
        return
    runs = [("hull (any error)", "ppo-lstm", HULL_PAIR, errors[0])]
    for error in errors:
        runs += [(f"direct at {error:g}°", "ppo-lstm", WORLD_PAIR, error),
                 (f"choice at {error:g}°", choice, None, error)]
    print("| reading | " + " | ".join(f"{n} SR / SPL" for n in noises) + " | Σ SR | Σ SPL |")
    print("|---" * (len(noises) + 3) + "|")
    for label, agent, model, error in runs:
        cells = pooled_away(agent, model, error, noises, args.tasks or 60)
        print(f"| {label} | " + " | ".join(f"{sr:.1f} / {spl:.1f}" for sr, spl in cells)
              + f" | {sum(c[0] for c in cells):.1f} | {sum(c[1] for c in cells):.1f} |", flush=True)


if __name__ == "__main__":
    main()
