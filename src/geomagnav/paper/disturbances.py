"""The disturbance protocol (``geomagnav reproduce --disturbances``): the shipped navigators on a field
with a crust and a time, and a magnetometer with a bias.

Every navigator ``--agent`` names by default (:data:`AGENTS`: the learned ones with the model they pick
for the sensor and region, the classical ones, ``filter-oracle`` and ``magnetic-filter-oracle`` as the
privileged references) × field (``igrf14``, ``wmmhr``) × external variation (``none``, ``quiet``,
``storm``) × hard-iron bias (none, 200 nT on every axis, 200 nT on the horizontal axes alone) × sensor (a
heading reference at the world protocol's stated error),
at 100 nT of white noise, and each field also noise-free and at 5 nT without external variation or bias
(:data:`CLEAN_NOISES`: what the crust costs a clean sensor), in the paper's region and in the held-out regions of
:mod:`geomagnav.field.world` (which no training, selection or tuning touches): ``tasks`` random tasks
of 100–500 km per region (task and env seed ``seed``; the same tasks under every condition), SR, SPL,
false-success rate and the median final error, per region and pooled over the held-out regions. Under
the strapdown sensor the default learned navigator and MPSC also fly calibrating their hard iron in
flight (:data:`CALIBRATED`, ``+hard-iron``: :mod:`geomagnav.agents.calibrated`), which the horizontal
bias is for: the vertical one no level vehicle can observe.

What a disturbance changes is the measurement alone (docs/environment.md, Disturbances): the target's
signature is the static field at the target and the arrival test reads the static field along the
step, so the false-success rate counts what a disturbance makes a navigator *declare* falsely, and the
final error what it costs in distance.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.agents.registry import HARD_IRON, navigator_spec
from geomagnav.envs import NavConfig
from geomagnav.envs.sensor import get_sensor
from geomagnav.field import GridSpec, Region
from geomagnav.field.world import world_regions
from geomagnav.paper.flights import fly
from geomagnav.paper.world import (  # the world protocol's navigators and heading error
    AGENTS,
    HEADING_ERROR_DEG,
    flown_model,
    heading_error_deg,
)

SENSORS = ("ned", "strapdown", "heading-ref")
"""Every sensor; a heading reference at the world protocol's stated error
(:data:`~geomagnav.paper.world.HEADING_ERROR_DEG`)."""
FIELDS = ("igrf14", "wmmhr")
EXTERNALS = ("none", "quiet", "storm")
BIASES_NT = ((0.0, 0.0, 0.0), (200.0, 200.0, 200.0), (200.0, 200.0, 0.0))  # forward/north, right/east, down
CALIBRATED = ("ppo-lstm", "mpsc")
"""Flown under the strapdown sensor also as ``NAME+hard-iron``."""
NOISE = "100"
CLEAN_NOISES = ("none", "5")
"""The noises each field is also flown at, without external variation or bias."""
TASKS = 100
SEED = 0
PAPER = "paper region"


@dataclass(frozen=True)
class Condition:
    """One disturbance setting: the field model, the external variation, the bias (nT on each sensor axis) and
    the white noise (a ``--noise`` spec)."""

    field: str
    external: str
    bias_nT: tuple[float, float, float]
    noise: str = NOISE

    @property
    def bias_label(self) -> str:
        """``0``, ``200`` (every axis) or ``200/200/0`` (per axis)."""
        return f"{self.bias_nT[0]:g}" if len(set(self.bias_nT)) == 1 else "/".join(f"{b:g}" for b in self.bias_nT)

    @property
    def label(self) -> str:
        return f"{self.field}, {self.external}, bias {self.bias_label} nT, noise {self.noise}"

    def config(self, grid: GridSpec, sensor: str) -> NavConfig:
        """The env of this condition on ``grid``'s region."""
        return NavConfig(grid=grid, sensor=sensor, heading_error_deg=heading_error_deg(sensor), external=self.external,
                         bias_nT=self.bias_nT).replace(noise=self.noise)


CONDITIONS = (tuple(Condition(f, e, b) for f, e, b in itertools.product(FIELDS, EXTERNALS, BIASES_NT))
              + tuple(Condition(f, "none", BIASES_NT[0], n) for f, n in itertools.product(FIELDS, CLEAN_NOISES)))


