"""What the noisy half of Table 2 needs to know: the filter of ``filter-oracle`` fed less truth.

``filter-oracle`` (:mod:`geomagnav.agents.classical.filter_oracle`) averages 100 nT measurements
into a target estimate with the true local gradient, position and heading. This experiment runs the
same filter on the same tasks with the gradient replaced by

- the **regional mean** gradient (one 3×2 constant: the mean of the true gradient over
  area-uniform points of the region, seed ``--prior-seed``) in the true heading, and
- that mean rotated by a per-episode **heading error** δ ~ N(0, σ_δ²): a navigator that knows the
  region's gradient but must find north from its own measurements,
- the regional mean or the true local gradient turned by the navigator's **own maximum-likelihood
  north** (:class:`OwnNorthFilter`: fitted to its track and measurements step by step, as a map-free
  navigator would have to), and

two map-free variants on the navigator's own dead reckoning and field fit (MPSC's long fit,
λ = 0.99, its probe and ±25° weave), which see no truth at all but, in the second, the regional mean:

- the **own fit's G** in the filter, and
- the regional mean **rotated by the navigator's own estimate of north**: the rotation that best
  maps its fit's rows onto the mean, accumulated over the episode with weights steps² / RMS².

It shows where the SPL of the map-free navigators goes. The weak direction of this region is
defined by X and Z (7.6 and 4.4 nT/km northward) not changing along it: a heading error δ mixes
|∇X|·sin δ ≈ 0.13 nT/km per degree into it, against 0.3–0.6 nT/km of the weak gradient itself.
All but the last two read the true position and a gradient taken from the field grid: an analysis,
not navigators. It also prints, for the filter with the true heading, the own-north filters and a
learned map-free navigator (``--student``), the progress toward the target per kilometre in bins of
the path flown so far: where the kilometres go. Usage::

    python -m analysis.weak_axis_check --tasks 300 --seed 1 --noise 100
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np

from geomagnav.agents.base import heading_to_action
from geomagnav.agents.classical.filter_oracle import (
    FilterOracle,
    FilterState,
    aim_short,
    filter_step,
    weave_offset,
)
from geomagnav.agents.classical.mpsc import MPSC
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.guidance import wrap_angles
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import Run, run_tasks
from geomagnav.field import FieldGrid


def regional_mean_gradient(grid: FieldGrid, points: int = 2000, seed: int = 99) -> np.ndarray:
    """Mean ∂(X, Y, Z)/∂(n, e) (3, 2) nT/km over area-uniform points of the region."""
    starts = np.array([grid.region.to_plane(*t.start) for t in random_tasks(grid, points, seed)])
    return grid.gradients(starts[:, 0], starts[:, 1]).mean(axis=0)


def rotate_rows(g: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """The gradient (3, 2) or per vehicle (N, 3, 2) as seen in frames rotated by ``angle`` (N,) rad:
    G R(δ), (N, 3, 2)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    gn, ge = g[..., 0], g[..., 1]
    return np.stack([c * gn + s * ge, -s * gn + c * ge], axis=-1)


class RegionalFilter(FilterOracle):
    """The filter with one regional gradient, rotated per episode by a heading error δ ~ N(0, σ_δ²).

    It keeps the tangent rule and λ 0.96: a constant gradient is wrong by the local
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


NORTH_GRID = np.radians(np.arange(-180.0, 180.0, 0.5))


@dataclass
class NorthState:
    """Forgotten sums of a vehicle's positions p_j and measurements m_j (N rows) and its north error."""

    w: np.ndarray  # (N,)
    p: np.ndarray  # (N, 2) km
    m: np.ndarray  # (N, 3) nT
    mp: np.ndarray  # (N, 3, 2) Σ m_j p_jᵀ
    pp: np.ndarray  # (N, 2, 2) Σ p_j p_jᵀ
    steps: np.ndarray  # (N,)
    delta: np.ndarray  # (N,) the estimate δ̂, rad

    @classmethod
    def empty(cls, n: int) -> NorthState:
        return cls(np.zeros(n), np.zeros((n, 2)), np.zeros((n, 3)), np.zeros((n, 3, 2)), np.zeros((n, 2, 2)),
                   np.zeros(n), np.zeros(n))


