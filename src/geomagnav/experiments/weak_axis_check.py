"""What the noisy half of Table 2 needs to know: the filter of ``filter-oracle`` fed less truth.

``filter-oracle`` (:mod:`geomagnav.agents.classical.filter_oracle`) averages 100 nT measurements
into a target estimate with the true local gradient, position and heading. This experiment runs the
same filter on the same tasks with the gradient replaced by

- the **regional mean** gradient (one 3×2 constant: the mean of the true gradient over
  area-uniform points of the region, seed ``--prior-seed``) in the true heading, and
- that mean rotated by a per-episode **heading error** δ ~ N(0, σ_δ²): a navigator that knows the
  region's gradient but must find north from its own measurements.

It shows where the SPL of the map-free navigators goes. The weak direction of this region is
defined by X and Z (7.6 and 4.4 nT/km northward) not changing along it: a heading error δ mixes
|∇X|·sin δ ≈ 0.13 nT/km per degree into it, against 0.3–0.6 nT/km of the weak gradient itself.
Privileged throughout (true position, a gradient taken from the field grid): an analysis, not a
navigator. Usage::

    python -m geomagnav.experiments.weak_axis_check --tasks 300 --seed 1 --noise 100
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from geomagnav.agents.classical.filter_oracle import FilterOracle
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid


def regional_mean_gradient(grid: FieldGrid, points: int = 2000, seed: int = 99) -> np.ndarray:
    """Mean ∂(X, Y, Z)/∂(n, e) (3, 2) nT/km over area-uniform points of the region."""
    starts = np.array([grid.region.to_plane(*t.start) for t in random_tasks(grid, points, seed)])
    return grid.gradients(starts[:, 0], starts[:, 1]).mean(axis=0)


class RegionalFilter(FilterOracle):
    """The filter with one regional gradient, rotated per episode by a heading error δ ~ N(0, σ_δ²)."""

    def __init__(self, mean_gradient: np.ndarray, heading_error_deg: float = 0.0, seed: int = 0) -> None:
        super().__init__()
        self.mean_gradient, self.sigma_rad = mean_gradient, np.radians(heading_error_deg)
        self.rng = np.random.default_rng(seed)
        self.delta = np.zeros(0)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        if state is None:  # run_tasks starts every vehicle together, once
            self.delta = self.rng.normal(0.0, self.sigma_rad, len(observation))
        return super().predict(observation, state, episode_start, deterministic)

    def gradient(self, core: NavCore) -> np.ndarray:
        # A vehicle whose north is off by δ sees the field's rows rotated by δ.
        c, s = np.cos(self.delta), np.sin(self.delta)
        gn, ge = self.mean_gradient[:, 0], self.mean_gradient[:, 1]
        return np.stack([c[:, None] * gn + s[:, None] * ge, -s[:, None] * gn + c[:, None] * ge], axis=-1)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", type=int, default=300)
    p.add_argument("--seed", type=int, default=1, help="task set and env seed (default 1, not Table 2's)")
    p.add_argument("--noise", default="100")
    p.add_argument("--prior-seed", type=int, default=99, help="seed of the points the regional mean is taken over")
    p.add_argument("--heading-errors", default="1,2,4,8", help="σ_δ values, degrees")
    args = p.parse_args(argv)
    config = NavConfig(noise=parse_noise(args.noise))
    grid = FieldGrid.load(config.grid)
    tasks = random_tasks(grid, args.tasks, args.seed)
    mean = regional_mean_gradient(grid, seed=args.prior_seed)
    variants: list[tuple[str, FilterOracle]] = [("true local gradient, true heading", FilterOracle()),
                                                ("regional mean gradient, true heading", RegionalFilter(mean))]
    for deg in (float(x) for x in args.heading_errors.split(",")):
        variants.append((f"regional mean gradient, heading error σ = {deg:g}°", RegionalFilter(mean, deg, args.seed)))
    print(f"filter of filter-oracle, {args.tasks} tasks of seed {args.seed}, noise {args.noise}; "
          f"regional mean gradient (nT/km, rows X, Y, Z; columns n, e): {np.round(mean, 2).tolist()}\n")
    print("| gradient the filter uses | SR % | SPL % | false successes % |\n|---|---|---|---|")
    for label, nav in variants:
        m = run_tasks(nav, tasks, config, grid, seed=args.seed, progress=False).metrics()
        print(f"| {label} | {100 * m['sr']:.1f} | {100 * m['spl']:.1f} | {100 * m['false_success_rate']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