@dataclass(frozen=True)
class DisturbanceRow:
    """One region × sensor × condition × navigator: SR, SPL, false-success rate (fractions) and the
    final errors of its tasks (km)."""

    region: str
    sensor: str
    condition: Condition
    agent: str
    model: str | None
    """The shipped model a learned navigator flew (None: a classical one)."""
    sr: float
    spl: float
    false_success_rate: float
    final_errors_km: tuple[float, ...] = field(repr=False)

    @property
    def n_tasks(self) -> int:
        return len(self.final_errors_km)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DisturbanceRow:
        """The row of its :meth:`as_dict` (a report's ``disturbances.json``)."""
        condition = Condition(d["field"], d["external"], tuple(float(b) for b in d["bias_nT"]),  # type: ignore[arg-type]
                              d.get("noise", NOISE))
        return cls(d["region"], d["sensor"], condition, d["agent"], d["model"], d["sr"], d["spl"],
                   d["false_success_rate"], tuple(d["final_errors_km"]))

    def as_dict(self) -> dict[str, Any]:
        return {"region": self.region, "sensor": self.sensor, "field": self.condition.field,
                "external": self.condition.external, "bias_nT": list(self.condition.bias_nT),
                "noise": self.condition.noise, "agent": self.agent,
                "model": self.model,
                "n_tasks": self.n_tasks, "sr": self.sr, "spl": self.spl,
                "false_success_rate": self.false_success_rate,
                "final_error_km_median": float(np.median(self.final_errors_km)),
                "final_errors_km": list(self.final_errors_km)}


def regions(held_out: Sequence[str] | None = None, paper: bool = True) -> list[tuple[str, Region]]:
    """The paper's region (first, if ``paper``) and the held-out regions (``held_out``: by name; None: all)."""
    chosen = [(n, r) for n, r in world_regions("held_out") if held_out is None or n in held_out]
    return ([(PAPER, Region())] if paper else []) + chosen


def run_disturbances(tasks: int = TASKS, seed: int = SEED, navigators: Sequence[str] = AGENTS,
                     sensors: Sequence[str] = SENSORS, conditions: Sequence[Condition] = CONDITIONS,
                     places: Sequence[tuple[str, Region]] | None = None, calibrated: Sequence[str] = CALIBRATED,
                     on_row: Callable[[DisturbanceRow], None] | None = None) -> list[DisturbanceRow]:
    """The protocol's rows (module docstring); ``places``: (name, region) pairs (default :func:`regions`);
    ``calibrated``: navigators flown under the strapdown sensor also as ``NAME+hard-iron``."""
    rows: list[DisturbanceRow] = []

    def pilots(sensor: str, region: Region) -> list[tuple[str, None, str]]:
        names = [*navigators, *(f"{a}{HARD_IRON}" for a in calibrated if get_sensor(sensor).body_frame)]
        return [(name, None, name) for name in names]

    flights = fly(places if places is not None else regions(), tasks, seed, sensors, conditions,
                  lambda c: c.field, lambda c, grid, sensor: c.config(grid, sensor), pilots)
    for f in flights:
        spec = navigator_spec(f.agent)  # ppo-lstm+hard-iron flies ppo-lstm's model
        model = flown_model(spec.name, f.sensor, f.region) if spec.kind == "learned" else None
        m = f.run.metrics()
        row = DisturbanceRow(f.place, f.sensor, f.setting, f.label, model, m["sr"], m["spl"], m["false_success_rate"],
                             tuple(float(e.final_error_km) for e in f.run.episodes))
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def summary(rows: Sequence[DisturbanceRow]) -> dict[str, float]:
    """SR, SPL, false-success rate (task-weighted) and the median final error over all tasks of ``rows``."""
    n = sum(r.n_tasks for r in rows)
    out = {k: sum(getattr(r, k) * r.n_tasks for r in rows) / n for k in ("sr", "spl", "false_success_rate")}
    out["final_error_km_median"] = float(np.median(np.concatenate([r.final_errors_km for r in rows])))
    out["n_tasks"] = n
    return out


def _cell(m: dict[str, float] | None) -> str:
    if m is None:
        return "– | – | – | –"
    return (f"{100 * m['sr']:.1f} | {100 * m['spl']:.1f} | {100 * m['false_success_rate']:.1f} | "
            f"{m['final_error_km_median']:.1f}")