def estimate_north(ns: NorthState, prior: np.ndarray, pos: np.ndarray, meas: np.ndarray, lam: float) -> None:
    """Add a measurement and set ``ns.delta`` to the maximum-likelihood rotation δ of the frame: the δ on a
    0.5° grid for which m_j ≈ m̄ + G R(δ)(p_j − p̄) fits best, G the regional ``prior`` (3, 2)."""
    for a in (ns.w, ns.p, ns.m, ns.mp, ns.pp):
        a *= lam
    ns.w += 1.0
    ns.p += pos
    ns.m += meas
    ns.mp += meas[:, :, None] * pos[:, None, :]
    ns.pp += pos[:, :, None] * pos[:, None, :]
    ns.steps += 1
    c_mp = ns.mp - ns.m[:, :, None] * ns.p[:, None, :] / ns.w[:, None, None]  # Σ Δm Δpᵀ
    c_pp = ns.pp - ns.p[:, :, None] * ns.p[:, None, :] / ns.w[:, None, None]  # Σ Δp Δpᵀ
    g_rot = rotate_rows(prior, NORTH_GRID)  # (K, 3, 2)
    # Σ |Δm − G R Δp|² up to a constant: Σ |G R Δp|² − 2 Σ Δmᵀ G R Δp
    misfit = np.einsum("kci,kcj,nij->nk", g_rot, g_rot, c_pp) - 2.0 * np.einsum("kci,nci->nk", g_rot, c_mp)
    ns.delta = NORTH_GRID[np.argmin(misfit, axis=1)]


class OwnNorthFilter(FilterOracle):
    """The filter steered with the navigator's own estimate of north instead of the true one.

    The estimate is :func:`estimate_north` on the regional mean gradient — all a map-free navigator
    could know of the field up to a rotation of its dead-reckoning frame — after an L-shaped probe
    (``leg`` steps, a 90° turn, ``leg`` steps) that makes the track two-dimensional (a straight track
    leaves δ and its mirror image nearly alike: ∇X and ∇Z are parallel). Every step the filter is solved
    again over the stored constraints with the gradient turned by the error δ̂ of the moment (a navigator
    re-reads its whole track with its current north): the regional mean (tangent rule, λ 0.96) or the
    true local one (``local``: trapezoid rule, λ 0.98); it weaves at the end as ``filter-oracle`` does.
    An analysis: it keeps the track in memory.
    """

    def __init__(self, mean_gradient: np.ndarray, local: bool, leg: int = 3, north_forgetting: float = 0.995) -> None:
        super().__init__(forgetting=0.98 if local else 0.96)
        self.mean_gradient, self.local, self.leg, self.north_forgetting = mean_gradient, local, leg, north_forgetting
        self.errors: list[np.ndarray] = []  # |δ̂| per step of the whole batch, rad

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        core = self.bound_core()  # run_tasks starts every vehicle together, once: state is made once
        obs = np.atleast_2d(np.asarray(observation, np.float64))
        n = len(obs)
        ns, track = state if isinstance(state, tuple) else (NorthState.empty(n), [])
        estimate_north(ns, self.mean_gradient, core.pos, obs[:, :3], self.north_forgetting)
        self.errors.append(np.abs(ns.delta).copy())
        g_here = core.true_gradients() if self.local else None
        track.append((core.pos.copy(), g_here, obs[:, 3:] - obs[:, :3]))
        _, r_inv = self.noise_weights(core)
        info, vec = np.zeros((n, 2, 2)), np.zeros((n, 2))
        for age, (p_j, g_j, db_j) in enumerate(reversed(track)):
            g_bar = 0.5 * (g_j + g_here) if self.local else self.mean_gradient
            g_b = rotate_rows(g_bar, ns.delta)
            g_w = g_b * (self.forgetting ** age * r_inv)[:, :, None]
            info += np.einsum("nci,ncj->nij", g_w, g_b)
            vec += np.einsum("nci,nc->ni", g_w, np.einsum("nci,ni->nc", g_b, p_j) + db_j)
        cov = np.linalg.inv(info)
        d = np.einsum("nij,nj->ni", cov, vec) - core.pos
        aim = aim_short(d, cov, self.margin, self.step_km)
        weave = weave_offset(d, cov, ns.steps, self.weave_rad, self.weave_period, self.weave_within_sigma)
        turn = wrap_angles(np.arctan2(aim[:, 1], aim[:, 0]) + weave - core.heading)
        turn = np.where(ns.steps <= 2 * self.leg, np.where(ns.steps == self.leg, 0.5 * np.pi, 0.0), turn)
        return heading_to_action(turn, np.full(n, self.step_km)), (ns, track)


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


PROFILE_KM = (0, 15, 30, 60, 100, 150)


def progress_per_km(run: Run, bins_km: tuple[float, ...] = PROFILE_KM, near_km: float = 20.0) -> list[float]:
    """Mean drop of the true distance to the target per kilometre flown, in bins of the path flown so
    far (1 = straight at it), over the episodes still farther than ``near_km`` at the bin's end."""
    drops: list[list[float]] = [[] for _ in bins_km[1:]]
    for ep in run.episodes:
        dist, flown = ep.distance_km, ep.flown_km
        for k, (lo, hi) in enumerate(pairwise(bins_km)):
            i0, i1 = np.searchsorted(flown, [lo, hi])
            if i1 < len(dist) and dist[i1] > near_km:
                drops[k].append((dist[i0] - dist[i1]) / (flown[i1] - flown[i0]))
    return [float(np.mean(d)) if d else float("nan") for d in drops]


