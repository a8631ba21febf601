"""How a navigator's failed episodes end: out of steps, or out of the navigable area, and whether the signature
distance was still falling when it left.

``python -m analysis.failure_kinds --region NAME [--sensor ned] [--field wmmhr] [--agent ppo-lstm] [--tasks 100]
[--seed 0]``: the world protocol's tasks of one held-out region (task and env seed ``seed``), flown noise-free by
``agent`` (its default model for the sensor and region). For every failed episode the true signature distance m
(nT, ‖B − B_target‖ of X, Y, Z, read from the field grid after the flight: the analysis reads the truth, the
navigator did not) along its track: where it was lowest, and how the episode ended. An episode that left the area
with m at its lowest at the last step was following the field downhill out of the box: no local minimum held it,
so a detector of circling (``+search``) cannot see it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.metrics import is_false_success
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.world import world_regions


@dataclass(frozen=True)
class Failure:
    """One failed episode: its steps, how it ended (``steps`` run out, ``left`` the area, or ``false`` success
    away from the target) and m (nT) at its start, lowest and end, the step of the lowest, the distance to the
    target (km) there and at the end."""

    steps: int
    ended: str
    m_start: float
    m_lowest: float
    lowest_at: int
    m_end: float
    km_at_lowest: float
    km_at_end: float

    @property
    def falling_at_exit(self) -> bool:
        """Left the area with m at its lowest on the last step (within 1 nT)."""
        return self.ended == "left" and self.m_end <= self.m_lowest + 1.0


def failures(region: str, sensor: str = "ned", field: str = "wmmhr", agent: str = "ppo-lstm", tasks: int = 100,
             seed: int = 0) -> tuple[int, list[Failure]]:
    """The tasks flown and the failures (module docstring) of ``agent`` in held-out ``region``."""
    box = dict(world_regions("held_out")).get(region)
    if box is None:
        raise ValueError(f"no held-out region {region!r}; choose from "
                         f"{', '.join(n for n, _ in world_regions('held_out'))}")
    grid = FieldGrid.load(GridSpec(region=box, field=field))
    task_set = random_tasks(FieldGrid.load(GridSpec(region=box)), tasks, seed=seed)  # the world protocol's
    config = NavConfig(grid=grid.spec, sensor=sensor)
    run = run_tasks(make_navigator(agent, None, seed=seed, sensor=sensor, region=box), task_set, config, grid,
                    seed=seed, progress=False)
    out = []
    for episode in run.episodes:
        track = episode.trajectory
        km = np.linalg.norm(track - episode.target, axis=1)
        false = is_false_success(episode.success, float(km[-1]), float(km[0]))
        if episode.success and not false:
            continue
        m = np.linalg.norm(grid.values(track[:, 0], track[:, 1]) - grid.value(*episode.target), axis=1)
        ended = "false" if false else "steps" if episode.steps >= config.max_steps else "left"
        low = int(np.argmin(m))
        out.append(Failure(episode.steps, ended, float(m[0]), float(m[low]), low, float(m[-1]), float(km[low]),
                           float(km[-1])))
    return len(run.episodes), out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--region", required=True, help="a held-out region's name (geomagnav.field.world)")
    parser.add_argument("--sensor", default="ned")
    parser.add_argument("--field", default="wmmhr")
    parser.add_argument("--agent", default="ppo-lstm")
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        flown, failed = failures(args.region, args.sensor, args.field, args.agent, args.tasks, args.seed)
    except ValueError as exc:
        parser.error(str(exc))
    kinds = {k: sum(f.ended == k for f in failed) for k in ("left", "steps", "false")}
    falling = sum(f.falling_at_exit for f in failed)
    print(f"{args.agent}, {args.sensor}, {args.field}, {args.region}: {len(failed)} of {flown} tasks failed "
          f"(false successes counted as failures): left the area {kinds['left']} ({falling} with m still falling "
          f"at the exit), out of steps {kinds['steps']}, false success {kinds['false']}")
    print("| ended | steps | m start / lowest / end nT | lowest at step | km to target there / at the end |")
    print("|---|---|---|---|---|")
    for f in sorted(failed, key=lambda f: (f.ended, f.steps)):
        print(f"| {f.ended} | {f.steps} | {f.m_start:.0f} / {f.m_lowest:.0f} / {f.m_end:.0f} | {f.lowest_at} "
              f"| {f.km_at_lowest:.0f} / {f.km_at_end:.0f} |")


if __name__ == "__main__":
    main()
