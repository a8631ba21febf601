"""Performance benchmarks: ours against the reference library, side by side in one run, as ratios.

Timings are medians of repeats (``time.perf_counter``); every figure names what it measures.
Nothing here is a test: machines are shared and noisy, so the numbers are reported, not asserted.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.field import FieldGrid, GridSpec, Region, igrf_ned
from geomagnav.field.models import FieldModel


def _median_time(fn: Callable[[], object], repeats: int = 5) -> float:
    fn()  # warm-up (numba compilation, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def bench_field(points: int = 20_000, seed: int = 0) -> dict[str, Any]:
    """Grid lookups vs direct ppigrf synthesis at the same random points of the region."""
    spec = GridSpec()
    grid = FieldGrid.load(spec)
    rng = np.random.default_rng(seed)
    lat, lon = rng.uniform(-15, -5, points), rng.uniform(10, 20, points)
    n, e = grid.region.to_plane(lat, lon)
    when = datetime(spec.when.year, spec.when.month, spec.when.day)
    ppigrf_s = _median_time(lambda: igrf_ned(lat, lon, 0.0, when), repeats=3)
    vector_s = _median_time(lambda: grid.values(n, e))
    gradient_s = _median_time(lambda: grid.gradients(n, e))
    k = 2000

    def scalar() -> None:
        for i in range(k):
            grid.value(n[i], e[i])

    scalar_s = _median_time(scalar)
    load_s = _median_time(lambda: FieldGrid.load(spec), repeats=3)
    ppigrf_us = ppigrf_s / points * 1e6
    build = bench_region_build()
    return {
        "points": points,
        "ppigrf_vectorized_us_per_point": ppigrf_us,
        "grid_vectorized_us_per_point": vector_s / points * 1e6,
        "grid_gradient_vectorized_us_per_point": gradient_s / points * 1e6,
        "grid_scalar_us_per_lookup": scalar_s / k * 1e6,
        "grid_cached_load_s": load_s,
        "speedup_vectorized_vs_ppigrf": ppigrf_s / vector_s,
        "speedup_scalar_vs_ppigrf_vectorized": ppigrf_us / (scalar_s / k * 1e6),
        **build,
        # ppigrf at every node instead of the synthesis grid: the nodes times ppigrf's measured rate.
        "new_region_build_ppigrf_every_node_estimate_s": build["new_region_nodes"] * ppigrf_us * 1e-6,
        "targets": {"grid_vectorized_us_per_point": 1.0, "grid_scalar_us_per_lookup": 5.0,
                    "grid_cached_load_s": 0.2, "speedup_vectorized_vs_ppigrf": 25.0,
                    "new_region_build_s": NEW_REGION_BUILD_TARGET_S},
    }


#: A new 10°×10° region's grid is built and cached in at most this long (s).
NEW_REGION_BUILD_TARGET_S = 10.0
#: The 10°×10° box of the build benchmark: on the equator, where 10° of longitude is widest (the
#: most nodes of any 10°×10° box).
NEW_REGION = Region(-5.0, 5.0, 20.0, 30.0)


def bench_region_build(region: Region = NEW_REGION, field: FieldModel = "igrf14",
                       target_s: float = NEW_REGION_BUILD_TARGET_S) -> dict[str, Any]:
    """Build and cache a region's grid of the ``field`` model from nothing, into an empty temporary
    cache (one run: a second would find the cache). Reports the time and its ratio to the target."""
    spec = GridSpec(region=region, field=field)
    with tempfile.TemporaryDirectory() as cache:
        t = time.perf_counter()
        grid = FieldGrid.load(spec, cache)
        build_s = time.perf_counter() - t
    return {"new_region": region.label(), "new_region_crs": region.crs,
            "new_region_nodes": int(grid.shape[0] * grid.shape[1]), "new_region_build_s": build_s,
            "new_region_build_s_over_target": build_s / target_s}


#: A new 10°×10° WMMHR grid (degree 133) is built and cached in at most this long (s).
WMMHR_BUILD_TARGET_S = 60.0


def bench_wmmhr(points: int = 2000, seed: int = 0) -> dict[str, Any]:
    """WMMHR2025: our synthesis (``geomagnav.field.wmmhr``) vs the ``wmmhr`` package's calculator at
    the same random points of the paper's region, one vectorized call each, and a new 10°×10°
    WMMHR grid built from nothing."""
    from wmmhr import wmmhr_calc

    from geomagnav.field.wmmhr import wmmhr_ned

    when = GridSpec().when
    rng = np.random.default_rng(seed)
    lat, lon = rng.uniform(-15, -5, points), rng.uniform(10, 20, points)
    result: dict[str, np.ndarray] = {}

    def package() -> None:
        calc = wmmhr_calc()
        calc.setup_time(when.year, when.month, when.day)
        calc.setup_env(lat, lon, np.zeros(points))
        result["package"] = np.column_stack(calc.forward_base())

    def ours() -> None:
        result["ours"] = wmmhr_ned(lat, lon, 0.0, when)

    package_s = _median_time(package, repeats=2)  # ~1.5 s a call
    ours_s = _median_time(ours)
    return {
        "points": points,
        "wmmhr_calc_vectorized_us_per_point": package_s / points * 1e6,
        "ours_vectorized_us_per_point": ours_s / points * 1e6,
        "speedup_ours_vs_wmmhr_calc": package_s / ours_s,
        "max_abs_difference_nT": float(np.max(np.abs(result["ours"] - result["package"]))),
        **bench_region_build(field="wmmhr", target_s=WMMHR_BUILD_TARGET_S),
        "targets": {"new_region_build_s": WMMHR_BUILD_TARGET_S, "max_abs_difference_nT": 0.1},
    }


def bench_env(num_envs: int = 1024, steps: int = 300, single_steps: int = 30_000, seed: int = 0) -> dict[str, Any]:
    """Single Gymnasium env, the batched core, and Gymnasium's SyncVectorEnv of the single env."""
    import gymnasium as gym

    import geomagnav  # noqa: F401 - registers GeoMagNav-v0
    from geomagnav.envs.core import NavCore
    from geomagnav.envs.gym_env import GeoMagNavEnv

    grid = FieldGrid.load()
    rng = np.random.default_rng(seed)

    env = gym.make("GeoMagNav-v0", grid=grid)
    env.reset(seed=seed)
    single_actions = rng.uniform(-0.3, 0.3, (single_steps, 2)).astype(np.float32)

    def run_single() -> None:
        for a in single_actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    single_s = _median_time(run_single, repeats=3)

    batch_actions = rng.uniform(-0.3, 0.3, (steps, num_envs, 2))
    from geomagnav.envs import NavConfig

    def core_seconds(config: NavConfig) -> float:
        core = NavCore(num_envs, config, grid=grid)
        core.reset(seed=seed)

        def run_core() -> None:
            for a in batch_actions:
                core.step(a)

        return _median_time(run_core, repeats=3)

    core_s = core_seconds(NavConfig(grid=grid.spec))
    # the sensors side by side: a heading reference adds its drift draw and a rotation to strapdown's step
    strapdown_s = core_seconds(NavConfig(grid=grid.spec, sensor="strapdown"))
    heading_s = core_seconds(NavConfig(grid=grid.spec, sensor="heading-ref", heading_error_deg=0.3))

    # the world's training regions in one core: every vehicle on its own region's grid, one kernel call
    from geomagnav.experiments.train import world_config

    world = NavCore(num_envs, world_config(NavConfig()))
    world.reset(seed=seed)

    def run_world() -> None:
        for a in batch_actions:
            world.step(a)

    world_s = _median_time(run_world, repeats=3)

    sync = gym.vector.SyncVectorEnv([lambda: GeoMagNavEnv(grid=grid) for _ in range(num_envs)])
    sync.reset(seed=seed)
    sync_steps = max(10, steps // 10)

    def run_sync() -> None:
        for a in batch_actions[:sync_steps]:
            sync.step(a.astype(np.float32))

    sync_s = _median_time(run_sync, repeats=3)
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
        "sync_vector_env_vehicle_steps_per_s": sync_rate,
        "num_envs": num_envs,
        "speedup_core_vs_sync_vector_env": core_rate / sync_rate,
        "targets": {"single_env_steps_per_s": 50_000, "batched_core_vehicle_steps_per_s": 2_000_000,
                    "world_core_vehicle_steps_per_s": 1_000_000, "heading_ref_vs_strapdown_step_cost": 1.10},
    }