def end_game_share(run: Run, near_km: float = 20.0) -> float:
    """Of the kilometres the successful episodes fly beyond the straight distance, the share flown after
    first coming within ``near_km`` of the target (less the ``near_km`` a straight end would take)."""
    extra = end = 0.0
    for ep in run.episodes:
        if not ep.success:
            continue
        dist, flown = ep.distance_km, ep.flown_km
        first = int(np.argmax(dist < near_km)) if (dist < near_km).any() else len(dist) - 1
        extra += max(ep.path_km - ep.straight_km, 0.0)
        end += max(flown[-1] - flown[first] - dist[first], 0.0)
    return end / extra if extra > 0 else float("nan")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", type=int, default=300)
    p.add_argument("--seed", type=int, default=1, help="task set and env seed (default 1, not Table 2's)")
    p.add_argument("--noise", default="100")
    p.add_argument("--prior-seed", type=int, default=99, help="seed of the points the regional mean is taken over")
    p.add_argument("--heading-errors", default="1,2,4,8", help="σ_δ values, degrees")
    p.add_argument("--student", default="ppo-lstm-dagger-noise",
                   help="a ppo-lstm model whose progress per km is printed beside the filters' (default: the "
                        "DAgger student shipped as the default's noisy member)")
    args = p.parse_args(argv)
    config = NavConfig(noise=parse_noise(args.noise))
    grid = FieldGrid.load(config.grid)
    tasks = random_tasks(grid, args.tasks, args.seed)
    mean = regional_mean_gradient(grid, seed=args.prior_seed)
    variants: list[tuple[str, FilterOracle | OwnFitFilter]] = [("true local gradient, true heading", FilterOracle()),
                                                ("regional mean gradient, true heading", RegionalFilter(mean))]
    for deg in (float(x) for x in args.heading_errors.split(",")):
        variants.append((f"regional mean gradient, heading error σ = {deg:g}°", RegionalFilter(mean, deg, args.seed)))
    variants += [("regional mean gradient, its own maximum-likelihood north", OwnNorthFilter(mean, local=False)),
                 ("true local gradient, its own maximum-likelihood north", OwnNorthFilter(mean, local=True)),
                 ("map-free: its own fit's G", OwnFitFilter()),
                 ("map-free but the regional mean, turned by its own north", OwnFitFilter(mean))]
    print(f"filter of filter-oracle, {args.tasks} tasks of seed {args.seed}, noise {args.noise}; "
          f"regional mean gradient (nT/km, rows X, Y, Z; columns n, e): {np.round(mean, 2).tolist()}\n")
    print("| gradient the filter uses | SR % | SPL % | false successes % |\n|---|---|---|---|")
    north_errors, profiles = [], []
    for label, nav in variants:
        run = run_tasks(nav, tasks, config, grid, seed=args.seed, progress=False)
        m = run.metrics()
        print(f"| {label} | {100 * m['sr']:.1f} | {100 * m['spl']:.1f} | {100 * m['false_success_rate']:.1f} |")
        if isinstance(nav, OwnNorthFilter):
            north_errors.append((label, [np.degrees(np.median(nav.errors[k - 1])) for k in (10, 30, 100)]))
        if isinstance(nav, OwnNorthFilter) or label.startswith("true local gradient, true heading"):
            profiles.append((label, progress_per_km(run), end_game_share(run)))
    student = run_tasks(load_learned_navigator("ppo-lstm", args.student), tasks, config, grid, seed=args.seed,
                        progress=False)
    m = student.metrics()
    profiles.append((f"`{args.student}` (map-free; SR / SPL {100 * m['sr']:.1f} / {100 * m['spl']:.1f} %)",
                     progress_per_km(student), end_game_share(student)))
    for label, (e10, e30, e100) in north_errors:
        print(f"\n{label}: median |north error| {e10:.1f}° / {e30:.1f}° / {e100:.1f}° after 10 / 30 / 100 steps")
    bins = [f"{lo:g}–{hi:g} km" for lo, hi in pairwise(PROFILE_KM)]
    print("\nprogress toward the target per km flown, by path flown so far (episodes still > 20 km away)\n")
    print(f"| navigator | {' | '.join(bins)} | extra km flown within 20 km |\n|---|{'---|' * (len(bins) + 1)}")
    for label, prof, share in profiles:
        print(f"| {label} | {' | '.join(f'{x:.2f}' for x in prof)} | {100 * share:.0f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
