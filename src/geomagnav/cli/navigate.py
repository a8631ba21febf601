"""``geomagnav navigate``: a navigator on one task between two places, and its trajectory map."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING, Self

from geomagnav.cli.common import RunOptions, add_run_options, print_metrics
from geomagnav.cli.options import add_disturbance_options, add_sensor_options, write_json

if TYPE_CHECKING:
    import numpy as np

    from geomagnav.envs import NavConfig
    from geomagnav.envs.tasks import Task
    from geomagnav.field import FieldGrid

NAME = "navigate"
HELP = "run a navigator on one task and write its trajectory map"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav navigate`` to its parser."""
    add_run_options(p)
    p.add_argument("--from", dest="from_", required=True, metavar="P", help="start: a place name or LAT,LON")
    p.add_argument("--to", required=True, metavar="P", help="target: a place name or LAT,LON")
    add_sensor_options(p)
    add_disturbance_options(p)


def map_path(plot: str | None, agent: str) -> str:
    """Where ``navigate`` writes its map: --plot, or results/navigate-AGENT.png."""
    return plot or f"results/navigate-{agent}.png"


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav navigate``."""

    run: RunOptions
    """The navigator, its env and outputs (``plot`` None: :func:`map_path`'s default)."""
    from_: str
    """Start: a place name or LAT,LON in degrees (--from)."""
    to: str
    """Target: a place name or LAT,LON in degrees."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(run=RunOptions.from_args(args), from_=args.from_, to=args.to)


def run(options: Options) -> None:
    """Fly the navigator from --from to --to; print how it went, write its JSON and its map."""
    from geomagnav.envs.tasks import parse_place, place_task
    from geomagnav.experiments.evaluate import run_json, run_tasks
    from geomagnav.experiments.figures import plot_trajectories
    from geomagnav.field import FieldGrid
    from geomagnav.field.models import FIELD_LABELS

    opts, agent = options.run, options.run.agent
    config = opts.env.config([parse_place(options.from_)[1:], parse_place(options.to)[1:]])
    navigator = opts.navigator(config)
    grid = FieldGrid.load(config.grid)
    print(f"region {grid.region.label()} on {grid.region.crs}, field {FIELD_LABELS[grid.spec.field]} of "
          f"{grid.spec.when.isoformat()}")
    task = place_task(grid.region, options.from_, options.to)
    result = run_tasks(navigator, [task], config, grid, seed=opts.seed, progress=False, label=agent)
    ep = result.episodes[0]
    outcome = "reached the target" if ep.success else "did not reach the target"
    print(f"{agent} {task.name}: {outcome} in {ep.steps} steps; path {ep.path_km:.1f} km for "
          f"{ep.straight_km:.1f} km straight; final error {ep.final_error_km:.1f} km")
    print_metrics(agent, result.metrics())
    signature = _signature(grid, config, task, ep.target)
    _downhill(grid, config, task)
    _displacement(grid, task)
    write_json(opts.json, run_json(result, grid, config, opts.model, opts.seed))
    plot = map_path(opts.plot, agent)
    plot_trajectories(grid, {agent: [ep.trajectory]}, ep.trajectory[:1], ep.target[None], plot,
                      title=f"{agent}: {task.name}, noise {config.noise.name}", signature=signature)
    print(f"wrote {plot}")


def _downhill(grid: FieldGrid, config: NavConfig, task: Task) -> None:
    """Print where the signature distance the sensor reads (H and Z, or X, Y and Z), followed downhill from the
    start, comes to rest: at the target, or in a deceptive minimum away from it (a diagnostic off the map)."""
    from geomagnav.envs.identifiability import GHOST_KM, components_of, descents

    d = descents(grid, [task], config, components=components_of(config.sensor))
    end, path = float(d.end_km[0]), float(d.path_km[0])
    print(f"the signature distance, followed downhill from the start, rests {end:.0f} km from the target after "
          f"{path:.0f} km" + (f": beyond {GHOST_KM:g} km, a deceptive task (docs/results.md, the crust)"
                              if end > GHOST_KM else ""))


def _displacement(grid: FieldGrid, task: Task) -> None:
    """On a field with a crust, print how far the crust moves the target's signature from where the core field
    alone reads it (:mod:`geomagnav.envs.displacement`; a diagnostic off the map)."""
    import math

    from geomagnav.envs.displacement import MARGIN_DEG, task_displacements
    from geomagnav.field import GridSpec

    if grid.spec.field == GridSpec.field:
        return  # the core field itself: the signature sits on its target
    km = float(task_displacements(grid, [task])[0])
    where = f"{km:.0f} km from the target" if math.isfinite(km) else f"nowhere within {MARGIN_DEG:g}° of the region"
    print(f"the core field alone reads the target's signature {where} (the crust's displacement: how far a smooth "
          "model of the field misplaces the target; docs/results.md, the crust's far field)")


def _signature(grid: FieldGrid, config: NavConfig, task: Task, target: np.ndarray) -> np.ndarray | None:
    """Under a body-frame sensor, the points whose H and Z match the target's (printed: how far they
    reach, a diagnostic of the task off the map); None under NED, whose whole signature is read."""
    from geomagnav.envs.sensor import get_sensor

    if not get_sensor(config.sensor).body_frame:
        return None
    from geomagnav.envs.identifiability import GHOST_KM, SignatureSets, farthest_km

    signature = SignatureSets(grid, config).of(task)
    far = farthest_km(signature, target)
    print(f"H and Z match the target's up to {far:.0f} km from it"
          + (f": beyond {GHOST_KM:g} km a ghost, which a strapdown navigator cannot tell from the target "
             "by the field (docs/learned.md)" if far > GHOST_KM else ""))
    return signature
