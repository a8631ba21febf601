"""What the noisy half of Table 2 needs to know: the filter of ``filter-oracle`` fed less truth.

``filter-oracle`` (:mod:`geomagnav.agents.classical.filter_oracle`) averages 100 nT measurements
into a target estimate with the true local gradient, position and heading. This experiment runs the
same filter on the same tasks with the gradient replaced by

- the **regional mean** gradient (one 3×2 constant: the mean of the true gradient over
  area-uniform points of the region, seed ``--prior-seed``) in the true heading, and
- that mean rotated by a per-episode **heading error** δ ~ N(0, σ_δ²): a navigator that knows the
  region's gradient but must find north from its own measurements,

and two map-free variants on the navigator's own dead reckoning and field fit (MPSC's long fit,
λ = 0.99, its probe and ±25° weave), which see no truth at all but, in the second, the regional mean:

- the **own fit's G** in the filter, and
- the regional mean **rotated by the navigator's own estimate of north**: the rotation that best
  maps its fit's rows onto the mean, accumulated over the episode with weights steps² / RMS².

It shows where the SPL of the map-free navigators goes. The weak direction of this region is
defined by X and Z (7.6 and 4.4 nT/km northward) not changing along it: a heading error δ mixes
|∇X|·sin δ ≈ 0.13 nT/km per degree into it, against 0.3–0.6 nT/km of the weak gradient itself.
The first three read the true position and a gradient taken from the field grid: an analysis, not
navigators. Usage::

    python -m geomagnav.experiments.weak_axis_check --tasks 300 --seed 1 --noise 100
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from geomagnav.agents.classical.filter_oracle import FilterOracle, FilterState, filter_step
from geomagnav.agents.classical.mpsc import MPSC
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid


def regional_mean_gradient(grid: FieldGrid, points: int = 2000, seed: int = 99) -> np.ndarray:
    """Mean ∂(X, Y, Z)/∂(n, e) (3, 2) nT/km over area-uniform points of the region."""
    starts = np.array([grid.region.to_plane(*t.start) for t in random_tasks(grid, points, seed)])
    return grid.gradients(starts[:, 0], starts[:, 1]).mean(axis=0)


def rotate_rows(g: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """The gradient (3, 2) as seen in frames rotated by ``angle`` (N,) rad: (N, 3, 2)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    gn, ge = g[:, 0], g[:, 1]
    return np.stack([c * gn + s * ge, -s * gn + c * ge], axis=-1)


class RegionalFilter(FilterOracle):
    """The filter with one regional gradient, rotated per episode by a heading error δ ~ N(0, σ_δ²).

    It keeps the filter of 2026-12-14 (tangent rule, λ 0.96): a constant gradient is wrong by the local
    gradient's departure from the mean, an error that grows with the distance to each old constraint
    (seed 1 at 100 nT, true heading: λ 0.96 62.0 % SPL, λ 0.98 52.8 %)."""

    def __init__(self, mean_gradient: np.ndarray, heading_error_deg: float = 0.0, seed: int = 0) -> None:
        super().__init__(forgetting=0.96, linearization="tangent")  # = trapezoid for a constant G
        self.mean_gradient, self.sigma_rad = mean_gradient, np.radians(heading_error_deg)
        self.rng = np.random.default_rng(seed)
        self.delta = np.zeros(0)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        if state is None:  # run_tasks starts every vehicle together, once
            self.delta = self.rng.normal(0.0, self.sigma_rad, len(observation))
        return super().predict(observation, state, episode_start, deterministic)

    def gradient(self, core: NavCore) -> np.ndarray:
        return rotate_rows(self.mean_gradient, self.delta)  # north off by δ: the rows turn by δ


class OwnFitFilter(MPSC):
    """The filter on the navigator's own frame: its fit's G, or ``prior`` turned by its own north."""

    def __init__(self, prior: np.ndarray | None = None, forgetting: float = 0.96, margin: float = 1.0,
                 step_km: float = 3.0, noise_threshold_nT: float = 10.0) -> None:
        super().__init__(step_km=step_km, noise_threshold_nT=noise_threshold_nT)
        self.prior, self.filter_forgetting, self.margin = prior, forgetting, margin

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        ms, fs, rot = state if isinstance(state, tuple) else (None, None, None)
        obs, ms = self._start(observation, ms, episode_start)
        n = len(obs)
        if fs is None:
            fs, rot = FilterState.empty(n), np.zeros((n, 2))
        fresh = ms.steps == 0  # rows MPSC has just reset
        fs.reset(fresh)
        rot[fresh] = 0.0
        self._record(ms, obs)
        g, _, ok, rms = self._fit(ms, np.arange(n), self.long_forgetting, self.window)
        if self.prior is None:
            g_use = g
        else:
            weight = ok * ms.steps.astype(float) ** 2 / np.maximum(rms, 1.0) ** 2
            rot[:, 0] += weight * (g[:, :, 0] * self.prior[:, 1] - g[:, :, 1] * self.prior[:, 0]).sum(axis=1)
            rot[:, 1] += weight * np.einsum("nci,ci->n", g, self.prior)
            g_use = rotate_rows(self.prior, np.arctan2(rot[:, 0], rot[:, 1]))
        lam = np.where(rms > self.noise_threshold_nT, self.filter_forgetting, 0.0)
        r_inv = np.repeat(1.0 / np.maximum(rms, 1.0)[:, None] ** 2, 3, axis=1)
        aim = filter_step(fs, g_use * ok[:, None, None], r_inv, lam, ms.pos, obs[:, 3:] - obs[:, :3],
                          self.margin, self.step_km, "tangent")
        probing = ~ok | (ms.steps < 2 * self.probe_legs) | ~aim.any(axis=1)
        heading = self._probe_or_weave(ms, probing, np.arctan2(aim[:, 1], aim[:, 0]))
        return self._steer(ms, heading, np.full(n, self.step_km)), (ms, fs, rot)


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
    variants: list[tuple[str, FilterOracle | OwnFitFilter]] = [("true local gradient, true heading", FilterOracle()),
                                                ("regional mean gradient, true heading", RegionalFilter(mean))]
    for deg in (float(x) for x in args.heading_errors.split(",")):
        variants.append((f"regional mean gradient, heading error σ = {deg:g}°", RegionalFilter(mean, deg, args.seed)))
    variants += [("map-free: its own fit's G", OwnFitFilter()),
                 ("map-free but the regional mean, turned by its own north", OwnFitFilter(mean))]
    print(f"filter of filter-oracle, {args.tasks} tasks of seed {args.seed}, noise {args.noise}; "
          f"regional mean gradient (nT/km, rows X, Y, Z; columns n, e): {np.round(mean, 2).tolist()}\n")
    print("| gradient the filter uses | SR % | SPL % | false successes % |\n|---|---|---|---|")
    for label, nav in variants:
        m = run_tasks(nav, tasks, config, grid, seed=args.seed, progress=False).metrics()
        print(f"| {label} | {100 * m['sr']:.1f} | {100 * m['spl']:.1f} | {100 * m['false_success_rate']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