#: skrl's side of :func:`bench_train` (not part of the package: found in a source checkout).
SKRL_SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "skrl_rnn_ppo.py"


def bench_train(steps: int = 20_480, seed: int = 0, paper_setup: bool = False, repeats: int = 2,
                skrl: bool = True) -> dict[str, Any]:
    """Our PPO-LSTM trainer vs sb3-contrib's RecurrentPPO and skrl's PPO_RNN, same env, inputs and Table 1.

    Ours runs with both update kernels (``lstm_kernel`` numba, the default, and onednn, the trainer
    before it) and skrl 2.1.1 (``benchmarks/skrl_rnn_ppo.py``'s set-up, when installed: it is not a
    dependency), interleaved ``repeats`` times in order-flipped passes (the machine is shared):
    medians. sb3-contrib runs once with 8 envs (its fastest setting here), ours with its default 32;
    with ``paper_setup`` also sb3-contrib with one env of 2048 steps a rollout, the paper's own
    set-up (~4 more minutes). All use one torch thread.
    """
    import dataclasses
    import importlib.util

    import torch

    from geomagnav.agents.ppo_lstm import PPOLSTMConfig, PPOLSTMTrainer
    from geomagnav.agents.ppo_lstm.reference import SB3_NUM_ENVS, sb3_recurrent_ppo
    from geomagnav.envs import NavCore
    from geomagnav.inputs.env import InputEnv

    torch.set_num_threads(1)
    grid = FieldGrid.load()
    cfg = PPOLSTMConfig()

    def ours_seconds(kernel: str) -> float:
        env = InputEnv(NavCore(cfg.num_envs, grid=grid), "navigator-features")
        trainer = PPOLSTMTrainer(env, dataclasses.replace(cfg, seed=seed, lstm_kernel=kernel))
        t = time.perf_counter()
        trainer.train(steps)
        return time.perf_counter() - t

    runs: dict[str, Callable[[], float]] = {"ours": lambda: ours_seconds("numba"),
                                            "ours_onednn": lambda: ours_seconds("onednn")}
    script = SKRL_SCRIPT if SKRL_SCRIPT.is_file() else None  # in a source checkout only
    have_skrl = skrl and script is not None and importlib.util.find_spec("skrl") is not None
    if have_skrl:
        spec = importlib.util.spec_from_file_location("skrl_rnn_ppo", script)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        runs["skrl"] = lambda: module.time_skrl(grid, cfg, steps, cfg.num_envs, seed, cfg.bptt_len or 64)[0]
    ours_seconds("numba")  # warm-up: numba kernels, first-touch allocations
    walls: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(repeats):
        for name in runs if r % 2 == 0 else list(runs)[::-1]:
            walls[name].append(runs[name]())
    wall = {name: statistics.median(w) for name, w in walls.items()}

    def sb3_seconds(num_envs: int) -> float:
        model = sb3_recurrent_ppo(grid, cfg, seed, num_envs)
        t = time.perf_counter()
        model.learn(steps)
        return time.perf_counter() - t

    sb3_s = sb3_seconds(SB3_NUM_ENVS)
    ours_s = wall["ours"]
    out: dict[str, Any] = {
        "steps": steps, "repeats": repeats, "ours_steps_per_s": steps / ours_s,
        "ours_onednn_steps_per_s": steps / wall["ours_onednn"],
        "speedup_vs_ours_onednn": wall["ours_onednn"] / ours_s,
        "sb3_contrib_steps_per_s": steps / sb3_s,
        "speedup_vs_sb3_contrib": sb3_s / ours_s, "ours_1M_steps_minutes": 1e6 / (steps / ours_s) / 60,
        "sb3_contrib_1M_steps_hours": 1e6 / (steps / sb3_s) / 3600, "sb3_contrib_num_envs": SB3_NUM_ENVS,
        "ours_num_envs": cfg.num_envs, "walls_s": walls,
        "targets": {"speedup_vs_sb3_contrib": 50.0, "speedup_vs_skrl": 2.0, "ours_1M_steps_minutes": 2.5},
    }
    if have_skrl:
        out |= {"skrl_steps_per_s": steps / wall["skrl"], "speedup_vs_skrl": wall["skrl"] / ours_s,
                "speedup_vs_skrl_per_repeat": [b / a for a, b in zip(walls["ours"], walls["skrl"], strict=True)]}
    else:
        out["skrl"] = ("not run: needs skrl (pip install --no-deps skrl==2.1.1, docs/trainer.md) and a source "
                       "checkout's benchmarks/skrl_rnn_ppo.py")
    if paper_setup:
        one_s = sb3_seconds(1)
        out |= {"sb3_contrib_1_env_steps_per_s": steps / one_s, "speedup_vs_sb3_contrib_1_env": one_s / ours_s}
    return out


