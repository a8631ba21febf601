"""Run and tumble, as a bacterium climbs a gradient: keep the heading while the reading nears the target's
signature, turn at random when it does not. A plug-in navigator: ``--agent run_and_tumble:make``."""

from __future__ import annotations

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, heading_to_action


class RunAndTumble(Navigator):
    name = "run-and-tumble"
    sensor = "ned"  # reads NED (X, Y, Z); heading-ref's observation extends it, strapdown's does not

    def __init__(self, seed: int = 0, step_km: float = 4.0) -> None:
        self.rng, self.step_km = np.random.default_rng(seed), step_km

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs, starts = as_batch(observation, episode_start)  # (N, 6) nT, (N,) bool
        miss = np.linalg.norm(obs[:, 3:] - obs[:, :3], axis=1)  # nT from the target's signature
        last = np.full(len(obs), np.inf) if state is None else np.where(starts, np.inf, state)
        tumble = miss >= last  # no nearer since the last step: a new random heading
        turn = np.where(tumble, self.rng.uniform(-np.pi, np.pi, len(obs)), 0.0)
        return heading_to_action(turn, np.full(len(obs), self.step_km)), miss  # state: this step's miss


def make(sensor: str = "ned", seed: int = 0, model: str | None = None) -> RunAndTumble:
    if model is not None:
        raise ValueError("run-and-tumble takes no model")
    return RunAndTumble(seed)
