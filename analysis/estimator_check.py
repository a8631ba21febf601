"""How good is the navigator's own field estimate along real episodes? (truth used for scoring only)

``python -m analysis.estimator_check [--model M] [--tasks 300] [--seed 1] [--noise 100]``
flies a learned navigator on random tasks, replays its observations and actions through the
estimator (:mod:`geomagnav.inputs.estimator`, with its uncertainty features) and scores, against
the env's truth, by true distance to the target: the error of B̂ (the long fit's field at the
vehicle), the bearing error of the MPSC displacement Δp* of both fits and of the unweighted
estimate Δp_u, and whether the long fit's error ellipse is as large as its actual errors; and where
the path goes (approach to within 20 km of the target against the end game). Prints Markdown tables.
Nothing here feeds back into any navigator.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.guidance import wrap_angles
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid
from geomagnav.inputs.estimator import (
    N_EST_FEATURES,
    PER_FIT,
    PER_FIT_UNCERTAINTY,
    empty_state,
    estimator_step,
    fit_summary,
)

DISTANCE_BINS_KM = ((0, 20), (20, 50), (50, 150), (150, 1000))


class _Recorder(Navigator):
    """Passes decisions through to a navigator and records, at each, what it saw and did and the truth
    of the bound core (for scoring here only; the navigator itself never sees the truth)."""

    def __init__(self, navigator: Navigator) -> None:
        self.navigator, self.name = navigator, navigator.name
        self.rec: dict[str, list[np.ndarray]] = {"obs": [], "action": [], "pos": [], "heading": [], "active": []}
        self.core: NavCore | None = None

    def bind(self, core: NavCore) -> None:
        self.core = core
        self.navigator.bind(core)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        action, state = self.navigator.predict(observation, state, episode_start, deterministic)
        assert self.core is not None
        for key, value in (("obs", observation), ("action", action), ("pos", self.core.pos),
                           ("heading", self.core.heading), ("active", self.core.active)):
            self.rec[key].append(np.array(value, dtype=float if key != "active" else bool))
        return action, state


def fly(model: str | None, n_tasks: int, seed: int, noise: str, grid: FieldGrid) -> dict[str, np.ndarray]:
    """Observations, actions and the truth (position, heading, target) of every step, (T, N, ...)."""
    tasks = random_tasks(grid, n_tasks, seed=seed)
    recorder = _Recorder(load_learned_navigator("ppo-lstm", model))
    run = run_tasks(recorder, tasks, NavConfig().replace(noise=noise), grid, seed=seed, progress=False)
    return {**{k: np.stack(v) for k, v in recorder.rec.items()},
            "target": np.stack([ep.target for ep in run.episodes])}


def score(run: dict[str, np.ndarray], grid: FieldGrid) -> dict[str, Any]:
    """Per step: true distance, B̂ error (long fit), bearing errors, ellipse σ and error along it."""
    steps, n = run["active"].shape
    state, previous = empty_state(n), np.zeros((n, 2))
    cols: dict[str, list[np.ndarray]] = {k: [] for k in (
        "dist", "valid", "b_err", "bearing_fit1", "bearing_fit2", "bearing_unweighted", "sigma_major", "err_major")}
    for t in range(steps):
        f = estimator_step(state, run["obs"][t], previous, np.full(n, t == 0), uncertainty=True)
        previous = run["action"][t]
        to_target = run["target"] - run["pos"][t]
        true_rel = np.arctan2(to_target[:, 1], to_target[:, 0]) - run["heading"][t]  # relative to the heading
        dist = np.hypot(*to_target.T)
        b_hat = fit_summary(state, 1)[1]  # NaN where the fit is still singular this early
        u = N_EST_FEATURES + PER_FIT_UNCERTAINTY  # the long fit's uncertainty block
        est_rel = np.arctan2(f[:, u + 1], f[:, u])
        est = np.expm1(f[:, u + 2])[:, None] * np.column_stack([np.cos(est_rel), np.sin(est_rel)])
        true = dist[:, None] * np.column_stack([np.cos(true_rel), np.sin(true_rel)])
        axis = 0.5 * np.arctan2(f[:, u + 6], f[:, u + 5])
        cols["dist"].append(dist)
        cols["valid"].append(run["active"][t] & (f[:, u] ** 2 + f[:, u + 1] ** 2 > 0) & np.isfinite(b_hat).all(1))
        cols["b_err"].append(b_hat - grid.values(run["pos"][t, :, 0], run["pos"][t, :, 1]))
        for name, o in (("bearing_fit1", 3), ("bearing_fit2", PER_FIT + 3)):
            cols[name].append(np.abs(wrap_angles(np.arctan2(f[:, o + 1], f[:, o]) - true_rel)))
        cols["bearing_unweighted"].append(np.abs(wrap_angles(est_rel - true_rel)))
        cols["sigma_major"].append(np.expm1(f[:, u + 3]))
        cols["err_major"].append(np.abs(((est - true) * np.column_stack([np.cos(axis), np.sin(axis)])).sum(1)))
    return {k: np.concatenate(v) for k, v in cols.items()}


def tables(s: dict[str, Any]) -> str:
    lines = ["| true distance to target | steps | B̂ error RMS X, Y, Z (nT) | bearing error median / p75: "
             "Δp* short fit | Δp* long fit | Δp_u long fit |", "|---|---|---|---|---|---|"]
    for lo, hi in DISTANCE_BINS_KM:
        m = s["valid"] & (s["dist"] >= lo) & (s["dist"] < hi)
        rms = np.sqrt(np.mean(s["b_err"][m] ** 2, axis=0))
        cells = [f"{np.degrees(np.median(s[k][m])):.0f}° / {np.degrees(np.percentile(s[k][m], 75)):.0f}°"
                 for k in ("bearing_fit1", "bearing_fit2", "bearing_unweighted")]
        lines.append(f"| {lo}–{hi} km | {m.sum()} | {', '.join(f'{x:.0f}' for x in rms)} | " + " | ".join(cells) + " |")
    lines += ["", "| long fit's σ along its major axis (quartile) | median σ (km) | median actual error along "
              "that axis (km) |", "|---|---|---|"]
    v = s["valid"]
    edges = np.quantile(s["sigma_major"][v], [0, 0.25, 0.5, 0.75, 1.0])
    for i in range(4):
        m = v & (s["sigma_major"] >= edges[i]) & (s["sigma_major"] <= edges[i + 1])
        lines.append(f"| {i + 1} | {np.median(s['sigma_major'][m]):.1f} | {np.median(s['err_major'][m]):.1f} |")
    return "\n".join(lines)


def path_summary(run: dict[str, np.ndarray], near_km: float = 20.0) -> str:
    """Medians over the episodes that came within ``near_km`` of the target: the path flown to get there
    against the straight distance less ``near_km``, and the steps spent after it."""
    pos, active = run["pos"], run["active"]
    dist = np.hypot(*(run["target"][None] - pos).transpose(2, 0, 1))  # (T, N)
    seg = np.r_[np.zeros((1, pos.shape[1])), np.hypot(*np.diff(pos, axis=0).transpose(2, 0, 1))]
    flown = np.cumsum(np.where(active, seg, 0.0), axis=0)
    ratios, after, total = [], [], []
    for k in range(pos.shape[1]):
        near = np.flatnonzero(active[:, k] & (dist[:, k] < near_km))
        if len(near) and dist[0, k] > near_km:
            ratios.append(flown[near[0], k] / (dist[0, k] - near_km))
            after.append(int(active[:, k].sum()) - near[0])
            total.append(flown[active[:, k], k][-1] / dist[0, k])
    return (f"{len(ratios)} of {pos.shape[1]} episodes came within {near_km:g} km: median approach "
            f"{np.median(ratios):.2f}× the straight distance to that circle, then {np.median(after):.0f} steps "
            f"(median) until the episode ended; whole path {np.median(total):.2f}× the straight distance")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="a ppo-lstm model card or shipped name (default: the default ppo-lstm)")
    parser.add_argument("--tasks", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--noise", default="100")
    args = parser.parse_args()
    grid = FieldGrid.load()
    run = fly(args.model, args.tasks, args.seed, args.noise, grid)
    print(tables(score(run, grid)))
    print()
    print(path_summary(run))


if __name__ == "__main__":
    main()
