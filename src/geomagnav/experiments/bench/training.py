"""Benchmarks of training: our PPO-LSTM trainer against sb3-contrib's RecurrentPPO and skrl's PPO_RNN, and
one DAgger round of a shipped student's recipe before and after its numba kernels."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from geomagnav.experiments.bench.timing import interleaved_walls
from geomagnav.field import FieldGrid

if TYPE_CHECKING:  # torch and the agents load where a benchmark runs, not where the suites are listed
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.envs import NavConfig
    from geomagnav.experiments.imitate import ImitationConfig, LabelledEpisode, LSTMStudent
    from geomagnav.inputs.env import InputEnv

#: skrl's side of :func:`bench_train` (not part of the package: found in a source checkout).
SKRL_SCRIPT = Path(__file__).resolve().parents[4] / "benchmarks" / "skrl_rnn_ppo.py"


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
    import torch

    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.agents.ppo_lstm.reference import SB3_NUM_ENVS

    torch.set_num_threads(1)
    grid = FieldGrid.load()
    cfg = PPOLSTMConfig()
    runs: dict[str, Callable[[], float]] = {"ours": lambda: _ours_seconds(grid, cfg, seed, steps, "numba"),
                                            "ours_onednn": lambda: _ours_seconds(grid, cfg, seed, steps, "onednn")}
    skrl_run = _skrl_seconds(grid, cfg, steps, seed) if skrl else None
    if skrl_run is not None:
        runs["skrl"] = skrl_run
    _ours_seconds(grid, cfg, seed, steps, "numba")  # warm-up: numba kernels, first-touch allocations
    walls = interleaved_walls(runs, repeats)
    wall = {name: statistics.median(w) for name, w in walls.items()}
    sb3_s = _sb3_seconds(grid, cfg, seed, SB3_NUM_ENVS, steps)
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
    if skrl_run is not None:
        out |= {"skrl_steps_per_s": steps / wall["skrl"], "speedup_vs_skrl": wall["skrl"] / ours_s,
                "speedup_vs_skrl_per_repeat": [b / a for a, b in zip(walls["ours"], walls["skrl"], strict=True)]}
    else:
        out["skrl"] = ("not run: needs skrl (pip install --no-deps skrl==2.1.1, docs/trainer.md) and a source "
                       "checkout's benchmarks/skrl_rnn_ppo.py")
    if paper_setup:
        one_s = _sb3_seconds(grid, cfg, seed, 1, steps)
        out |= {"sb3_contrib_1_env_steps_per_s": steps / one_s, "speedup_vs_sb3_contrib_1_env": one_s / ours_s}
    return out


def _ours_seconds(grid: FieldGrid, cfg: PPOLSTMConfig, seed: int, steps: int, kernel: str) -> float:
    """Wall time of our trainer training ``steps`` steps with the update kernel ``kernel``."""
    import dataclasses

    from geomagnav.agents.ppo_lstm import PPOLSTMTrainer
    from geomagnav.envs import NavCore
    from geomagnav.inputs.env import InputEnv

    env = InputEnv(NavCore(cfg.num_envs, grid=grid), "navigator-features")
    trainer = PPOLSTMTrainer(env, dataclasses.replace(cfg, seed=seed, lstm_kernel=kernel))
    t = time.perf_counter()
    trainer.train(steps)
    return time.perf_counter() - t


def _sb3_seconds(grid: FieldGrid, cfg: PPOLSTMConfig, seed: int, num_envs: int, steps: int) -> float:
    """Wall time of sb3-contrib's RecurrentPPO on ``num_envs`` envs learning ``steps`` steps."""
    from geomagnav.agents.ppo_lstm.reference import sb3_recurrent_ppo

    model = sb3_recurrent_ppo(grid, cfg, seed, num_envs)
    t = time.perf_counter()
    model.learn(steps)
    return time.perf_counter() - t


