"""The world protocol (``geomagnav reproduce --world``): navigators on the held-out regions of
:mod:`geomagnav.field.world`, which no training, selection or tuning touches.

For every held-out region × sensor × noise × navigator: ``tasks`` random tasks of 100–500 km (task
seed ``seed``, env seed ``seed``), SR (Wilson 95 % interval), SPL (normal interval), false-success
rate, smoothness and heading-deviation MSE. A learned navigator runs with the model shipped for its
sensor and region (:func:`~geomagnav.agents.loading.shipped_name`: ``ppo-lstm-world`` and ``ppo-world``
under ned, ``ppo-lstm-strapdown`` and ``ppo-strapdown`` under strapdown, and under heading-ref, at the stated
error :data:`HEADING_ERROR_DEG`, the strapdown ones on the hull's reading); where none is shipped its rows
are absent. The paper-region ``ppo`` (noise-free PPO, the paper's memoryless navigator) flies beside
them under ned as a labelled reference row (:data:`REFERENCE_MODELS`); ``magnetic-filter-oracle`` is the
privileged reference of what H and Z alone locate (the strapdown navigators' information), ``map-oracle``
the privileged reference of what the field map makes reachable (:mod:`geomagnav.agents.classical.map_oracle`:
the nearest place the success test calls arrived; a ghost nearer than the target is its false success).

Every navigator flies the core field (IGRF-14) at the noises of :data:`NOISES` and the same tasks on NOAA's
WMMHR2025 — the core plus the crust to degree 133 — at those of :data:`CRUST_NOISES`: a row's ``field`` says
which. The world figures colour each held-out box by the SR of one navigator, and by the crust's cost (its SR
on IGRF less on WMMHR), on the land outline of ``global-land-mask`` (data shipped in the package; nothing is
downloaded).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.agents.loading import hull_always_deg, searches_by_default, shipped_name
from geomagnav.agents.registry import SEARCH, navigator_spec
from geomagnav.envs import NavConfig
from geomagnav.envs.displacement import displacement_classes, displacement_labels, task_displacements
from geomagnav.envs.sensor import get_sensor
from geomagnav.experiments.evaluate import Run
from geomagnav.experiments.figures import plt, save_figure
from geomagnav.field import GridSpec
from geomagnav.field.world import world_regions
from geomagnav.paper.flights import Pilot, fly

#: ``magnetic-filter-oracle`` steers on H and Z alone with their true gradients: the best the information of
#: a map-free strapdown navigator (which cannot sense the declination's gradient) allows a filter.
#: ``kalman`` reads the strapdown sensor only (its rows are absent under ``ned``). ``map-oracle`` knows the field
#: map (not the target's position): what the field makes reachable, the crust included.
AGENTS = ("ppo-lstm", "ppo", "mpsc", "kalman", "de", "filter-oracle", "magnetic-filter-oracle", "map-oracle")
#: (navigator, sensor) -> a model flown in addition to the default one, as a labelled reference row.
REFERENCE_MODELS = {("ppo", "ned"): "ppo"}
SENSORS = ("ned", "strapdown", "heading-ref")
HEADING_ERROR_DEG = 0.3
"""The stated error (1σ, degrees) a sensor with a heading reference flies at: a fibre-optic or good MEMS
reference's, at which the default flies the hull's reading everywhere
(:func:`~geomagnav.agents.loading.hull_always_deg` and over)."""
NOISES = ("none", "100", "rm3100")
CRUST_FIELD = "wmmhr"
CRUST_NOISES = ("none", "5", "100")
WORLD_TASKS = 100
WORLD_SEED = 0
KEYS = ("sr", "spl", "false_success_rate", "smoothness_mse", "heading_mse")


@dataclass(frozen=True)
class WorldRow:
    """One region × sensor × field × noise × navigator: its metrics (fractions, rad²) and 95 % intervals."""

    region: str
    sensor: str
    noise: str
    agent: str
    n_tasks: int
    metrics: dict[str, float]
    sr_ci: tuple[float, float]
    spl_ci: tuple[float, float]
    field: str = GridSpec.field
    by_displacement: dict[str, tuple[int, int]] = dataclasses.field(default_factory=dict)
    """On a crust, per class of the tasks' signature displacement (:mod:`geomagnav.envs.displacement`, nearest
    first): (tasks, successes)."""

    def as_dict(self) -> dict[str, Any]:
        split = {"by_displacement": {label: {"tasks": n, "successes": k} for label, (n, k) in
                                     self.by_displacement.items()}} if self.by_displacement else {}
        return {"region": self.region, "sensor": self.sensor, "field": self.field, "noise": self.noise,
                "agent": self.agent,
                "n_tasks": self.n_tasks, **{k: self.metrics[k] for k in KEYS},
                "sr_ci": list(self.sr_ci), "spl_ci": list(self.spl_ci), **split}


def run_world(tasks: int = WORLD_TASKS, seed: int = WORLD_SEED, navigators: Sequence[str] = AGENTS,
              sensors: Sequence[str] = SENSORS, noises: Sequence[str] = NOISES,
              regions: Sequence[str] | None = None,
              on_row: Callable[[WorldRow], None] | None = None,
              models: dict[tuple[str, str], Path] | None = None,
              crust_noises: Sequence[str] = CRUST_NOISES) -> list[WorldRow]:
    """The protocol's rows (see the module docstring): IGRF at ``noises``, WMMHR at ``crust_noises`` (empty:
    none); ``regions`` picks held-out regions by name; ``models``: (navigator, sensor) -> the card it flies
    instead of the shipped one (full mode)."""
    rows: list[WorldRow] = []
    chosen = [(n, r) for n, r in world_regions("held_out") if regions is None or n in regions]
    settings = [(GridSpec.field, n) for n in noises] + [(CRUST_FIELD, n) for n in crust_noises]
    flights = fly(chosen, tasks, seed, sensors, settings, lambda setting: setting[0],
                  lambda setting, grid, sensor: _config(grid, sensor, setting[1]),
                  lambda sensor, region: _entries(navigators, sensor, region, models or {}))
    classes: dict[str, list[str]] = {}  # per region, its tasks' displacement classes on the crust
    for f in flights:
        m = f.run.metrics()
        sr, spl_ci = f.run.intervals()
        field_model, noise = f.setting
        split = {}
        if field_model == CRUST_FIELD:
            if f.place not in classes:
                classes[f.place] = displacement_classes(task_displacements(f.grid, f.run.tasks))
            split = by_class(classes[f.place], f.run)
        row = WorldRow(f.place, f.sensor, noise, f.label, len(f.run.tasks), m, (sr.low, sr.high),
                       (spl_ci.low, spl_ci.high), field_model, split)
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def by_class(classes: Sequence[str], run: Run) -> dict[str, tuple[int, int]]:
    """(tasks, successes) of ``run`` per class of ``classes`` (one a task), in the order of the classes' labels."""
    reached = np.array([e.success for e in run.episodes])
    chosen = np.array(classes)
    return {label: (int(np.sum(chosen == label)), int(np.sum(reached[chosen == label])))
            for label in displacement_labels() if np.any(chosen == label)}


