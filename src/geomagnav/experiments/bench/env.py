"""Benchmarks of the environment: the single Gymnasium env, the batched core (per sensor, and the world's
regions in one core), evaluation's core (fixed tasks, a stream per task, 100 nT) and Gymnasium's
SyncVectorEnv of the single env."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from geomagnav.experiments.bench.timing import median_time
from geomagnav.field import FieldGrid

if TYPE_CHECKING:  # the env loads where a benchmark runs, not where the suites are listed
    from geomagnav.envs import NavCore


def bench_env(num_envs: int = 1024, steps: int = 300, single_steps: int = 30_000, seed: int = 0) -> dict[str, Any]:
    """Single Gymnasium env, the batched core, and Gymnasium's SyncVectorEnv of the single env."""
    from geomagnav.envs import NavConfig, NavCore
    from geomagnav.experiments.recipe import world_config

    grid = FieldGrid.load()
    rng = np.random.default_rng(seed)
    single_s = _single_env_seconds(grid, rng.uniform(-0.3, 0.3, (single_steps, 2)).astype(np.float32), seed)
    batch_actions = rng.uniform(-0.3, 0.3, (steps, num_envs, 2))
    core_s = _core_seconds(NavCore(num_envs, NavConfig(grid=grid.spec), grid=grid), batch_actions, seed)
    # the sensors side by side: a heading reference adds its drift draw and a rotation to strapdown's step
    strapdown_s = _core_seconds(NavCore(num_envs, NavConfig(grid=grid.spec, sensor="strapdown"), grid=grid),
                                batch_actions, seed)
    heading = NavConfig(grid=grid.spec, sensor="heading-ref", heading_error_deg=0.3)
    heading_s = _core_seconds(NavCore(num_envs, heading, grid=grid), batch_actions, seed)
    # the world's training regions in one core: every vehicle on its own region's grid, one kernel call
    world = NavCore(num_envs, world_config(NavConfig()))
    world_s = _core_seconds(world, batch_actions, seed)
    # evaluation's core draws every task's noise at its reset, and then nothing a step
    reset_s, evaluation_s = _evaluation_seconds(grid, batch_actions, seed)
    _, shared_s = _evaluation_seconds(grid, batch_actions, seed, task_streams=False)
    sync_steps = max(10, steps // 10)
    sync_s = _sync_vector_env_seconds(grid, num_envs, batch_actions[:sync_steps], seed)
    core_rate = num_envs * steps / core_s
    sync_rate = num_envs * sync_steps / sync_s
    return {
        "single_env_steps_per_s": single_steps / single_s,
        "batched_core_vehicle_steps_per_s": core_rate,
        "world_core_vehicle_steps_per_s": num_envs * steps / world_s,
        "world_core_regions": len(world.grids),
        "strapdown_core_vehicle_steps_per_s": num_envs * steps / strapdown_s,
        "heading_ref_core_vehicle_steps_per_s": num_envs * steps / heading_s,
        "heading_ref_vs_strapdown_step_cost": heading_s / strapdown_s,
        "evaluation_reset_us_per_task": reset_s / num_envs * 1e6,
        "evaluation_core_vehicle_steps_per_s": num_envs * steps / evaluation_s,
        "evaluation_task_streams_vs_shared_stream_cost": evaluation_s / shared_s,
        "sync_vector_env_vehicle_steps_per_s": sync_rate,
        "num_envs": num_envs,
        "speedup_core_vs_sync_vector_env": core_rate / sync_rate,
        "targets": {"single_env_steps_per_s": 50_000, "batched_core_vehicle_steps_per_s": 2_000_000,
                    "world_core_vehicle_steps_per_s": 1_000_000, "heading_ref_vs_strapdown_step_cost": 1.10},
    }


def _single_env_seconds(grid: FieldGrid, actions: np.ndarray, seed: int) -> float:
    """Median time of ``GeoMagNav-v0`` stepping through ``actions`` (T, 2), reset whenever an episode ends."""
    import gymnasium as gym

    import geomagnav  # noqa: F401 - registers GeoMagNav-v0

    env = gym.make("GeoMagNav-v0", grid=grid)
    env.reset(seed=seed)

    def run_single() -> None:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return median_time(run_single, repeats=3)


def _core_seconds(core: NavCore, actions: np.ndarray, seed: int) -> float:
    """Median time of the batched ``core``, reset by ``seed``, stepping through ``actions`` (T, N, 2)."""
    core.reset(seed=seed)

    def run_core() -> None:
        for a in actions:
            core.step(a)

    return median_time(run_core, repeats=3)


def _evaluation_seconds(grid: FieldGrid, actions: np.ndarray, seed: int,
                        task_streams: bool = True) -> tuple[float, float]:
    """Median times of evaluation's core at 100 nT (``task_streams``: each task's heading and noise drawn from
    its own stream at the reset; else every draw from the env's one stream, a step at a time) on N random
    tasks: its reset, and its reset and steps through ``actions`` (T, N, 2)."""
    from geomagnav.envs import NavConfig, NavCore, parse_noise

    n = actions.shape[1]
    config = NavConfig(grid=grid.spec, noise=parse_noise(100.0))
    tasks = NavCore(n, config, grid=grid)
    tasks.reset(seed=seed)
    starts, targets = tasks.pos.copy(), tasks.target.copy()
    core = NavCore(n, config, grid=grid, autoreset=False, task_streams=task_streams)

    def reset() -> None:
        core.reset(seed=seed, starts=starts, targets=targets)

    def run() -> None:
        reset()
        for a in actions:
            core.step(a)

    return median_time(reset, repeats=3), median_time(run, repeats=3)


def _sync_vector_env_seconds(grid: FieldGrid, num_envs: int, actions: np.ndarray, seed: int) -> float:
    """Median time of Gymnasium's SyncVectorEnv of ``num_envs`` single envs stepping through ``actions``."""
    import gymnasium as gym

    from geomagnav.envs.gym_env import GeoMagNavEnv

    sync = gym.vector.SyncVectorEnv([lambda: GeoMagNavEnv(grid=grid) for _ in range(num_envs)])
    sync.reset(seed=seed)

    def run_sync() -> None:
        for a in actions:
            sync.step(a.astype(np.float32))

    return median_time(run_sync, repeats=3)
