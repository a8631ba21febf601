"""Throughput benchmark of the PPO-LSTM trainer on a toy env with the real shapes (obs 6, act 2).

Usage::

    python -m geomagnav.agents.ppo_lstm.bench --steps 102400            # Table 1 config, 16 envs
    python -m geomagnav.agents.ppo_lstm.bench --steps 40960 --num-envs 8 16 32

Prints samples/s, the rollout/update split, the extrapolated wall time for 1M samples, and the
FLOPs of one update against a measured single-core GEMM rate.
"""

from __future__ import annotations

import argparse
import time

import torch

from .config import PPOLSTMConfig
from .toy_envs import PointNavEnv
from .trainer import PPOLSTMTrainer


def forward_flops_per_sample(cfg: PPOLSTMConfig, obs_dim: int = 6, act_dim: int = 2) -> float:
    """Multiply-add FLOPs (2 per MAC) of one sample through the networks, forward only."""
    h = cfg.lstm_hidden_size

    def lstm() -> float:
        total, inp = 0.0, obs_dim
        for _ in range(cfg.n_lstm_layers):
            total += 2 * 4 * h * (inp + h) + 12 * h  # gate GEMMs + gate nonlinearities/products
            inp = h
        return total

    def mlp(widths: list[int], out: int) -> float:
        total, inp = 0.0, h
        for w in [*widths, out]:
            total += 2 * inp * w
            inp = w
        return total

    n_lstm = 1 + (1 if cfg.enable_critic_lstm else 0)
    return n_lstm * lstm() + mlp(cfg.net_arch_pi, act_dim) + mlp(cfg.net_arch_vf, 1)


def gemm_gflops(n: int = 512, reps: int = 50) -> float:
    """Measured single-thread float32 GEMM rate (GFLOP/s), the practical CPU ceiling."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t) / 1e9


def run(num_envs: int, steps: int, seed: int = 0) -> dict[str, float]:
    """Train ``steps`` samples with Table 1 settings on PointNavEnv; returns timings."""
    cfg = PPOLSTMConfig(num_envs=num_envs, total_timesteps=steps, seed=seed)
    env = PointNavEnv(num_envs, seed=seed)
    trainer = PPOLSTMTrainer(env, cfg)
    trainer.train(cfg.n_steps)  # warm-up update (allocations, oneDNN primitive caches)
    r0, u0 = trainer.timings["rollout_s"], trainer.timings["update_s"]
    t0 = time.perf_counter()
    trainer.train(steps + cfg.n_steps)
    wall = time.perf_counter() - t0
    n = trainer.num_timesteps - cfg.n_steps
    roll = trainer.timings["rollout_s"] - r0
    upd = trainer.timings["update_s"] - u0
    updates = n / cfg.n_steps
    return {"num_envs": num_envs, "samples": n, "wall_s": wall, "samples_per_s": n / wall,
            "rollout_s_per_update": roll / updates, "update_s_per_update": upd / updates,
            "est_1M_s": wall / n * 1e6}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20480, help="samples to time (after one warm-up update)")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[16])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    cfg = PPOLSTMConfig()
    fwd = forward_flops_per_sample(cfg)
    upd_flops = 3 * fwd * cfg.n_steps * cfg.n_epochs  # backward ~ 2x forward
    peak = gemm_gflops()
    print(f"forward {fwd / 1e3:.1f} kFLOP/sample; one update (x3 for fwd+bwd, {cfg.n_epochs} epochs x "
          f"{cfg.n_steps} samples) = {upd_flops / 1e9:.2f} GFLOP; single-thread 512^3 GEMM: {peak:.0f} GFLOP/s "
          f"-> floor {upd_flops / peak / 1e9 * 1e3:.0f} ms/update")
    for n in args.num_envs:
        r = run(n, args.steps, args.seed)
        achieved = upd_flops / r["update_s_per_update"] / 1e9
        print(f"num_envs={n:3d}: {r['samples_per_s']:7.0f} samples/s"
              f" | rollout {r['rollout_s_per_update'] * 1e3:5.0f} ms"
              f" + update {r['update_s_per_update'] * 1e3:5.0f} ms per 2048 | update {achieved:4.0f} GFLOP/s "
              f"({achieved / peak:.0%} of GEMM) | 1M samples ~ {r['est_1M_s']:.0f} s")


if __name__ == "__main__":
    main()