def heading_error_deg(sensor: str) -> float:
    """The stated heading error ``sensor`` flies at in the report protocols: :data:`HEADING_ERROR_DEG` for one with
    a heading reference, else 0."""
    return HEADING_ERROR_DEG if get_sensor(sensor).observes_heading else 0.0


def flown_model(agent: str, sensor: str, region: Any) -> str:
    """The shipped model a learned ``agent`` flies under ``sensor`` in ``region`` at :func:`heading_error_deg`
    (``+search`` added where the default searches: :func:`~geomagnav.agents.loading.searches_by_default`): a
    sensor that gives back another's reading is flown, from :func:`~geomagnav.agents.loading.hull_always_deg` on,
    with that reading's model (``, hull reading`` added)."""
    recovered = get_sensor(sensor).recovers
    if recovered is not None and heading_error_deg(sensor) >= hull_always_deg(region):
        return f"{shipped_name(agent, recovered, region)}, hull reading"
    return shipped_name(agent, sensor, region) + (SEARCH if searches_by_default(agent, sensor, region) else "")


def _config(grid: GridSpec, sensor: str, noise: str) -> NavConfig:
    """The env of one row: ``sensor`` at ``noise``, a heading reference's at :func:`heading_error_deg`."""
    return NavConfig(grid=grid, sensor=sensor, heading_error_deg=heading_error_deg(sensor)).replace(noise=noise)


