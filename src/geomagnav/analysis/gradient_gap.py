"""What a map-free strapdown navigator lacks against its teacher: the gradient of H and Z.

A classical navigator on the ``strapdown-world`` estimator (no learning): it takes the gradient G of
(H, Z) in its own frame from the long fit (λ 0.99, :mod:`geomagnav.inputs.estimator`), the field at
its position from the short fit's mean (λ 0.93) carried there by G, and heads for the least-squares
target Δp = (GᵀG)⁻¹ Gᵀ (B_t − B̂), weaving ±20° every 4 steps at 3 km a step (the teacher's end game);
on a clean sensor (the short fit's RMS residual under 40 nT) the short fit alone. Before its fit exists
it flies an L-shaped probe. ``gradient="true"`` swaps the fitted G for the true one at the vehicle,
rotated into the own frame: privileged, so that the difference between the two runs is the worth of
knowing the gradient, everything else equal.

``python -m geomagnav.analysis.gradient_gap [--noises none,100]``: SR / SPL % of both on the selection
set (:mod:`geomagnav.paper.validation`).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, heading_to_action
from geomagnav.envs import NavConfig
from geomagnav.envs.core import NavCore
from geomagnav.envs.sensor import magnetic_frame
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.metrics import summarize
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.inputs import estimator as est
from geomagnav.inputs.kinds import INPUT_KINDS, InputState
from geomagnav.paper.validation import VALIDATION_SEED, VALIDATION_TASKS, validation_regions

KIND = INPUT_KINDS["strapdown-world"]
SHORT, LONG = 0, 1  # the estimator's fits
NOISY_RMS_NT = 40.0
WEAVE_RAD, WEAVE_PERIOD, STEP_KM, PROBE_LEGS = np.radians(20.0), 4, 3.0, 3


def solve2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a⁻¹ b for (N, 2, 2) ``a`` and (N, 2, k) ``b``; zero for rows whose ``a`` is not positive definite
    (a fit whose positions still lie on a line, or a gradient that vanishes)."""
    det = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    ok = (det > 1e-12 * np.maximum(a[:, 0, 0] * a[:, 1, 1], 1e-300)) & (a[:, 0, 0] > 0)
    inv = np.stack([np.stack([a[:, 1, 1], -a[:, 0, 1]], -1), np.stack([-a[:, 1, 0], a[:, 0, 0]], -1)], 1)
    inv = np.where(ok[:, None, None], inv / np.where(ok, det, 1.0)[:, None, None], 0.0)
    return np.einsum("kij,kjc->kic", inv, b)


