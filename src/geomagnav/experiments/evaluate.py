"""Run navigators on tasks through the batched core; the JSON of ``geomagnav evaluate``.

All tasks of a run step together: one ``predict`` call decides for every vehicle, and the
decision time per vehicle is that call's wall time divided by the batch size (measured around
``predict`` only). Finished vehicles are frozen by the core and their later actions ignored.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from geomagnav.agents.base import Navigator
from geomagnav.envs import NavConfig, NavCore, Task
from geomagnav.envs.task_streams import DRAW_BYTES_PER_STEP
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.metrics import Episode, summarize
from geomagnav.experiments.stats import Interval, mean_interval, wilson_interval
from geomagnav.field import FieldGrid


@dataclass
class Run:
    """The recorded episodes of one navigator on a task list."""

    agent: str
    tasks: list[Task]
    episodes: list[Episode]
    decision_times_s: list[float] = field(default_factory=list)

    def metrics(self) -> dict[str, float]:
        return summarize(self.episodes, self.decision_times_s)

    def intervals(self) -> tuple[Interval, Interval]:
        """95 % intervals of SR (Wilson) and SPL (normal, clipped to [0, 1]) over the run's tasks."""
        sr = wilson_interval(int(sum(e.success for e in self.episodes)), len(self.episodes))
        return sr, mean_interval(np.array([e.spl for e in self.episodes]), bounds=(0.0, 1.0))


#: Bytes a task takes per step at the least: its recorded trajectory, (n, e) float64 in the run's track
#: and again in its Episode, and its pre-drawn noise and drift (the JSON and the navigator's memory come
#: on top).
TRAJECTORY_BYTES_PER_STEP = 2 * 2 * 8 + DRAW_BYTES_PER_STEP


def check_batch_fits(k: int, max_steps: int | None = None) -> None:
    """MemoryError, with the sizes, when ``k`` tasks flown together cannot fit in this machine's memory."""
    steps = (max_steps or NavConfig().max_steps) + 1
    need = k * steps * TRAJECTORY_BYTES_PER_STEP
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not on this platform: nothing to compare with
        return
    if need > have:
        raise MemoryError(f"{k} tasks flown together cannot fit: their trajectories and draws alone take at least "
                          f"{need / 2**30:,.0f} GiB ({steps} points of {TRAJECTORY_BYTES_PER_STEP} bytes a task), "
                          f"and this machine has {have / 2**30:,.0f} GiB of memory")


def task_core(tasks: list[Task], config: NavConfig, grid: FieldGrid, seed: int,
              task_streams: bool = True) -> tuple[NavCore, np.ndarray]:
    """A core reset on ``tasks`` with env seed ``seed``, each task drawing from a stream of its own (its
    heading and noise the same in any task list, :mod:`geomagnav.envs.task_streams`; ``task_streams=False``:
    all from the env's one stream), and its first observations (N, obs_dim)."""
    core = NavCore(len(tasks), config, grid, autoreset=False, task_streams=task_streams)
    region = grid.region
    starts = np.column_stack(region.to_plane(*np.array([t.start for t in tasks]).T))
    targets = np.column_stack(region.to_plane(*np.array([t.target for t in tasks]).T))
    return core, core.reset(seed=seed, starts=starts, targets=targets)


def run_tasks(navigator: Navigator, tasks: list[Task], config: NavConfig, grid: FieldGrid, seed: int = 0,
              progress: bool = True, label: str | None = None) -> Run:
    """Navigate every task once; ``seed`` drives the env (initial headings, noise); ``label`` names the
    progress bar."""
    if config.turn_mode != "relative":
        raise ValueError("the navigators steer with relative turns (turn_mode='relative')")
    k = len(tasks)
    check_batch_fits(k, config.max_steps)
    core, obs = task_core(tasks, config, grid, seed)
    targets = core.target.copy()
    navigator.bind(core)
    positions, success = [core.pos.copy()], np.zeros(k, dtype=bool)
    ended_at = np.full(k, -1)
    state, episode_start, times = None, np.ones(k, dtype=bool), []
    bar = tqdm(total=k, desc=label or navigator.name, unit="task", file=sys.stderr, disable=not progress,
               leave=False)
    step = 0
    while core.active.any():
        t0 = time.perf_counter()
        actions, state = navigator.predict(obs, state, episode_start, deterministic=True)
        times.append((time.perf_counter() - t0) / k)
        episode_start[:] = False
        obs, _, terminated, truncated, info = core.step(actions)
        step += 1
        positions.append(core.pos.copy())
        done = terminated | truncated
        success |= info["success"]
        ended_at[done] = step
        bar.update(int(done.sum()))
    bar.close()
    track = np.stack(positions)  # (T+1, k, 2); frozen vehicles repeat their last point
    episodes = [Episode(track[: ended_at[i] + 1, i].copy(), targets[i].copy(), bool(success[i])) for i in range(k)]
    return Run(navigator.name, tasks, episodes, times)


RESULTS_SCHEMA_VERSION = 1
"""Version of the ``evaluate --json`` document (docs/extending.md lists its fields): raised when a field is
renamed, removed or changes its meaning; new fields keep it."""


def run_json(run: Run, grid: FieldGrid, config: NavConfig, model: str | None, seed: int | None) -> dict[str, Any]:
    """The ``evaluate --json`` document (trajectories in lat/lon), version :data:`RESULTS_SCHEMA_VERSION`."""
    m = run.metrics()
    episodes = []
    for task, ep in zip(run.tasks, run.episodes, strict=True):
        lat, lon = grid.region.to_latlon(ep.trajectory[:, 0], ep.trajectory[:, 1])
        episodes.append({
            "start": list(task.start), "target": list(task.target), "success": ep.success, "steps": ep.steps,
            "path_km": ep.path_km, "straight_km": ep.straight_km, "final_error_km": ep.final_error_km,
            "trajectory": np.round(np.column_stack([lat, lon]), 8).tolist(),
            **({"name": task.name} if task.name else {}),
        })
    keys = ("n_tasks", "sr", "spl", "false_success_rate", "smoothness_mse", "smoothness_mae", "heading_mse",
            "heading_mae", "final_error_km_median", "decision_time_s_median")
    return {"schema_version": RESULTS_SCHEMA_VERSION, "agent": run.agent, "model": model, "env": config.env_record(),
            "noise": config.noise.as_dict(),
            "seed": seed,
            **{key: _finite_or_none(m[key]) for key in keys}, "episodes": episodes}


def _finite_or_none(x: float) -> float | None:
    return None if isinstance(x, float) and not np.isfinite(x) else x


def measure_model(agent: str, card: Path, n_tasks: int, seed: int, grid: FieldGrid,
                  noises: tuple[str, ...] = ("none", "100")) -> dict[str, dict[str, float]]:
    """Metrics of a learned model (``agent`` ppo or ppo-lstm, its card) per noise level, on the
    ``n_tasks`` random tasks of ``seed`` with env seed ``seed``, with the model's own sensor:
    ``geomagnav evaluate --agent AGENT --model CARD --tasks N --seed S --noise NOISE [--sensor S]``."""
    from geomagnav.agents.loading import card_sensor, load_learned_navigator, read_card

    tasks = random_tasks(grid, n_tasks, seed=seed)
    config = NavConfig(grid=grid.spec, sensor=card_sensor(read_card(card, agent)))
    return {noise: run_tasks(load_learned_navigator(agent, card), tasks, config.replace(noise=noise), grid,
                             seed=seed, progress=False).metrics() for noise in noises}