def disturbance_markdown(rows: Sequence[DisturbanceRow]) -> str:
    """One table per sensor: navigator × condition, the paper's region beside the held-out regions pooled
    (SR %, SPL %, false successes %, median final error km)."""
    out: list[str] = []
    for sensor in dict.fromkeys(r.sensor for r in rows):
        out += [f"### {sensor} sensor", "",
                "| navigator | field | external | bias nT | noise | paper SR % | SPL % | false % | median error km | "
                "held-out SR % | SPL % | false % | median error km |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        mine = [r for r in rows if r.sensor == sensor]
        for agent in dict.fromkeys(r.agent for r in mine):
            for c in dict.fromkeys(r.condition for r in mine if r.agent == agent):
                group = [r for r in mine if r.agent == agent and r.condition == c]
                paper = [r for r in group if r.region == PAPER]
                held = [r for r in group if r.region != PAPER]
                models = " / ".join(dict.fromkeys(r.model for r in group if r.model))
                name = f"`{agent}` ({models})" if models else f"`{agent}`"
                out.append(f"| {name} | {c.field} | {c.external} | {c.bias_label} | {c.noise} | "
                           f"{_cell(summary(paper) if paper else None)} | {_cell(summary(held) if held else None)} |")
        out.append("")
    return "\n".join(out)


def write_disturbance_report(out: Path, tasks: int = TASKS, seed: int = SEED, command: str = "",
                             progress: bool = True) -> Path:
    """Run the protocol with the shipped models; write ``OUT/DISTURBANCES.md`` and ``OUT/disturbances.json``."""
    import json

    from geomagnav.atomic import write_text_atomic

    started = time.time()

    def report(row: DisturbanceRow) -> None:
        if progress:
            print(f"disturbances: {row.region} {row.sensor} {row.condition.label} {row.agent}: "
                  f"SR {100 * row.sr:.0f} % SPL {100 * row.spl:.1f} %", flush=True)

    rows = run_disturbances(tasks, seed, on_row=report)
    write_text_atomic(out / "disturbances.json", json.dumps([r.as_dict() for r in rows]))
    write_text_atomic(out / "DISTURBANCES.md", disturbance_report(rows, tasks, seed, command,
                                                                  (time.time() - started) / 60))
    return out / "DISTURBANCES.md"


def disturbance_report(rows: Sequence[DisturbanceRow], tasks: int, seed: int, command: str, minutes: float) -> str:
    """The Markdown report of ``rows`` (measured by ``command`` in ``minutes``)."""
    held = len(world_regions("held_out"))
    clean = " and ".join(CLEAN_NOISES)
    return "\n".join([
        "# Disturbance protocol: a crust, a time and a biased magnetometer", "",
        f"Written by `{command or 'geomagnav reproduce --disturbances'}` in {minutes:.1f} min: {tasks} random "
        f"tasks (100–500 km, task and env seed {seed}) in the paper's region and in each of the {held} held-out "
        f"regions of `geomagnav.field.world`, the same tasks under every condition, at {NOISE} nT of white noise, "
        f"and each field also at {clean} (nT) without external variation or bias (the `noise` column). Fields: "
        f"`igrf14` (the core field, the paper's) and `wmmhr` (NOAA's WMMHR2025, core and crust to degree 133). "
        f"External variation: none, a quiet day's (Sq) or a storm, over the task's hours at 2 m/s. Bias: a hard-"
        f"iron offset of 200 nT on every sensor axis (`200`) or on the two horizontal ones alone (`200/200/0`: "
        f"forward, right, down under strapdown and heading-ref, whose magnetometers are the hull's), its signs "
        f"drawn per episode. `heading-ref` flies a heading reference at a stated error of {HEADING_ERROR_DEG:g}°. "
        f"`+hard-iron` rows (strapdown) "
        f"calibrate the horizontal hard iron in flight after a 9 km compass swing (`geomagnav.agents.calibrated`);"
        f" a vertical bias no level vehicle can observe. The target's signature and the arrival test are the "
        f"static field's; disturbances enter only the measurement (docs/environment.md). A learned navigator flies"
        f" the model `--agent` picks for the sensor and region (in brackets: the paper region's / the held-out "
        f"regions' where they differ); `*-oracle` rows are privileged references.", "",
        disturbance_markdown(rows)])
