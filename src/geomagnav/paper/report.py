"""``REPORT.md`` of ``geomagnav reproduce``: our numbers and the paper's side by side, with the figures."""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from geomagnav.paper import protocols
from geomagnav.paper.protocols import DECISION_TASK, NOISES, TABLE3_KEYS

if TYPE_CHECKING:
    from geomagnav.paper.reproduction import Reproduction


def _pct(iv: dict[str, float]) -> str:
    """A fraction as percent with its interval, e.g. ``92.7 [89.2, 95.3]``."""
    text = f"{100 * iv['value']:.1f}"
    if np.isfinite(iv["low"]):
        text += f" [{100 * iv['low']:.1f}, {100 * iv['high']:.1f}]"
    return text


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def header(rep: Reproduction) -> list[str]:
    import torch

    opts = rep.options
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    mode = ("quick — the models shipped with the package" if opts.quick
            else "full — every learned model trained again in this run from its card's recipe")
    wall = f"Wall time {rep.wall_s / 60:.1f} min"
    if not opts.quick:
        wall += f", of which training {rep.train_wall_s / 60:.1f} min"
    models = ", ".join(f"`{label}` = {Path(path).name}" for label, path in rep.models.items())
    return [
        "# geomagnav — reproduction of the paper's evaluation", "",
        f"`{opts.command}` — {when}, commit {_git_commit()}, {platform.machine()} with {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, torch {torch.__version__}, NumPy {np.__version__}.", "",
        f"Mode: **{mode}**. {wall}. Seeds 0..{opts.seeds - 1}: seed s is the random task set of seed s and "
        "env seed s (initial headings, noise draws); seed 0 is the Table 2 protocol quoted in the model cards.", "",
        f"Models: {models}.",
    ]


def table2(rep: Reproduction) -> list[str]:
    k, n = rep.options.seeds, rep.options.tasks
    lines = [
        "", f"## Table 2 — success rate and SPL, {n} random tasks × {k} seed(s), 100–500 km", "",
        f"Ours pooled over all {k * n} tasks with 95 % intervals (Wilson for SR, normal for SPL), then the "
        "paper's. Below the rule, references: the shipped noise-free PPO-LSTM, and two privileged navigators "
        "that read the true gradient and heading: MPSC on each measurement, and filter-oracle, a least-squares "
        "filter of the target over the measurements (what the gradient buys under noise).", "",
        "| navigator | SR % no noise | SPL % no noise | SR % 100 nT | SPL % 100 nT | false succ. % none / 100 nT "
        "| paper SR / SPL % no noise | paper SR / SPL % 100 nT |",
        "|---|---|---|---|---|---|---|---|",
    ]
    ruled = False
    for label, row in rep.table2.items():
        theirs = protocols.TABLE2.get(label)
        ps = [f"{100 * theirs[nz][0]:.1f} / {100 * theirs[nz][1]:.1f}" if theirs else "—" for nz in NOISES]
        if row["none"]["reference"] and not ruled:
            lines.append("| *references* | | | | | | | |")
            ruled = True
        false = " / ".join(f"{100 * row[nz]['false_success_rate']:.1f}" for nz in NOISES)
        lines.append(f"| `{label}` | {_pct(row['none']['sr'])} | {_pct(row['none']['spl'])} | {_pct(row['100']['sr'])} "
                     f"| {_pct(row['100']['spl'])} | {false} | {ps[0]} | {ps[1]} |")
    if k > 1:
        lines += ["", f"Across the {k} seeds (mean and Student-t 95 % interval of the per-seed values):", "",
                  "| navigator | SR % no noise | SPL % no noise | SR % 100 nT | SPL % 100 nT "
                  "| per-seed SR % no noise; 100 nT |",
                  "|---|---|---|---|---|---|"]
        for label, row in rep.table2.items():
            seeds = "; ".join(", ".join(f"{100 * s['sr']:.1f}" for s in row[nz]["per_seed"]) for nz in NOISES)
            cells = [_pct(row[nz][f"{m}_over_seeds"]) for nz in NOISES for m in ("sr", "spl")]
            lines.append(f"| `{label}` | {' | '.join(cells)} | {seeds} |")
    return lines


