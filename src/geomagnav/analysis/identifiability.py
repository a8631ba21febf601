"""Which targets a strapdown navigator can tell from elsewhere: the ghosts of the H/Z signature.

A strapdown magnetometer gives a map-free navigator two rotation-invariant numbers, H and Z; the
declination D, the third, it cannot sense without a heading reference (its dead-reckoned frame is
off from geographic by the declination difference between start and target, which moves with the
very position it is looking for). The env's arrival test reads X, Y and Z. Every point of the region
whose H and Z pass that test's own tolerance against the target's — eq. (6) on H and Z alone, the
same ζ and denominators (:class:`~geomagnav.envs.NavConfig`) — is a point where an H/Z navigator's
every reading says it has arrived: the task's **H/Z signature set**. Where that set reaches farther
than :data:`GHOST_KM` from the target, the task has a **ghost**: a place no map-free H/Z navigator can
tell from its target by the field, which it can only leave when the episode goes on without
success, not knowing where to look. On the 2 km grid, the region's box only (the navigable area).

``python -m geomagnav.analysis.identifiability [--set selection|held-out] [--field igrf14|wmmhr]
[--external none|quiet|storm] [--agents ppo-lstm,fit,mpsc] [--noises none,100]``: per region the
share of tasks with a ghost, and each navigator's SR on the tasks with and without one (strapdown; the
selection set's tasks, or the world protocol's held-out tasks, seed 0, as ``geomagnav reproduce --world``
flies them).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig, Task
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.field.grid import LATLON, VALUES
from geomagnav.field.world import world_regions
from geomagnav.paper.validation import VALIDATION_SEED, VALIDATION_TASKS, validation_regions
from geomagnav.paper.world import WORLD_SEED, WORLD_TASKS

#: A point of the signature set this far from the target (km) is a ghost: beyond the success test's
#: own reach (max(10 km, 5 %) of a 100–500 km task, docs/environment.md) and the grid's 2 km.
GHOST_KM = 25.0


def hz_signature_distance(h: np.ndarray, z: np.ndarray, target: np.ndarray, start: np.ndarray,
                          config: NavConfig) -> np.ndarray:
    """Eq. (6) on H and Z only: ‖((H_t − H) / D_H, (Z_t − Z) / D_Z)‖ for fields ``h``, ``z`` (any shape,
    nT) against ``target`` = (H_t, Z_t) with D_i = max(|target_i − start_i|, floor) (nT)."""
    d = np.maximum(np.abs(np.asarray(target, float) - np.asarray(start, float)), config.denominator_floor_nT)
    return np.hypot((target[0] - h) / d[0], (target[1] - z) / d[1])


@dataclass(frozen=True)
class Ghosts:
    """The H/Z signature set of each task of a list: the farthest point of it from the target (km; 0
    when only the target's own neighbourhood passes) and its area (km²)."""

    farthest_km: np.ndarray
    area_km2: np.ndarray

    @property
    def ghost(self) -> np.ndarray:
        """Tasks whose signature set reaches farther than :data:`GHOST_KM`."""
        return self.farthest_km > GHOST_KM


def ghosts(grid: FieldGrid, tasks: Sequence[Task], config: NavConfig) -> Ghosts:
    """The signature sets of ``tasks`` on ``grid``'s nodes inside its region (see the module docstring)."""
    nodes = grid.nodes
    x, y, z = (nodes[..., c] for c in range(VALUES.start, VALUES.stop))
    h = np.hypot(x, y)
    lat, lon = nodes[..., LATLON.start], nodes[..., LATLON.start + 1]
    inside = grid.region.contains(lat, lon)
    n_axis = grid.n0 + grid.h * np.arange(grid.shape[0])
    e_axis = grid.e0 + grid.h * np.arange(grid.shape[1])
    region = grid.region
    starts = np.column_stack(region.to_plane(*np.array([t.start for t in tasks]).T))
    targets = np.column_stack(region.to_plane(*np.array([t.target for t in tasks]).T))

    def hz(points: np.ndarray) -> np.ndarray:
        v = grid.values(points[:, 0], points[:, 1])
        return np.column_stack([np.hypot(v[:, 0], v[:, 1]), v[:, 2]])

    hz_start, hz_target = hz(starts), hz(targets)
    farthest, area = np.zeros(len(tasks)), np.zeros(len(tasks))
    for i in range(len(tasks)):
        passes = inside & (hz_signature_distance(h, z, hz_target[i], hz_start[i], config) < config.zeta)
        rows, cols = np.nonzero(passes)
        if rows.size:
            dist = np.hypot(n_axis[rows] - targets[i, 0], e_axis[cols] - targets[i, 1])
            farthest[i] = dist.max()
        area[i] = rows.size * grid.h ** 2
    return Ghosts(farthest, area)


def place_sets(which: str) -> tuple[list[tuple[str, object]], int, int]:
    """(regions, tasks per region, seed) of the selection set or the world protocol's held-out set."""
    if which == "selection":
        return list(validation_regions()), VALIDATION_TASKS, VALIDATION_SEED
    if which == "held-out":
        return list(world_regions("held_out")), WORLD_TASKS, WORLD_SEED
    raise ValueError(f"unknown task set {which!r}; choose selection or held-out")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="selection", choices=("selection", "held-out"))
    parser.add_argument("--field", default=GridSpec.field)
    parser.add_argument("--external", default="none", help="external variation the navigators fly under")
    parser.add_argument("--agents", default="ppo-lstm,fit,mpsc", help="comma-separated navigators ('' for none)")
    parser.add_argument("--noises", default="none,100", help="comma-separated noises")
    args = parser.parse_args(argv)
    agents = [a for a in args.agents.split(",") if a]
    regions, n_tasks, seed = place_sets(args.set)
    pooled: dict[tuple[str, str, bool], list[bool]] = {}
    all_ghost: list[bool] = []
    header = " | ".join(f"{a} {n}: SR clear / ghost %" for a in agents for n in args.noises.split(","))
    print(f"| region | tasks with a ghost % | median farthest km | {header} |")
    for name, region in regions:
        grid = FieldGrid.load(GridSpec(region=region, field=args.field))
        tasks = random_tasks(grid, n_tasks, seed=seed)
        base = NavConfig(grid=grid.spec, sensor="strapdown", external=args.external)
        g = ghosts(grid, tasks, base)
        all_ghost += g.ghost.tolist()
        cells = []
        for agent in agents:
            for noise in args.noises.split(","):
                nav = make_navigator(agent, None, seed=seed, sensor="strapdown", region=region)
                run = run_tasks(nav, tasks, base.replace(noise=noise), grid, seed=seed, progress=False)
                ok = np.array([e.success for e in run.episodes])
                for flag in (False, True):
                    pooled.setdefault((agent, noise, flag), []).extend(ok[g.ghost == flag].tolist())
                cells.append(f"{_pct(ok[~g.ghost])} / {_pct(ok[g.ghost])}")
        print(f"| {name} | {100 * g.ghost.mean():.0f} | {np.median(g.farthest_km):.0f} | {' | '.join(cells)} |",
              flush=True)
    cells = [f"{_pct(np.array(pooled[(a, n, False)]))} / {_pct(np.array(pooled[(a, n, True)]))}"
             for a in agents for n in args.noises.split(",")]
    print(f"| **pooled** | {100 * np.mean(all_ghost):.1f} | | {' | '.join(cells)} |")


def _pct(ok: np.ndarray) -> str:
    return f"{100 * ok.mean():.0f} ({ok.size})" if ok.size else "— (0)"


if __name__ == "__main__":
    main()