def _entries(navigators: Sequence[str], sensor: str, region: Any, models: dict[tuple[str, str], Path]
             ) -> list[Pilot]:
    """(navigator, model, row label) of every row of one region and sensor: the default model of each
    learned navigator (named in brackets, or the card of ``models``), then its reference model, if any."""
    out: list[Pilot] = []
    for agent in navigators:
        if navigator_spec(agent).kind != "learned":
            out.append((agent, None, None))
            continue
        model = models.get((agent, sensor))
        # a card given in models (full mode's retrained one) is named by its run folder and file
        name = f"{model.parent.name}/{model.stem}" if model is not None else flown_model(agent, sensor, region)
        searching = model is not None and searches_by_default(agent, sensor, region)  # as the shipped default flies
        out.append((agent + SEARCH if searching else agent, model, f"{agent} ({name}{SEARCH if searching else ''})"))
        reference = REFERENCE_MODELS.get((agent, sensor))
        if reference is not None:
            out.append((agent, reference, f"{agent} ({reference}: paper region, reference)"))
    return out


def pooled(rows: Sequence[WorldRow]) -> dict[tuple[str, str, str, str], dict[str, float]]:
    """(sensor, field, noise, agent) -> SR, SPL and false-success rate over every region's tasks."""
    out: dict[tuple[str, str, str, str], dict[str, float]] = {}
    for key in sorted({(r.sensor, r.field, r.noise, r.agent) for r in rows}):
        group = [r for r in rows if (r.sensor, r.field, r.noise, r.agent) == key]
        n = sum(r.n_tasks for r in group)
        out[key] = {k: sum(r.metrics[k] * r.n_tasks for r in group) / n for k in ("sr", "spl", "false_success_rate")}
    return out


