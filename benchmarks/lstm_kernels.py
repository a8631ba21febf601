"""Two ideas for a faster PPO-LSTM update, measured on one core (issue 5): neither helps here.

1. bf16 autocast (this CPU has AMX-BF16): forward + backward of LSTM(14 → 64) + the [64, 64] actor
   MLP on minibatch-shaped inputs (T steps × S sequences = 512 samples), fp32 against bf16.
2. Fusing the actor and critic LSTMs into one LSTM of 128 units (block-diagonal weights would keep
   them independent): one LSTM(14 → 128) call against two LSTM(14 → 64) calls.

Run: ``.venv/bin/python benchmarks/lstm_kernels.py`` (prints milliseconds per forward + backward).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch


def per_call_ms(step: Callable[[], None], repeats: int = 60) -> float:
    for _ in range(5):
        step()
    t = time.perf_counter()
    for _ in range(repeats):
        step()
    return (time.perf_counter() - t) / repeats * 1e3


def bf16_vs_fp32() -> None:
    for steps, seqs in ((64, 8), (256, 2), (32, 16)):
        lstm = torch.nn.LSTM(14, 64)
        mlp = torch.nn.Sequential(torch.nn.Linear(64, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(),
                                  torch.nn.Linear(64, 2))
        x = torch.randn(steps, seqs, 14)
        for bf16 in (False, True):
            def step(bf16: bool = bf16, lstm: torch.nn.LSTM = lstm, mlp: torch.nn.Module = mlp,
                     x: torch.Tensor = x) -> None:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                    out = mlp(lstm(x)[0])
                out.float().pow(2).mean().backward()

            print(f"T={steps:3d} S={seqs:2d} {'bf16' if bf16 else 'fp32'}: {per_call_ms(step):.2f} ms")


def fused_vs_separate() -> None:
    x = torch.randn(64, 8, 14)
    for name, modules in (("2 × LSTM(64)", [torch.nn.LSTM(14, 64), torch.nn.LSTM(14, 64)]),
                          ("1 × LSTM(128)", [torch.nn.LSTM(14, 128)])):
        def step(modules: list[torch.nn.LSTM] = modules) -> None:
            sum(m(x)[0].pow(2).mean() for m in modules).backward()

        print(f"{name}: {per_call_ms(step):.2f} ms")


if __name__ == "__main__":
    torch.set_num_threads(1)
    torch.manual_seed(0)
    bf16_vs_fp32()
    fused_vs_separate()
