"""Learning curves of our PPO-LSTM trainer against sb3-contrib's RecurrentPPO (issue: fast trainer).

Same env (the batched core behind the navigator features, noise-free), same Table 1
hyperparameters; ours with 32 envs, sb3-contrib with 8 (its fastest setting here).

    python -m geomagnav.experiments.compare_trainers run --lib ours --seed 0 --steps 204800
    python -m geomagnav.experiments.compare_trainers run --lib sb3-contrib --seed 0 --steps 204800
    python -m geomagnav.experiments.compare_trainers plot --out docs/figures/trainer_comparison.png

Each run writes ``results/compare/LIB-seedS.csv`` (timestep, success of every finished episode)
and its wall time to ``LIB-seedS.json``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.agents.features import FeatureEnv
from geomagnav.atomic import write_text_atomic
from geomagnav.envs import NavCore
from geomagnav.field import FieldGrid

RESULTS = Path("results/compare")
SB3_NUM_ENVS = 8


def sb3_recurrent_ppo(grid: FieldGrid, cfg: Any, seed: int, num_envs: int = SB3_NUM_ENVS) -> Any:
    """sb3-contrib's RecurrentPPO with the Table 1 settings of ``cfg``, on the same env as ours, with
    ``num_envs`` envs of ``cfg.n_steps // num_envs`` steps a rollout (1 env: the paper's set-up)."""
    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import VecNormalize

    from geomagnav.envs.vec_env import NavVecEnv

    venv = NavVecEnv(num_envs, batched=FeatureEnv(NavCore(num_envs, grid=grid)))
    venv.seed(seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=cfg.clip_obs)
    return RecurrentPPO(
        "MlpLstmPolicy", venv, seed=seed, verbose=0, n_steps=cfg.n_steps // num_envs,
        batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        policy_kwargs={"lstm_hidden_size": cfg.lstm_hidden_size, "n_lstm_layers": 1, "ortho_init": False,
                       "log_std_init": cfg.log_std_init, "activation_fn": torch.nn.ReLU,
                       "net_arch": {"pi": [64, 64], "vf": [64, 64]}})


def run(lib: str, seed: int, steps: int) -> Path:
    import torch

    from geomagnav.agents.ppo_lstm import PPOLSTMConfig

    torch.set_num_threads(1)
    RESULTS.mkdir(parents=True, exist_ok=True)
    grid = FieldGrid.load()
    cfg = PPOLSTMConfig()
    rows: list[tuple[int, int]] = []
    started = time.perf_counter()
    if lib == "ours":
        from geomagnav.agents.ppo_lstm import PPOLSTMTrainer

        trainer = PPOLSTMTrainer(FeatureEnv(NavCore(cfg.num_envs, grid=grid)), dataclasses.replace(cfg, seed=seed),
                                 on_episode=lambda e: rows.append((e.timestep, int(e.success))))
        trainer.train(steps)
    elif lib == "sb3-contrib":
        from stable_baselines3.common.callbacks import BaseCallback

        model = sb3_recurrent_ppo(grid, cfg, seed)

        class Record(BaseCallback):
            def _on_step(self) -> bool:
                for info in self.locals["infos"]:
                    if "episode" in info:
                        rows.append((self.num_timesteps, int(info["is_success"])))
                return True

        model.learn(steps, callback=Record())
    else:
        raise ValueError(f"unknown library {lib!r}: ours or sb3-contrib")
    wall = time.perf_counter() - started
    path = RESULTS / f"{lib}-seed{seed}.csv"
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows([("timestep", "success"), *rows])
    write_text_atomic(path.with_suffix(".json"), json.dumps({"lib": lib, "seed": seed, "steps": steps,
                                                             "wall_s": wall, "steps_per_s": steps / wall}))
    return path


def success_curve(path: Path, bins: np.ndarray) -> np.ndarray:
    """Success rate of the episodes ending in each bin of environment steps."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    idx = np.digitize(data[:, 0], bins) - 1
    return np.array([data[idx == i, 1].mean() if np.any(idx == i) else np.nan for i in range(len(bins) - 1)])


def plot(out: Path, steps: int = 204_800, bin_steps: int = 10_240) -> Path:
    from geomagnav.experiments.figures import plt, save_figure

    bins = np.arange(0, steps + bin_steps, bin_steps)
    centers = (bins[:-1] + bins[1:]) / 2
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    for lib, color in (("ours", "#d62728"), ("sb3-contrib", "#1f77b4")):
        paths = sorted(RESULTS.glob(f"{lib}-seed*.csv"))
        if not paths:
            continue
        curves = np.array([success_curve(p, bins) for p in paths])
        walls = [json.loads(p.with_suffix(".json").read_text())["steps_per_s"] for p in paths]
        seeds = f"{len(paths)} seed{'s' if len(paths) > 1 else ''}"
        label = f"{lib} ({seeds}, {np.mean(walls):,.0f} steps/s in these runs)"
        for c in curves:
            ax.plot(centers, c, color=color, alpha=0.3, linewidth=0.8)
        ax.plot(centers, np.nanmean(curves, axis=0), color=color, linewidth=2, label=label)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"training success rate (episodes ending per {bin_steps:,} steps)")
    ax.set_title("PPO-LSTM, Table 1 hyperparameters, noise-free: thin lines are seeds, thick their mean")
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--lib", required=True, choices=("ours", "sb3-contrib"))
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--steps", type=int, default=204_800)
    p = sub.add_parser("plot")
    p.add_argument("--out", type=Path, default=Path("docs/figures/trainer_comparison.png"))
    args = parser.parse_args()
    print(run(args.lib, args.seed, args.steps) if args.cmd == "run" else plot(args.out))


if __name__ == "__main__":
    main()