#: The shipped DAgger student whose recipe :func:`bench_dagger` times.
DAGGER_CARD = "ppo-lstm-strapdown-dagger"


def bench_dagger(num_envs: int = 512, steps: int = 1000, seed: int = 0, repeats: int = 2) -> dict[str, Any]:
    """One DAgger round of the shipped strapdown world student's recipe (``ppo-lstm-strapdown-dagger``):
    the student flies ``num_envs`` vehicles for ``steps`` steps while the teacher labels, then the
    fit (``epochs`` × the round's episodes, drawn from both rounds), as a round after the first is.

    ``before`` (the LSTM student on oneDNN's padded ``nn.LSTM``, flown by torch, the env built anew for
    every round) against ``now`` (the numba kernels on packed episodes and
    in flight, the env reused), on the same round-0 data and student (fitted one pass, untimed),
    ``repeats`` times in order-flipped passes: medians. The two flights are of the same weights; their
    actions differ by float rounding.
    """
    import dataclasses
    import json

    import torch

    from geomagnav.agents.loading import shipped_model
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.experiments.imitate import ImitationConfig, LSTMStudent, collect, episodes
    from geomagnav.experiments.train import recipe_nav, training_env

    torch.set_num_threads(1)
    path = shipped_model(DAGGER_CARD)
    assert path is not None
    card = json.loads(path.read_text())
    nav, inputs = recipe_nav(card), card["inputs"]
    fields = {k: v for k, v in card["imitation"].items() if k not in ("method", "rounds")}
    icfg = dataclasses.replace(ImitationConfig(**fields), num_envs=num_envs, steps=steps)
    cfg = PPOLSTMConfig.from_dict(card["config"])
    t = time.perf_counter()
    env = training_env(num_envs, nav, inputs)
    build_s = time.perf_counter() - t
    rx, ry, rs = collect(nav, inputs, icfg, seed * 1000, None, env=env)
    first = episodes(rx, ry, rs)
    torch.manual_seed(seed)
    start = LSTMStudent(rx.shape[2], cfg, icfg)
    start.obs_rms.update(rx.reshape(-1, rx.shape[2]).astype(np.float64))
    start.fit(first, len(first), np.random.default_rng(seed))
    out: dict[str, Any] = {"card": DAGGER_CARD, "num_envs": num_envs, "steps": steps, "repeats": repeats,
                           "env_build_s": build_s, "round0_episodes": len(first)}
    variants = {"before": ("onednn", False), "now": ("numba", True)}
    times: dict[str, dict[str, list[float]]] = {name: {"flight": [], "fit": [], "round": []} for name in variants}
    for r in range(repeats):
        for name in variants if r % 2 == 0 else list(variants)[::-1]:
            kernel, reuse = variants[name]
            student = LSTMStudent(rx.shape[2], cfg.replace(lstm_kernel=kernel), icfg)
            student.module.load_state_dict(start.module.state_dict())
            student.obs_rms.load_state_dict(start.obs_rms.state_dict())
            t = time.perf_counter()
            new = episodes(*collect(nav, inputs, icfg, seed * 1000 + 1, student.pilot,
                                    env=env if reuse else None))
            fly_s = time.perf_counter() - t
            t = time.perf_counter()
            student.fit(first + new, icfg.epochs * len(new), np.random.default_rng(seed + 1))
            fit_s = time.perf_counter() - t
            for key, value in (("flight", fly_s), ("fit", fit_s), ("round", fly_s + fit_s)):
                times[name][key].append(value)
            out[f"{name}_round_episodes"] = len(new)
    for name, t_s in times.items():
        out |= {f"{name}_{key}_s": statistics.median(v) for key, v in t_s.items()}
        out[f"{name}_round_steps_per_s"] = num_envs * steps / out[f"{name}_round_s"]
    out["speedup_round"] = out["before_round_s"] / out["now_round_s"]
    out["speedup_round_per_pass"] = [b / a for a, b in zip(times["now"]["round"], times["before"]["round"],
                                                           strict=True)]
    out["speedup_fit"] = out["before_fit_s"] / out["now_fit_s"]
    out["targets"] = {"speedup_round": 2.0}
    return out