def fit_gradient(state: np.ndarray, fit: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G (N, 3, 2), the weighted mean position (N, 2) and field (N, 3) of one fit's sums (G zero while the
    fit's positions lie on a line)."""
    o = est.S_FIT + fit * est.FIT_LEN
    s = state[:, o:o + est.FIT_LEN]
    s0 = np.maximum(s[:, 0], 1e-12)[:, None]
    mu = s[:, 2:4] / s0
    cpp = np.stack([s[:, 4:6], s[:, 5:7]], 1) / s0[:, :, None] - np.einsum("ki,kj->kij", mu, mu)
    mb = s[:, 7:10] / s0
    cpb = np.stack([s[:, 10:13], s[:, 13:16]], 1) / s0[:, :, None] - np.einsum("ki,kc->kic", mu, mb)
    return np.transpose(solve2(cpp, cpb), (0, 2, 1)), mu, state[:, est.S_BREF:est.S_BREF + 3] + mb


@dataclass
class GapState:
    inputs: InputState
    action: np.ndarray
    steps: np.ndarray
    start_heading: np.ndarray


class FitNavigator(Navigator):
    """Heads for the fitted target (module docstring); ``gradient="true"`` makes it privileged."""

    sensor = "strapdown"

    def __init__(self, gradient: str = "fit") -> None:
        self.gradient = gradient
        self.privileged = gradient == "true"
        self.name = "fit-navigator-oracle" if self.privileged else "fit-navigator"
        self.core: NavCore | None = None

    def bind(self, core: NavCore) -> None:
        super().bind(core)
        self.core = core

    def _true_gradient(self, own_heading: np.ndarray) -> np.ndarray:
        assert self.core is not None
        g, b = self.core.true_gradients(), self.core.true_field()
        h = np.hypot(b[:, 0], b[:, 1])
        g_h = (b[:, 0, None] * g[:, 0] + b[:, 1, None] * g[:, 1]) / h[:, None]
        g_mag = np.stack([g_h, np.zeros_like(g_h), g[:, 2]], axis=1)
        r = self.core.heading - own_heading  # own frame -> plane: a rotation by the heading offset
        rot = np.stack([np.stack([np.cos(r), -np.sin(r)], -1), np.stack([np.sin(r), np.cos(r)], -1)], 1)
        return np.einsum("kci,kij->kcj", g_mag, rot)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, GapState]:
        obs, starts = as_batch(observation, episode_start)
        n = len(obs)
        if not isinstance(state, GapState):
            state = GapState(KIND.start(n), np.zeros((n, 2)), np.zeros(n, int), np.zeros(n))
            starts[:] = True
        state.steps[starts] = 0
        x = KIND.step(state.inputs, obs, state.action, starts)
        s = state.inputs.estimator
        assert s is not None
        heading = s[:, est.S_HEADING]
        state.start_heading[starts] = heading[starts]
        noisy = x[:, 8 + 9] > NOISY_RMS_NT  # the short fit's RMS residual per component
        g_short, _, b_short = fit_gradient(s, SHORT)
        g_long, _, _ = fit_gradient(s, LONG)
        g = np.where(noisy[:, None, None], g_long, g_short)
        if self.privileged:
            g = self._true_gradient(heading)
        o = est.S_FIT + SHORT * est.FIT_LEN
        mean_pos = s[:, o + 2:o + 4] / np.maximum(s[:, o], 1e-12)[:, None]
        b_hat = b_short + np.einsum("kci,ki->kc", g, s[:, est.S_N:est.S_N + 2] - mean_pos)
        db = magnetic_frame(obs)[:, 3:] - b_hat
        dp = solve2(np.einsum("kci,kcj->kij", g, g), np.einsum("kci,kc->ki", g, db)[..., None])[..., 0]
        weave = np.where((state.steps // WEAVE_PERIOD) % 2 == 0, WEAVE_RAD, -WEAVE_RAD)
        turn = np.arctan2(dp[:, 1], dp[:, 0]) - heading + np.where(noisy, weave, 0.0)
        probe = state.start_heading + np.where((state.steps // PROBE_LEGS) % 2 == 0, 0.0, np.pi / 2) - heading
        ready = (s[:, est.S_STEPS] >= 2 * PROBE_LEGS) & (x[:, 8 + est.PER_FIT + 8] >= est.MIN_SPREAD_KM)
        turn = np.angle(np.exp(1j * np.where(ready, turn, probe)))
        action = heading_to_action(turn, np.full(n, STEP_KM))
        state.action = action.astype(np.float64)
        state.steps += 1
        return action, state


def selection_metrics(navigator: Navigator, noise: str) -> dict[str, float]:
    """Pooled SR, SPL and false-success rate of ``navigator`` on the selection set at ``noise``."""
    episodes = []
    for _, region in validation_regions():
        grid = FieldGrid.load(GridSpec(region=region))
        config = NavConfig(grid=grid.spec, sensor="strapdown").replace(noise=noise)
        tasks = random_tasks(grid, VALIDATION_TASKS, seed=VALIDATION_SEED)
        episodes += run_tasks(navigator, tasks, config, grid, seed=VALIDATION_SEED, progress=False).episodes
    return summarize(episodes)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noises", default="none,100", help="comma-separated noises (default none,100)")
    args = parser.parse_args(argv)
    for noise in args.noises.split(","):
        for gradient in ("fit", "true"):
            m = selection_metrics(FitNavigator(gradient), noise)
            print(f"gradient {gradient}, noise {noise}: SR {100 * m['sr']:.1f} % SPL {100 * m['spl']:.1f} % "
                  f"false {100 * m['false_success_rate']:.1f} % ({m['n_tasks']} tasks)")


if __name__ == "__main__":
    main()
