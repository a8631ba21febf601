"""Learning curves of our PPO-LSTM trainer against sb3-contrib's RecurrentPPO.

Same env (the batched core behind the navigator features, noise-free), same Table 1
hyperparameters; ours with 32 envs, sb3-contrib with 8 (its fastest setting here).

    python -m analysis.compare_trainers run --lib ours --seed 0 --steps 204800
    python -m analysis.compare_trainers run --lib ours-onednn --seed 0 --steps 204800
    python -m analysis.compare_trainers run --lib sb3-contrib --seed 0 --steps 204800
    python -m analysis.compare_trainers plot --out docs/figures/trainer_comparison.png
    python -m analysis.compare_trainers plot --libs ours ours-onednn --out docs/figures/trainer_kernels.png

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

import numpy as np

from geomagnav.agents.ppo_lstm.reference import sb3_recurrent_ppo
from geomagnav.atomic import write_text_atomic
from geomagnav.envs import NavCore
from geomagnav.field import FieldGrid
from geomagnav.inputs.env import InputEnv

RESULTS = Path("results/compare")
#: Our trainer's runs: ``ours`` with its default update kernel, ``ours-onednn`` with nn.LSTM's
#: (right-padded minibatches; ``PPOLSTMConfig.lstm_kernel``).
OURS = {"ours": "numba", "ours-onednn": "onednn"}
#: Line colours of the plot.
COLOURS = {"ours": "#d62728", "ours-onednn": "#ff7f0e", "sb3-contrib": "#1f77b4"}


def run(lib: str, seed: int, steps: int) -> Path:
    import torch

    from geomagnav.agents.ppo_lstm import PPOLSTMConfig

    torch.set_num_threads(1)
    RESULTS.mkdir(parents=True, exist_ok=True)
    grid = FieldGrid.load()
    cfg = PPOLSTMConfig()
    rows: list[tuple[int, int]] = []
    started = time.perf_counter()
    if lib in OURS:
        from geomagnav.agents.ppo_lstm import PPOLSTMTrainer

        trainer = PPOLSTMTrainer(InputEnv(NavCore(cfg.num_envs, grid=grid), "navigator-features"),
                                 dataclasses.replace(cfg, seed=seed, lstm_kernel=OURS[lib]),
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
        raise ValueError(f"unknown library {lib!r}: {', '.join(OURS)} or sb3-contrib")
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


def plot(out: Path, steps: int = 204_800, bin_steps: int = 10_240, libs: tuple[str, ...] = tuple(COLOURS)) -> Path:
    from geomagnav.experiments.figures import plt, save_figure

    bins = np.arange(0, steps + bin_steps, bin_steps)
    centers = (bins[:-1] + bins[1:]) / 2
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    for lib in libs:
        color = COLOURS[lib]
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
    r.add_argument("--lib", required=True, choices=(*OURS, "sb3-contrib"))
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--steps", type=int, default=204_800)
    p = sub.add_parser("plot")
    p.add_argument("--out", type=Path, default=Path("docs/figures/trainer_comparison.png"))
    p.add_argument("--libs", nargs="+", choices=tuple(COLOURS), default=list(COLOURS), help="runs to draw")
    args = parser.parse_args()
    print(run(args.lib, args.seed, args.steps) if args.cmd == "run" else plot(args.out, libs=tuple(args.libs)))


if __name__ == "__main__":
    main()