def bench_decision(calls: int = 3000, seed: int = 0) -> dict[str, Any]:
    """Single-vehicle decision latency: our NumPy actor, our torch actor, sb3-contrib's ``predict``.

    The same architecture (LSTM 64, MLP [64, 64], 14 inputs); latency does not depend on the weights.
    Also the whole decision of the shipped default ``ppo-lstm`` navigator (its features included), of the
    world ones (``ppo-lstm-world``, flown here in the paper's region; ``ppo-lstm-strapdown``), of
    ``--agent ppo-lstm --sensor heading-ref`` at a stated error of 0 (the ``ned`` pair) and 0.1° (both pairs,
    chosen per vehicle: :mod:`geomagnav.agents.referenced`), and of the
    strapdown one calibrating its hard iron in flight (``ppo-lstm+hard-iron``).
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
    return {"numpy_actor_median_us": fast_s * 1e6, "torch_actor_median_us": torch_s * 1e6,
            "shipped_navigator_median_us": shipped_decision_s(calls, seed) * 1e6,
            "shipped_strapdown_navigator_median_us": shipped_decision_s(calls, seed, sensor="strapdown") * 1e6,
            "shipped_heading_ref_navigator_median_us": shipped_decision_s(calls, seed, sensor="heading-ref") * 1e6,
            "shipped_heading_ref_split_navigator_median_us": shipped_decision_s(
                calls, seed, sensor="heading-ref", heading_error_deg=0.1) * 1e6,
            "shipped_world_navigator_median_us": shipped_decision_s(calls, seed, model="ppo-lstm-world") * 1e6,
            "calibrated_strapdown_navigator_median_us": shipped_decision_s(
                calls, seed, sensor="strapdown", agent="ppo-lstm+hard-iron") * 1e6,
            "sb3_contrib_predict_median_us": sb3_s * 1e6, "speedup_numpy_vs_sb3_contrib": sb3_s / fast_s,
            "paper_median_us": 60_000.0, "targets": {"numpy_actor_median_us": 50.0, "shipped_navigator_median_us": 30.0,
                                                     "shipped_strapdown_navigator_median_us": 30.0,
                                                     "shipped_heading_ref_navigator_median_us": 30.0,
                                                     "shipped_world_navigator_median_us": 30.0,
                                                     "calibrated_strapdown_navigator_median_us": 30.0}}


def shipped_decision_s(calls: int = 3000, seed: int = 0, model: str | None = None, sensor: str = "ned",
                       agent: str = "ppo-lstm", heading_error_deg: float = 0.0) -> float:
    """Median decision time of the shipped default ``ppo-lstm`` navigator (or ``agent``, e.g.
    ``ppo-lstm+hard-iron``) of ``sensor`` for one vehicle flying in the paper's region: everything it
    computes per step (its own features, e.g. its field estimator, and the policy)."""
    from geomagnav.agents.registry import make_navigator
    from geomagnav.envs import NavConfig, NavCore

    navigator = make_navigator(agent, model, sensor=sensor)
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


SUITES: dict[str, Callable[[], dict[str, Any]]] = {"field": bench_field, "wmmhr": bench_wmmhr, "env": bench_env,
                                                    "decision": bench_decision, "train": bench_train,
                                                    "dagger": bench_dagger}
