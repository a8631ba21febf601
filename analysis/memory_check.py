"""Is memory what copes with noise? The LSTM and the memoryless DAgger students, like for like.

The paper credits the LSTM for PPO-LSTM's lead under noise. Here the two students of each sensor
share everything but the network: the same inputs (``ned-world`` / ``strapdown-world``), teacher
(``filter-oracle`` / ``magnetic-filter-oracle``), noise curriculum (100 nT on half the episodes),
training regions and budget (16 DAgger rounds, 8.2M samples): ``ppo-lstm-world-dagger`` against
``ppo-world`` under ned, ``ppo-lstm-strapdown-dagger`` against ``ppo-strapdown`` under strapdown
(the shipped defaults' noisy members add a PPO stage, ``ppo-lstm-world-noise`` and ``ppo-lstm-strapdown-noise``,
which the MLPs have not). Both fly the
world protocol's held-out tasks; this prints, per sensor and noise, each student's pooled SR and SPL
and in how many of the held-out regions the LSTM's SR and SPL are higher.

``python -m analysis.memory_check [--tasks 100] [--seed 0]``
"""

from __future__ import annotations

import argparse

from geomagnav.agents.loading import shipped_model
from geomagnav.paper.world import pooled, run_world

#: sensor -> (the LSTM student, the memoryless student), both DAgger only.
PAIRS = {"ned": ("ppo-lstm-world-dagger", "ppo-world"), "strapdown": ("ppo-lstm-strapdown-dagger", "ppo-strapdown")}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=100, help="random tasks per held-out region (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="task and env seed (default 0)")
    args = parser.parse_args(argv)
    print("| sensor | noise | student | pooled SR % | pooled SPL % | regions LSTM SR > / SPL > |")
    print("|---|---|---|---|---|---|")
    for sensor, (lstm, mlp) in PAIRS.items():
        rows = []
        for agent, name in (("ppo-lstm", lstm), ("ppo", mlp)):
            card = shipped_model(name)
            assert card is not None, f"{name} is shipped with the package"
            rows += run_world(args.tasks, args.seed, navigators=(agent,), sensors=(sensor,), noises=("none", "100"),
                              models={(agent, sensor): card}, crust_noises=())
        table = pooled(rows)
        for noise in ("none", "100"):
            students = [r for r in rows if r.noise == noise and "reference" not in r.agent]
            mine = {r.region: r for r in students if r.agent.startswith("ppo-lstm")}
            other = {r.region: r for r in students if not r.agent.startswith("ppo-lstm")}
            wins = {k: sum(mine[g].metrics[k] > other[g].metrics[k] for g in mine) for k in ("sr", "spl")}
            for (s, _, n, agent), m in table.items():
                if (s, n) == (sensor, noise):
                    lead = f"{wins['sr']} / {wins['spl']} of {len(mine)}" if agent.startswith("ppo-lstm") else ""
                    print(f"| {sensor} | {noise} | `{agent}` | {100 * m['sr']:.1f} | {100 * m['spl']:.1f} | {lead} |")


if __name__ == "__main__":
    main()