def _skrl_seconds(grid: FieldGrid, cfg: PPOLSTMConfig, steps: int, seed: int) -> Callable[[], float] | None:
    """skrl's run of :data:`SKRL_SCRIPT` (its wall time when called), or None where skrl or the script
    (a source checkout's) is missing."""
    import importlib.util

    script = SKRL_SCRIPT if SKRL_SCRIPT.is_file() else None  # in a source checkout only
    if script is None or importlib.util.find_spec("skrl") is None:
        return None
    spec = importlib.util.spec_from_file_location("skrl_rnn_ppo", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return lambda: module.time_skrl(grid, cfg, steps, cfg.num_envs, seed, cfg.bptt_len or 64)[0]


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
    import torch

    from geomagnav.experiments.imitate import LSTMStudent, collect, episodes
    from geomagnav.experiments.train import training_env

    torch.set_num_threads(1)
    nav, inputs, icfg, cfg = _dagger_recipe(num_envs, steps)
    t = time.perf_counter()
    env = training_env(num_envs, nav, inputs)
    build_s = time.perf_counter() - t
    rx, ry, rs, _ = collect(nav, inputs, icfg, seed * 1000, None, env=env)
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
            fly_s, fit_s, flown = _dagger_round_seconds(start, cfg.replace(lstm_kernel=kernel), nav, inputs, icfg,
                                                        first, seed, env if reuse else None)
            out[f"{name}_round_episodes"] = flown
            for key, value in (("flight", fly_s), ("fit", fit_s), ("round", fly_s + fit_s)):
                times[name][key].append(value)
    return out | _dagger_speedups(times, num_envs * steps)


def _dagger_recipe(num_envs: int, steps: int) -> tuple[NavConfig, str, ImitationConfig, PPOLSTMConfig]:
    """The env, inputs, DAgger settings (rounds of ``num_envs`` vehicles for ``steps`` steps) and network
    config of :data:`DAGGER_CARD`'s recipe, from its card."""
    import dataclasses
    import json

    from geomagnav.agents.card_schema import migrate
    from geomagnav.agents.loading import shipped_model
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.experiments.recipe import Recipe

    path = shipped_model(DAGGER_CARD)
    assert path is not None
    card = migrate(json.loads(path.read_text()), path)
    recipe = Recipe.from_card(card)
    assert recipe.imitation is not None
    icfg = dataclasses.replace(recipe.imitation, num_envs=num_envs, steps=steps)
    # the recipe's network on today's default kernel (each timed round sets its own)
    cfg = recipe.config.replace(lstm_kernel=PPOLSTMConfig.lstm_kernel)
    assert isinstance(cfg, PPOLSTMConfig)
    return recipe.nav, recipe.inputs, icfg, cfg


def _dagger_round_seconds(start: LSTMStudent, cfg: PPOLSTMConfig, nav: NavConfig, inputs: str,
                          icfg: ImitationConfig, first: list[LabelledEpisode], seed: int,
                          env: InputEnv | None) -> tuple[float, float, int]:
    """The flight and fit times (s) of round 1 by a copy of ``start`` with network config ``cfg`` (the env
    ``env`` reused, or one built anew where None), and the episodes it flew."""
    from geomagnav.experiments.imitate import LSTMStudent, collect, episodes

    student = LSTMStudent(start.obs_rms.mean.shape[0], cfg, icfg)
    student.module.load_state_dict(start.module.state_dict())
    student.obs_rms.load_state_dict(start.obs_rms.state_dict())
    t = time.perf_counter()
    new = episodes(*collect(nav, inputs, icfg, seed * 1000 + 1, student.pilot, env=env))
    fly_s = time.perf_counter() - t
    t = time.perf_counter()
    student.fit(first + new, icfg.epochs * len(new), np.random.default_rng(seed + 1))
    return fly_s, time.perf_counter() - t, len(new)


def _dagger_speedups(times: dict[str, dict[str, list[float]]], samples: int) -> dict[str, Any]:
    """The medians of each variant's flight, fit and round times, its rate over a round's ``samples`` and
    the speed-ups of ``now`` over ``before``."""
    out: dict[str, Any] = {}
    for name, t_s in times.items():
        out |= {f"{name}_{key}_s": statistics.median(v) for key, v in t_s.items()}
        out[f"{name}_round_steps_per_s"] = samples / out[f"{name}_round_s"]
    out["speedup_round"] = out["before_round_s"] / out["now_round_s"]
    out["speedup_round_per_pass"] = [b / a for a, b in zip(times["now"]["round"], times["before"]["round"],
                                                           strict=True)]
    out["speedup_fit"] = out["before_fit_s"] / out["now_fit_s"]
    out["targets"] = {"speedup_round": 2.0}
    return out
