"""Benchmarks of a decision: the latency of one vehicle's step through our NumPy and torch actors,
sb3-contrib's ``predict``, and the shipped navigators whole (their features included)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from geomagnav.field import FieldGrid

SHIPPED_ROWS: dict[str, dict[str, Any]] = {
    "shipped_navigator": {},
    "shipped_strapdown_navigator": {"sensor": "strapdown"},
    "shipped_heading_ref_navigator": {"sensor": "heading-ref"},
    "shipped_heading_ref_split_navigator": {"sensor": "heading-ref", "heading_error_deg": 0.1},
    "shipped_world_navigator": {"model": "ppo-lstm-world"},
    "shipped_world_default_navigator": {"region": "Amazon"},
    "shipped_strapdown_world_default_navigator": {"region": "Amazon", "sensor": "strapdown"},
    "shipped_heading_ref_world_navigator": {"model": "ppo-lstm-heading-ref-world", "sensor": "heading-ref"},
    "shipped_heading_ref_world_split_navigator": {"region": "Amazon", "sensor": "heading-ref",
                                                  "heading_error_deg": 0.03},
    "calibrated_strapdown_navigator": {"sensor": "strapdown", "agent": "ppo-lstm+hard-iron"},
    "searching_navigator": {"agent": "ppo-lstm+search"},
}
"""The whole decisions measured (:func:`shipped_decision_s`'s arguments), by the name of their row."""

TARGETS_US: dict[str, float] = {"numpy_actor_median_us": 50.0, "shipped_navigator_median_us": 30.0,
                                "shipped_strapdown_navigator_median_us": 30.0,
                                "shipped_heading_ref_navigator_median_us": 30.0,
                                "shipped_world_navigator_median_us": 30.0,
                                "shipped_heading_ref_world_navigator_median_us": 30.0,
                                "shipped_heading_ref_world_split_navigator_median_us": 30.0,
                                "calibrated_strapdown_navigator_median_us": 30.0,
                                "searching_navigator_median_us": 50.0,
                                "shipped_world_default_navigator_median_us": 50.0,
                                "shipped_strapdown_world_default_navigator_median_us": 50.0}
"""The rows' targets (µs): a searching navigator's decision is allowed more than a plain one's."""

BATCH = 300
"""Vehicles of the batched actor rows: Table 2's task set, which ``evaluate`` steps at once."""


def bench_decision(calls: int = 3000, seed: int = 0) -> dict[str, Any]:
    """Single-vehicle decision latency: our NumPy actor, our torch actor, sb3-contrib's ``predict``; and the
    cost a vehicle of one step of the first two for a batch of :data:`BATCH` (ours row by row, so that a
    vehicle's action does not depend on its batch; torch's through its BLAS).

    The same architecture (LSTM 64, MLP [64, 64], 14 inputs); latency does not depend on the weights.
    Also the whole decision of the shipped default ``ppo-lstm`` navigator (its features included), of the
    world ones (``ppo-lstm-world`` and ``ppo-lstm-heading-ref-world``, flown here in the paper's region;
    ``ppo-lstm-strapdown``), of the NED and strapdown defaults of a held-out region (those cards with their
    search: :data:`~geomagnav.agents.loading.SEARCHING_DEFAULTS`), of
    ``--agent ppo-lstm --sensor heading-ref`` at a stated error of 0 (its own pair) and 0.1° (both pairs,
    chosen per vehicle: :mod:`geomagnav.agents.referenced`) and, as a held-out region's default, at 0.03° (the world
    pair and the strapdown pair, per vehicle), of the
    strapdown one calibrating its hard iron in flight (``ppo-lstm+hard-iron``) and of the default watching for
    being stuck (``ppo-lstm+search``: :mod:`geomagnav.agents.search`).
    """
    import torch
    from sb3_contrib import RecurrentPPO

    from geomagnav.agents.fast_policy import NumpyLSTMActor
    from geomagnav.agents.ppo_lstm import PPOLSTMAgent, PPOLSTMConfig, RecurrentActorCritic, RunningMeanStd
    from geomagnav.envs import NavCore
    from geomagnav.envs.vec_env import NavVecEnv
    from geomagnav.inputs.env import InputEnv
    from geomagnav.inputs.features import N_FEATURES

    torch.set_num_threads(1)
    cfg = PPOLSTMConfig()
    torch_agent = PPOLSTMAgent(RecurrentActorCritic(N_FEATURES, 2, cfg), RunningMeanStd((N_FEATURES,)), cfg)
    fast = NumpyLSTMActor(torch_agent)
    venv = NavVecEnv(1, batched=InputEnv(NavCore(1, grid=FieldGrid.load()), "navigator-features"))
    sb3 = RecurrentPPO("MlpLstmPolicy", venv, seed=seed, n_steps=64, batch_size=64,
                       policy_kwargs={"lstm_hidden_size": 64, "net_arch": {"pi": [64, 64], "vf": [64, 64]},
                                      "activation_fn": torch.nn.ReLU})
    obs = np.random.default_rng(seed).normal(0, 1, (calls, 1, N_FEATURES)).astype(np.float32)

    def latency(policy: Any) -> float:
        state, times = None, []
        start = np.array([True])
        for x in obs:
            t = time.perf_counter()
            _, state = policy.predict(x, state, start, deterministic=True)
            times.append(time.perf_counter() - t)
            start = np.array([False])
        return float(np.median(times[10:]))

    fast_s, torch_s, sb3_s = latency(fast), latency(torch_agent), latency(sb3)
    batch = np.random.default_rng(seed).normal(0, 1, (BATCH, N_FEATURES)).astype(np.float32)
    return {"numpy_actor_median_us": fast_s * 1e6, "torch_actor_median_us": torch_s * 1e6,
            f"numpy_actor_batch_{BATCH}_us_per_vehicle": batch_step_s(fast, batch) * 1e6 / BATCH,
            f"torch_actor_batch_{BATCH}_us_per_vehicle": batch_step_s(torch_agent, batch) * 1e6 / BATCH,
            **{f"{row}_median_us": shipped_decision_s(calls, seed, **kwargs) * 1e6
               for row, kwargs in SHIPPED_ROWS.items()},
            "sb3_contrib_predict_median_us": sb3_s * 1e6, "speedup_numpy_vs_sb3_contrib": sb3_s / fast_s,
            "paper_median_us": 60_000.0, "targets": TARGETS_US}


def batch_step_s(policy: Any, batch: np.ndarray, repeats: int = 200) -> float:
    """Median time of one deterministic step of ``policy`` for the vehicles of ``batch`` (N, inputs), their
    memories carried from step to step (s)."""
    state, start, times = None, np.ones(len(batch), dtype=bool), []
    for _ in range(repeats):
        t = time.perf_counter()
        _, state = policy.predict(batch, state, start, deterministic=True)
        times.append(time.perf_counter() - t)
        start = np.zeros(len(batch), dtype=bool)
    return float(np.median(times[5:]))


def shipped_decision_s(calls: int = 3000, seed: int = 0, model: str | None = None, sensor: str = "ned",
                       agent: str = "ppo-lstm", heading_error_deg: float = 0.0, region: str | None = None) -> float:
    """Median decision time of the shipped default ``ppo-lstm`` navigator (or ``agent``, e.g.
    ``ppo-lstm+hard-iron``) of ``sensor`` for one vehicle flying in the paper's region: everything it
    computes per step (its own features, e.g. its field estimator, and the policy). ``region``: the name of a
    held-out world region whose default is measured instead (still flown in the paper's region: a decision's cost
    does not depend on the field)."""
    from geomagnav.agents.registry import make_navigator
    from geomagnav.envs import NavConfig, NavCore
    from geomagnav.field.world import world_regions

    away = None if region is None else dict(world_regions("held_out"))[region]
    navigator = make_navigator(agent, model, sensor=sensor, region=away)
    core = NavCore(1, NavConfig(sensor=sensor, heading_error_deg=heading_error_deg), grid=FieldGrid.load())
    navigator.bind(core)
    obs, state, start, times = core.reset(seed=seed), None, np.array([True]), []
    for _ in range(calls):
        t = time.perf_counter()
        action, state = navigator.predict(obs, state, start, deterministic=True)
        times.append(time.perf_counter() - t)
        obs, _, terminated, truncated, _ = core.step(action)
        start = terminated | truncated
    return float(np.median(times[10:]))
