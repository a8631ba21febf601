"""The heading-reference protocol (``geomagnav reproduce --heading``): what a heading reference's error costs.

The navigators of :data:`AGENTS` (the learned ones as ``--agent`` picks them for the sensor, ``mpsc``,
``kalman`` on the hull's reading and the privileged ``filter-oracle``) fly the ``heading-ref`` sensor
(:mod:`geomagnav.envs.sensor.heading_reference`) at each heading error of :data:`ERRORS_DEG` (the 1σ of the
per-episode offset; a drift of half that comes on top) × noise of :data:`NOISES`, in the paper's region:
``tasks`` random tasks of 100–500 km (task and env seed ``seed``; the same tasks and, since the error has a
stream of its own, the same noise under every error). At error 0 the reading is ``ned``'s, so that column
is the NED protocol's. Rows: SR with its Wilson 95 % interval, SPL with its normal one, false successes; a
figure of SR and SPL against the error.

Beside them, what the field allows (:func:`matched_point_share`): a map-free vehicle cannot observe ε (its
track and its reading turn together), so the best it can aim for is the *matched point*, where its reading
equals the target's signature, and the true field there is the signature turned back by ε.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.envs import NavConfig
from geomagnav.envs.sensor.heading_reference import DRIFT_FRACTION
from geomagnav.envs.tasks import TaskSampler
from geomagnav.experiments.figures import plt, save_figure
from geomagnav.field import FieldGrid, GridSpec, Region
from geomagnav.paper.flights import fly

AGENTS = ("ppo-lstm", "ppo", "mpsc", "kalman", "filter-oracle")
ERRORS_DEG = (0.0, 0.1, 0.3, 1.0, 3.0)
NOISES = ("none", "100", "rm3100")
SENSOR = "heading-ref"
TASKS = 300
SEED = 0


@dataclass(frozen=True)
class HeadingRow:
    """One navigator × noise × heading error: SR, SPL, false successes (fractions) and 95 % intervals."""

    agent: str
    noise: str
    error_deg: float
    n_tasks: int
    sr: float
    spl: float
    false_success_rate: float
    sr_ci: tuple[float, float]
    spl_ci: tuple[float, float]

    def as_dict(self) -> dict[str, Any]:
        return {"agent": self.agent, "sensor": SENSOR, "noise": self.noise, "heading_error_deg": self.error_deg,
                "n_tasks": self.n_tasks, "sr": self.sr, "spl": self.spl,
                "false_success_rate": self.false_success_rate, "sr_ci": list(self.sr_ci), "spl_ci": list(self.spl_ci)}


def run_heading(tasks: int = TASKS, seed: int = SEED, navigators: Sequence[str] = AGENTS,
                errors_deg: Sequence[float] = ERRORS_DEG, noises: Sequence[str] = NOISES,
                region: Region | None = None, on_row: Callable[[HeadingRow], None] | None = None) -> list[HeadingRow]:
    """The protocol's rows (module docstring), in ``region`` (default the paper's)."""
    settings = [(noise, float(error)) for noise in noises for error in errors_deg]
    flights = fly([("paper region", region or Region())], tasks, seed, [SENSOR], settings,
                  lambda setting: GridSpec.field,
                  lambda setting, grid, sensor: NavConfig(grid=grid, sensor=sensor,
                                                          heading_error_deg=setting[1]).replace(noise=setting[0]),
                  lambda sensor, region: [(agent, None, None) for agent in navigators])
    rows = []
    for f in flights:
        m = f.run.metrics()
        sr, spl = f.run.intervals()
        row = HeadingRow(f.agent, f.setting[0], f.setting[1], len(f.run.episodes), m["sr"], m["spl"],
                         m["false_success_rate"], (sr.low, sr.high), (spl.low, spl.high))
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def matched_point_share(grid: FieldGrid, tasks: int, seed: int, errors_deg: Sequence[float],
                        config: NavConfig | None = None) -> dict[float, float]:
    """Per heading error (1σ, degrees): the expected share of the tasks whose matched point passes the success test.

    The reading is R(ε)·B (:mod:`geomagnav.envs.sensor.heading_reference`), so where it equals the target's
    signature B_t the true field is R(−ε)·B_t, and the test reads d = ‖(B_t − R(−ε)B_t) / D‖ (eq. 6, D the
    task's denominators) against ζ — wherever that point lies, and under any noise. ε is the offset plus the
    drift, normal with 1σ σ·√(1 + DRIFT_FRACTION²); the probability over ε is a quadrature on ±6σ. Tasks
    are the protocol's (``random_tasks`` of ``seed``). A vehicle that ends at its matched point succeeds with
    this probability; one that searches past it can also cross the target's band by chance, so this is what
    the field allows a navigator that trusts its reading, not a bound on every strategy.
    """
    cfg = config or NavConfig()
    starts, targets = TaskSampler(grid, *cfg.task_km).sample(np.random.default_rng(seed), tasks)
    b0, bt = grid.values(starts[:, 0], starts[:, 1]), grid.values(targets[:, 0], targets[:, 1])
    inv_d = 1.0 / np.maximum(np.abs(bt - b0), cfg.denominator_floor_nT)
    out = {}
    for error in errors_deg:
        sigma = np.radians(error) * np.hypot(1.0, DRIFT_FRACTION)
        if sigma == 0.0:
            out[float(error)] = 1.0
            continue
        u = np.linspace(-6.0, 6.0, 4001)  # ε / σ
        weight = np.exp(-0.5 * u * u)
        weight /= weight.sum()
        eps = (sigma * u)[:, None]
        x, y = bt[None, :, 0], bt[None, :, 1]
        dx = x - (x * np.cos(eps) + y * np.sin(eps))  # B_t − R(−ε)B_t, horizontal; Z is unturned
        dy = y - (-x * np.sin(eps) + y * np.cos(eps))
        d = np.hypot(dx * inv_d[None, :, 0], dy * inv_d[None, :, 1])
        out[float(error)] = float(np.mean(weight @ (d < cfg.zeta)))
    return out


def heading_markdown(rows: Sequence[HeadingRow]) -> str:
    """One table per noise: navigator × heading error, SR / SPL % (false successes %) per cell."""
    errors = sorted({r.error_deg for r in rows})
    out: list[str] = []
    for noise in dict.fromkeys(r.noise for r in rows):
        out += [f"### noise {noise}", "", "| navigator | " + " | ".join(f"{e:g}°" for e in errors) + " |",
                "|---|" + "---|" * len(errors)]
        for agent in dict.fromkeys(r.agent for r in rows):
            cells = {r.error_deg: r for r in rows if r.noise == noise and r.agent == agent}
            out.append(f"| `{agent}` | " + " | ".join(
                f"{100 * c.sr:.0f} [{100 * c.sr_ci[0]:.0f}, {100 * c.sr_ci[1]:.0f}] / {100 * c.spl:.1f} "
                f"({100 * c.false_success_rate:.0f})" if (c := cells.get(e)) else "–" for e in errors) + " |")
        out.append("")
    return "\n".join(out)


def plot_heading(rows: Sequence[HeadingRow], path: Path) -> Path:
    """SR and SPL against the heading error (log axis, 0 drawn at its left end), one panel per noise."""
    noises = list(dict.fromkeys(r.noise for r in rows))
    positive = sorted({r.error_deg for r in rows if r.error_deg > 0}) or [0.1]
    zero_at = positive[0] / 3  # where error 0 sits on the log axis
    fig, axes = plt.subplots(1, len(noises), figsize=(4.2 * len(noises), 3.6), sharey=True, squeeze=False,
                             constrained_layout=True)
    for ax, noise in zip(axes[0], noises, strict=True):
        for agent in dict.fromkeys(r.agent for r in rows):
            mine = sorted((r for r in rows if r.noise == noise and r.agent == agent), key=lambda r: r.error_deg)
            x = [r.error_deg or zero_at for r in mine]
            line, = ax.plot(x, [100 * r.sr for r in mine], "o-", label=f"{agent} SR")
            ax.plot(x, [100 * r.spl for r in mine], "s--", color=line.get_color(), alpha=0.6, label=f"{agent} SPL")
        ax.set_xscale("log")
        ax.set_xticks([zero_at, *positive], ["0", *(f"{e:g}" for e in positive)])
        ax.set_xlabel("heading error 1σ (°)")
        ax.set_title(f"noise {noise}")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("%")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    return save_figure(fig, path)


def write_heading_report(out: Path, tasks: int = TASKS, seed: int = SEED, command: str = "",
                         progress: bool = True) -> Path:
    """Run the protocol; write ``OUT/HEADING.md``, ``OUT/heading.json`` and ``OUT/figures/heading_error.png``."""
    from geomagnav.atomic import write_text_atomic

    started = time.time()

    def report(row: HeadingRow) -> None:
        if progress:
            print(f"heading: {row.agent} noise {row.noise} error {row.error_deg:g}°: SR {100 * row.sr:.0f} % "
                  f"SPL {100 * row.spl:.1f} %", flush=True)

    rows = run_heading(tasks, seed, on_row=report)
    matched = matched_point_share(FieldGrid.load(GridSpec(region=Region())), tasks, seed, ERRORS_DEG)
    figure = plot_heading(rows, out / "figures" / "heading_error.png")
    text = "\n".join([
        "# Heading-reference protocol: what the reference's error costs", "",
        f"Written by `{command or 'geomagnav reproduce --heading'}` in {(time.time() - started) / 60:.1f} min: "
        f"{tasks} random tasks (100–500 km, task and env seed {seed}) in the paper's region under the "
        "`heading-ref` sensor, the same tasks and noise at every heading error (the 1σ of a per-episode offset, "
        "with a Gauss–Markov drift of half that over 100 km). Cells: SR % [Wilson 95 %] / SPL % (false "
        "successes %). At 0° the reading is `ned`'s. `ppo-lstm` is the default `--agent ppo-lstm --sensor "
        "heading-ref` flies: the sensor's own pair `ppo-lstm-heading-ref` (the `ned` pair's clean member, a "
        "noisy member that reads the observed heading) below a stated error of 0.02°, the strapdown pair on the "
        "hull's reading (turned back by the observed heading, blind to the error) from 0.2°, per vehicle by the "
        "strapdown pair's noise gate in between (`geomagnav.agents.referenced`); `ppo` the paper-region `ned` "
        "model below 0.02°, the "
        "strapdown `ppo-strapdown` on the hull's reading from there; `kalman` flies the hull's reading; `mpsc` "
        "weighs the component across the target's horizontal field by the reference's stated error; "
        "`filter-oracle` is privileged and rotates the reading back by the true error.", "",
        f"![heading error](figures/{figure.name})", "", heading_markdown(rows),
        "### What the field allows a vehicle that trusts its reading", "",
        "A map-free vehicle cannot observe ε: its dead-reckoned track and its reading turn together. Where its "
        "reading equals the target's signature (the matched point) the true field is the signature turned back "
        "by ε. The share of these tasks whose matched point passes the success test (expected over ε, "
        "`matched_point_share`); a navigator above it succeeded by crossing the target's band on its way, "
        "not by aiming at it:", "",
        "| | " + " | ".join(f"{e:g}°" for e in matched) + " |", "|---|" + "---|" * len(matched),
        "| matched point passes, % | " + " | ".join(f"{100 * v:.1f}" for v in matched.values()) + " |", ""])
    write_text_atomic(out / "heading.json", json.dumps({"rows": [r.as_dict() for r in rows], "matched_point_share": {
        f"{e:g}": v for e, v in matched.items()}}, indent=1))
    write_text_atomic(out / "HEADING.md", text)
    return out / "HEADING.md"