def world_markdown(rows: Sequence[WorldRow]) -> str:
    """The per-region table (SR / SPL %, false successes %) and the pooled one, by sensor and noise."""
    lines = ["| region | sensor | field | noise | navigator | SR % [95 %] | SPL % [95 %] | false % | smooth. MSE | "
             "heading MSE |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m = r.metrics
        lines.append(f"| {r.region} | {r.sensor} | {r.field} | {r.noise} | `{r.agent}` | {100 * m['sr']:.0f} "
                     f"[{100 * r.sr_ci[0]:.0f}, {100 * r.sr_ci[1]:.0f}] | {100 * m['spl']:.1f} "
                     f"[{100 * r.spl_ci[0]:.1f}, {100 * r.spl_ci[1]:.1f}] | {100 * m['false_success_rate']:.0f} | "
                     f"{m['smoothness_mse']:.3f} | {m['heading_mse']:.3f} |")
    lines += ["", "| sensor | field | noise | navigator | pooled SR % | pooled SPL % | false % |",
              "|---|---|---|---|---|---|---|"]
    for (sensor, field, noise, agent), m in pooled(rows).items():
        lines.append(f"| {sensor} | {field} | {noise} | `{agent}` | {100 * m['sr']:.1f} | {100 * m['spl']:.1f} | "
                     f"{100 * m['false_success_rate']:.1f} |")
    return "\n".join(lines)


def displacement_markdown(rows: Sequence[WorldRow]) -> str:
    """SR % pooled over the regions by class of the signature displacement, per sensor, noise and navigator on
    the crust (the tasks of each class in brackets: every row flies the same tasks)."""
    crust = [r for r in rows if r.by_displacement]
    if not crust:
        return ""
    labels = [label for label in displacement_labels() if any(label in r.by_displacement for r in crust)]
    pooled_split: dict[tuple[str, str, str], dict[str, list[int]]] = {}
    for r in crust:
        split = pooled_split.setdefault((r.sensor, r.noise, r.agent), {label: [0, 0] for label in labels})
        for label, (n, k) in r.by_displacement.items():
            split[label][0] += n
            split[label][1] += k
    tasks = next(iter(pooled_split.values()))
    lines = [f"| sensor | noise | navigator | {' | '.join(f'{lb} ({tasks[lb][0]})' for lb in labels)} |",
             "|---|---|---|" + "---|" * len(labels)]
    for (sensor, noise, agent), split in pooled_split.items():
        cells = [f"{100 * k / n:.1f}" if n else "—" for n, k in split.values()]
        lines.append(f"| {sensor} | {noise} | `{agent}` | {' | '.join(cells)} |")
    return "\n".join(lines)


def plot_world(rows: Sequence[WorldRow], agent: str, sensor: str, noise: str, path: Path,
               field: str = GridSpec.field) -> Path:
    """The held-out boxes coloured by ``agent``'s SR (one sensor, field and noise), on the land outline."""
    sr = {r.region: 100 * r.metrics["sr"] for r in rows if (r.agent, r.sensor, r.field, r.noise) == (
        agent, sensor, field, noise)}
    return _world_map(sr, "RdYlGn", (0.0, 100.0), "success rate %", "{:.0f} %",
                      f"{agent}, {sensor} sensor, {field}, noise {noise}", path)


def crust_cost(rows: Sequence[WorldRow], agent: str, sensor: str, noise: str) -> dict[str, float]:
    """Per held-out region, ``agent``'s SR on IGRF less its SR on the same tasks under the crust (points)."""
    sr = {(r.region, r.field): 100 * r.metrics["sr"] for r in rows if (r.agent, r.sensor, r.noise) == (
        agent, sensor, noise)}
    return {region: sr[(region, GridSpec.field)] - sr[(region, CRUST_FIELD)]
            for region, field in sr if field == CRUST_FIELD and (region, GridSpec.field) in sr}


def plot_crust_cost(rows: Sequence[WorldRow], agent: str, sensor: str, noise: str, path: Path) -> Path:
    """The held-out boxes coloured by the crust's cost to ``agent`` (:func:`crust_cost`), on the land outline."""
    return _world_map(crust_cost(rows, agent, sensor, noise), "RdYlGn_r", (0.0, 30.0),
                      "SR on IGRF-14 less SR on WMMHR (points)", "{:+.0f}",
                      f"the crust's cost to {agent}, {sensor} sensor, noise {noise}", path)


def _world_map(values: dict[str, float], cmap_name: str, limits: tuple[float, float], label: str, fmt: str,
               title: str, path: Path) -> Path:
    """The held-out boxes coloured by ``values`` (per region name) within ``limits``, the training regions
    dotted, on the land outline."""
    from global_land_mask import globe  # its land mask ships with the package

    lon, lat = np.meshgrid(np.arange(-180, 180.5, 0.5), np.arange(-80, 80.5, 0.5))
    fig, ax = plt.subplots(figsize=(12, 5.6), constrained_layout=True)
    ax.contour(lon, lat, globe.is_land(lat, lon).astype(float), levels=[0.5], colors="0.45", linewidths=0.6)
    cmap, norm = plt.get_cmap(cmap_name), plt.Normalize(*limits)
    boxes = dict(world_regions("held_out"))
    for _, region in world_regions("train"):
        ax.add_patch(plt.Rectangle((region.lon_min, region.lat_min), region.lon_max - region.lon_min,
                                   region.lat_max - region.lat_min, fill=False, ec="0.6", lw=0.6, ls=":"))
    for name, value in values.items():
        box = boxes[name]
        ax.add_patch(plt.Rectangle((box.lon_min, box.lat_min), box.lon_max - box.lon_min, box.lat_max - box.lat_min,
                                   color=cmap(norm(value)), alpha=0.85, ec="k", lw=0.8))
        ax.text(box.lon_min + 5, box.lat_max + 1.5, f"{name}\n{fmt.format(value)}", ha="center", va="bottom",
                fontsize=7)
    fig.colorbar(plt.cm.ScalarMappable(cmap=cmap, norm=norm), ax=ax, shrink=0.8, label=label)
    ax.set_xlim(-180, 180)
    ax.set_ylim(-75, 80)
    ax.set_aspect("equal")
    ax.set_xlabel("longitude (°)")
    ax.set_ylabel("latitude (°)")
    ax.set_title(f"{title}: held-out regions (filled), training regions (dotted)")
    return save_figure(fig, path)


#: The world navigators of each (navigator, sensor), which full mode trains again from their cards.
WORLD_MODELS = {("ppo-lstm", "ned"): "ppo-lstm-world", ("ppo-lstm", "strapdown"): "ppo-lstm-strapdown",
                ("ppo", "ned"): "ppo-world", ("ppo", "strapdown"): "ppo-strapdown"}


def write_world_report(out: Path, tasks: int = WORLD_TASKS, seed: int = WORLD_SEED, command: str = "",
                       progress: bool = True, quick: bool = True, navigators: Sequence[str] = AGENTS) -> Path:
    """Run the protocol and write ``OUT/WORLD.md``, ``OUT/world.json`` and ``OUT/figures/world_*.png``;
    without ``quick`` the world navigators are first trained again from their cards into ``OUT/train/``
    (~10 min each here; an interrupted run picks up what it finds there) and those fly."""
    import json
    import time

    from geomagnav.atomic import write_text_atomic

    started = time.time()

    def report(row: WorldRow) -> None:
        if progress:
            print(f"world: {row.region} {row.sensor} {row.noise} {row.agent}: SR {100 * row.metrics['sr']:.0f} % "
                  f"SPL {100 * row.metrics['spl']:.1f} %", flush=True)

    models = None
    if not quick:
        from geomagnav.agents.loading import shipped_model
        from geomagnav.paper.reproduce import retrain_card

        models = {}
        for key, name in WORLD_MODELS.items():
            card = shipped_model(name)
            assert card is not None, f"{name} is shipped with the package"
            models[key] = retrain_card(card, out / "train", progress)
        # at HEADING_ERROR_DEG (from hull_always_deg on) the default flies the reading a sensor gives back with
        # that reading's model: the retrained one
        for sensor in SENSORS:
            recovered = get_sensor(sensor).recovers
            for (agent, of), card in list(models.items()):
                if recovered is not None and of == recovered:
                    models[(agent, sensor)] = card
    rows = run_world(tasks, seed, navigators, on_row=report, models=models)
    figures = []
    for sensor in SENSORS:
        agent = next((r.agent for r in rows if r.sensor == sensor and r.agent.startswith("ppo-lstm")), "mpsc")
        figures.append(plot_world(rows, agent, sensor, "100", out / "figures" / f"world_{sensor}.png"))
        figures.append(plot_crust_cost(rows, agent, sensor, "none", out / "figures" / f"crust_{sensor}.png"))
    text = "\n".join([
        "# World protocol: the held-out regions", "",
        f"Written by `{command or 'geomagnav reproduce --world'}` in {(time.time() - started) / 60:.1f} min: "
        f"{tasks} random tasks (100–500 km, task and env seed {seed}) in each of the "
        f"{len(world_regions('held_out'))} held-out regions of `geomagnav.field.world`, which no training, "
        f"selection or tuning touches, under the {', '.join(f'`{s}`' for s in SENSORS)} sensors (a heading "
        f"reference at a stated error of {HEADING_ERROR_DEG:g}°), on IGRF-14 (noise {', '.join(NOISES)}) and the "
        f"same tasks on WMMHR2025, the core plus the crust (noise {', '.join(CRUST_NOISES)}). SR with its Wilson "
        "95 % interval, "
        "SPL with its normal interval; "
        "false successes; smoothness and heading-deviation MSE (rad²). A learned navigator runs with the "
        "model `--agent ppo-lstm` picks for the sensor and region (named in brackets); `*-oracle` rows are "
        "privileged references.", "",
        *[f"![{p.stem}](figures/{p.name})" for p in figures], "", world_markdown(rows), "",
        "SR % on the crust by how far it moves the task's signature from where the core field alone reads it "
        "(`geomagnav.envs.displacement`; pooled over the regions, the tasks of each class in brackets):", "",
        displacement_markdown(rows), ""])
    write_text_atomic(out / "world.json", json.dumps([r.as_dict() for r in rows], indent=1))
    write_text_atomic(out / "WORLD.md", text)
    return out / "WORLD.md"