def table3(rep: Reproduction) -> list[str]:
    t3 = rep.table3
    lines = [
        "", f"## Table 3 — smoothness and heading deviation, six tasks with 100 nT noise, {t3['seeds']} seed(s)", "",
        "The six tasks (`src/geomagnav/data/table3_tasks.json`, `envs.tasks.spanning_tasks`) span the region: "
        "the lat/lon box is cut into 2 × 3 equal cells, task i is centred in cell i, 300 km long, flying the "
        "bearing i · 60°, so every part of the region and every direction to the field's contours is covered. "
        "MSE (rad²) and MAE (rad) of the second differences of the track direction (smoothness) and of the "
        "track direction minus the bearing to the target (heading deviation), mean over seeds.", "",
        "| task | navigator | smoothness MSE | smoothness MAE | heading MSE | heading MAE | reached (of seeds) |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, task in enumerate(t3["tasks"]):
        for label, rows in t3["per_task"].items():
            r = rows[i]
            cells = " | ".join(f"{r[key]:.4f}" for key in TABLE3_KEYS)
            lines.append(f"| {task.get('name', i + 1)} | `{label}` | {cells} | {r['sr']:.2f} |")
    lines += ["", "Averages over the six tasks and all seeds (± half-width of the 95 % interval over episodes), "
              "and the paper's averages (its six tasks are not published, so only the averages compare):", "",
              "| navigator | smoothness MSE | smoothness MAE | heading MSE | heading MAE | paper, same four |",
              "|---|---|---|---|---|---|"]
    for label, avg in t3["average"].items():
        cells = [f"{avg[key]['value']:.4f}" + (f" ± {avg[key]['high'] - avg[key]['value']:.4f}"
                                                if np.isfinite(avg[key]["high"]) else "") for key in TABLE3_KEYS]
        theirs = " / ".join(f"{v:.4f}" for v in protocols.TABLE3[label]) if label in protocols.TABLE3 else "—"
        lines.append(f"| `{label}` | {' | '.join(cells)} | {theirs} |")
    return lines


def figures(rep: Reproduction) -> list[str]:
    opts = rep.options
    captions = {
        "fig5": ("Figure 5 — the field", "IGRF-14 total intensity F and the components X, Y, Z over the region "
                 "(EPSG:32333 plane), the paper's six cities marked."),
        "fig6": ("Figure 6 — training curves", "Success rate and reward per training episode, moving average over "
                 "100 episodes, " + ("from the training logs shipped with the models" if opts.quick
                                     else "from the trainings of this run")
                 + ". `ppo` and `ppo-lstm-noisefree` trained without noise, as in the paper. The default "
                 "`ppo-lstm` is a noise-gated pair (docs/learned.md): its quiet member is `ppo-lstm-noisefree`, "
                 "its noisy member learned at 100 nT, hence that curve's lower training success rate; "
                 "`ppo-lstm-dagger-noise` learned by DAgger from filter-oracle, and its curve is the student's "
                 "own flights, round after round of 512 vehicles (the dips: the first episodes to end in a round "
                 "are short ones, and more of them fail)."),
        "fig7": ("Figure 7 — city pairs without noise", "The learned navigators on the paper's three city pairs "
                 "(seed 0), over the F map."),
        "fig10": ("Figure 10 — six tasks with 100 nT noise", "The Table 3 tasks, seed 0, four navigators."),
        "fig12": ("Figure 12 — decision time", f"Per-step decision time of one vehicle on {opts.decision_tasks} "
                  f"identical {DECISION_TASK[0]}→{DECISION_TASK[1]} tasks (env seeds 0..{opts.decision_tasks - 1}), "
                  "one core of this machine; dashed: the paper's medians on an i7-12700 and a Jetson Nano."),
    }
    lines: list[str] = []
    for key, (title, caption) in captions.items():
        if key in rep.figures:
            lines += ["", f"## {title}", "", caption, "", f"![{title}]({os.path.relpath(rep.figures[key], opts.out)})"]
    if rep.decision_us:
        lines += ["", "| decision path | median µs | 95th percentile µs | decisions |", "|---|---|---|---|"]
        for name, us in rep.decision_us.items():
            lines.append(f"| {name} | {np.median(us):.1f} | {np.percentile(us, 95):.1f} | {len(us)} |")
    return lines


DIFFERENCES = [
    "", "## Where this differs from the paper", "",
    "- Success test: eq. (6) with ζ = 0.008 and a 100 nT floor, tested on the true field along the step just "
    "flown (docs/environment.md): one noisy measurement cannot decide arrival at 100 nT.",
    "- Learned navigators see, next to the paper's six observations, quantities computed from their own "
    "observations and actions (docs/learned.md): on the six alone neither PPO nor PPO-LSTM learns.",
    "- No navigator reads the true position, heading or field map except those named `*-oracle`.", "",
]


def report_markdown(rep: Reproduction) -> str:
    parts: list[Any] = [header(rep), table2(rep), table3(rep), figures(rep), DIFFERENCES]
    return "\n".join(line for part in parts for line in part)
