"""`geomagnav reproduce`: every protocol of the paper into one ``REPORT.md``.

| protocol | navigators | tasks | noise |
|---|---|---|---|
| Table 2 | ppo-lstm, ppo, mpsc, de + ppo-lstm-noisefree, mpsc-oracle, filter-oracle | 300 random × K | none, 100 nT |
| Table 3 | ppo-lstm, ppo, mpsc, de | six spanning tasks (``data/table3_tasks.json``) × K seeds | 100 nT |
| Figure 5 | IGRF-14 F, X, Y, Z maps, the six cities | | |
| Figure 6 | ppo, ppo-lstm-noisefree, ppo-lstm: training logs | | |
| Figure 7 | ppo-lstm, ppo, ppo-lstm-noisefree | the three city pairs | none |
| Figure 10 | ppo-lstm, ppo, mpsc, de | the six spanning tasks, seed 0 | 100 nT |
| Figure 12 | ppo-lstm (fast path and torch), ppo | Luanda→Lobito × 200 (env seeds 0..199) | none |

Written under ``OUT``: ``REPORT.md`` (:mod:`.report`), ``report.json``, ``figures/*.png`` and the
``evaluate`` JSON of every Table 2 run in ``table2/``.

Seed s means the random tasks of seed s *and* env seed s (initial headings, noise draws): seed 0
is exactly the Table 2 protocol quoted in the model cards. Intervals (:mod:`.stats`): Wilson
for SR and normal for SPL over all K × 300 tasks; Student t over the K per-seed values.

``--quick`` evaluates the models shipped with the package and draws Figure 6 from their shipped
training logs. Without it, every learned model is first trained again from its card's recipe
(:class:`~geomagnav.experiments.recipe.Recipe`) into ``OUT/train/`` — a run that is interrupted picks up the
finished models and the checkpoints it finds there.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator
from geomagnav.agents.card_schema import migrate
from geomagnav.agents.gated import NoiseGatedNavigator
from geomagnav.agents.loading import shipped_model
from geomagnav.agents.registry import make_navigator
from geomagnav.atomic import write_text_atomic
from geomagnav.envs import NavConfig, Task
from geomagnav.envs.tasks import CITY_PAIRS, load_task_file, place_task, random_tasks
from geomagnav.experiments.evaluate import Run, run_json, run_tasks
from geomagnav.experiments.figures import plot_field_maps, plot_trajectory_panels, plt, save_figure, trajectory_panels
from geomagnav.experiments.metrics import Episode, summarize
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.stats import mean_interval, t_interval, wilson_interval
from geomagnav.experiments.trainers import train_recipe
from geomagnav.field import FieldGrid
from geomagnav.paper import protocols
from geomagnav.paper.protocols import DECISION_S, DECISION_TASK, NOISES, TABLE3_KEYS
from geomagnav.paper.report import report_markdown
from geomagnav.paper.reproduction import ReproduceOptions, Reproduction


@dataclass(frozen=True)
class Entry:
    """A navigator of the report: its label, the ``--agent`` it is, and the shipped model it loads."""

    label: str
    agent: str
    model: str | None = None

    @property
    def learned(self) -> bool:
        return self.agent in ("ppo", "ppo-lstm")


PAPER_NAVIGATORS = (Entry("ppo-lstm", "ppo-lstm"), Entry("ppo", "ppo"), Entry("mpsc", "mpsc"), Entry("de", "de"))
REFERENCES = (Entry("ppo-lstm-noisefree", "ppo-lstm", "ppo-lstm-noisefree"), Entry("mpsc-oracle", "mpsc-oracle"),
              Entry("filter-oracle", "filter-oracle"))

UNIT = (0.0, 1.0)  # the range of SR and SPL, to clip their intervals


def table3_tasks_file() -> Path:
    return Path(str(resources.files("geomagnav.data").joinpath("table3_tasks.json")))


# ----------------------------------------------------------------------------- models
def card_recipe(card: dict[str, Any]) -> Recipe:
    """The recipe a migrated model card was trained from (its ``"recipe"``: :meth:`Recipe.from_card`)."""
    return Recipe.from_card(card)


def retrain(entry: Entry, out: Path, progress: bool = True) -> Path:
    """Train ``entry``'s shipped model again from its card's recipe; returns the new card."""
    source = shipped_model(entry.model or entry.agent)
    if source is None:
        raise ValueError(f"no shipped {entry.label} model whose recipe could be retrained")
    return retrain_card(source, out / "train", progress)


def retrain_card(source: Path, train: Path, progress: bool = True) -> Path:
    """Train the model of card ``source`` again into ``train/NAME`` (NAME = the card's file name), from
    nothing: a noise-gated pair retrains its members (each once, however many pairs or entries share
    it) and its card is ``train/NAME.json``; a PPO run started from a shipped model (``train --init
    NAME``) first retrains that model the same way and starts from the retrained one (one started from a
    card's path starts from that card as it is)."""
    card = migrate(json.loads(source.read_text()), source)
    run = train / source.stem
    # a pair's card lies in train/, beside its members' run folders: a card's members must lie inside
    # its own folder (geomagnav.agents.loading)
    done = train / f"{source.stem}.json" if "members" in card else run / f"{card['algorithm']}.json"
    if done.exists():
        return done  # finished by an earlier, interrupted reproduce, or shared with another entry
    if "members" in card:
        members = {role: retrain_card(source.parent / file, train, progress) for role, file in card["members"].items()}
        pair = {k: v for k, v in card.items() if k not in ("evaluation", "members")}
        pair["members"] = {role: f"{path.parent.name}/{path.name}" for role, path in members.items()}
        write_text_atomic(done, json.dumps(pair, indent=1))
        return done
    recipe = card_recipe(card)
    first = shipped_model(recipe.init) if recipe.init is not None else None
    if first is not None:  # train --init NAME: NAME retrained first
        recipe = replace(recipe, init=str(retrain_card(first, train, progress)))
    icfg = recipe.imitation
    lead = shipped_model(icfg.lead) if icfg is not None and icfg.lead else None
    if icfg is not None and lead is not None:  # train --lead NAME: NAME retrained first, as --init NAME
        recipe = replace(recipe, imitation=replace(icfg, lead=str(retrain_card(lead, train, progress))))
    # an interrupted DAgger or PPO-LSTM run goes on from its checkpoint (an SB3 PPO run writes none: it restarts)
    checkpoint = run / ("imitation.pt" if icfg is not None else "checkpoint.pt")
    return train_recipe(recipe, run, resume=checkpoint.exists(), progress=progress)


def _navigator(entry: Entry, models: dict[str, str], seed: int) -> Navigator:
    navigator = make_navigator(entry.agent, models.get(entry.label, entry.model), seed=seed)
    navigator.name = entry.label
    return navigator


def _available(entries: tuple[Entry, ...], models: dict[str, str]) -> list[Entry]:
    return [e for e in entries if not e.learned or e.label in models or shipped_model(e.model or e.agent)]


# ---------------------------------------------------------------------------- protocols
def run_table2(rep: Reproduction, grid: FieldGrid, entries: list[Entry]) -> None:
    """SR and SPL on K seeded sets of random tasks, without and with 100 nT noise."""
    opts = rep.options
    out = opts.out / "table2"
    for entry in entries:
        rep.table2[entry.label] = {}
        for noise in NOISES:
            config = NavConfig().replace(noise=noise)
            per_seed, success, spl = [], [], []
            for seed in range(opts.seeds):
                tasks = random_tasks(grid, opts.tasks, seed=seed)
                run = run_tasks(_navigator(entry, rep.models, seed), tasks, config, grid, seed=seed,
                                progress=opts.progress, label=f"table 2: {entry.label} noise={noise} seed={seed}")
                doc = run_json(run, grid, config, rep.models.get(entry.label, entry.model), seed)
                write_text_atomic(out / f"evaluate-{entry.label}-noise-{noise}-seed{seed}.json", json.dumps(doc))
                per_seed.append({k: v for k, v in doc.items() if k != "episodes" and not isinstance(v, dict)})
                success += [ep.success for ep in run.episodes]
                spl += [ep.spl for ep in run.episodes]
            rep.table2[entry.label][noise] = {
                "reference": entry in REFERENCES,
                "sr": wilson_interval(int(np.sum(success)), len(success)).as_dict(),
                "spl": mean_interval(spl, UNIT).as_dict(),
                "sr_over_seeds": t_interval([s["sr"] for s in per_seed], UNIT).as_dict(),
                "spl_over_seeds": t_interval([s["spl"] for s in per_seed], UNIT).as_dict(),
                "false_success_rate": float(np.mean([s["false_success_rate"] for s in per_seed])),
                "final_error_km_median": float(np.median([s["final_error_km_median"] for s in per_seed])),
                "decision_time_s_median": float(np.median([s["decision_time_s_median"] for s in per_seed])),
                "per_seed": per_seed,
            }
        print(f"table 2: {entry.label}: SR {100 * rep.table2[entry.label]['none']['sr']['value']:.1f} % "
              f"without noise, {100 * rep.table2[entry.label]['100']['sr']['value']:.1f} % at 100 nT", flush=True)


def run_table3(rep: Reproduction, grid: FieldGrid, entries: list[Entry], tasks: list[Task]) -> dict[str, Run]:
    """Smoothness and heading deviation on the six spanning tasks with 100 nT noise, K seeds.

    Returns the seed-0 runs for Figure 10."""
    opts = rep.options
    config = NavConfig().replace(noise="100")
    first: dict[str, Run] = {}
    per_task: dict[str, list[dict[str, float]]] = {}
    average: dict[str, dict[str, Any]] = {}
    for entry in entries:
        episodes: list[list[Episode]] = [[] for _ in tasks]  # per task, one episode per seed
        for seed in range(opts.seeds):
            run = run_tasks(_navigator(entry, rep.models, seed), tasks, config, grid, seed=seed,
                            progress=opts.progress, label=f"table 3: {entry.label} seed={seed}")
            first.setdefault(entry.label, run)
            for i, ep in enumerate(run.episodes):
                episodes[i].append(ep)
        per_task[entry.label] = []
        for eps in episodes:
            m = summarize(eps)
            per_task[entry.label].append({**{k: m[k] for k in TABLE3_KEYS}, "sr": m["sr"]})
        flat = [summarize([ep]) for eps in episodes for ep in eps]
        average[entry.label] = {k: mean_interval([m[k] for m in flat]).as_dict() for k in TABLE3_KEYS}
        average[entry.label]["sr"] = float(np.mean([m["sr"] for m in flat]))
    rep.table3 = {"tasks": [t.as_dict() for t in tasks], "noise": config.noise.as_dict(), "seeds": opts.seeds,
                  "per_task": per_task, "average": average}
    print("table 3: done", flush=True)
    return first


def measure_decision_times(rep: Reproduction, grid: FieldGrid) -> None:
    """Per-decision wall time of single-vehicle episodes on one identical task (Figure 12)."""
    import torch

    torch.set_num_threads(1)  # one core, like an embedded computer's navigation process
    task = place_task(grid.region, *DECISION_TASK)
    variants: list[tuple[str, Entry, bool]] = [("ppo-lstm (fast path)", Entry("ppo-lstm", "ppo-lstm"), False),
                                               ("ppo-lstm (torch)", Entry("ppo-lstm", "ppo-lstm"), True),
                                               ("ppo (fast path)", Entry("ppo", "ppo"), False),
                                               ("ppo (SB3 policy)", Entry("ppo", "ppo"), True)]
    for name, entry, use_torch in variants:
        if entry not in _available((entry,), rep.models):
            continue
        navigator = _navigator(entry, rep.models, 0)
        if use_torch:  # the same navigator, its policies run by torch instead of the compiled actors
            members = navigator.members if isinstance(navigator, NoiseGatedNavigator) else [navigator]
            if not all(hasattr(getattr(m, "policy", None), "torch_agent") for m in members):
                continue
            for member in members:
                member.policy = member.policy.torch_agent
        times: list[float] = []
        for seed in range(rep.options.decision_tasks):
            times += run_tasks(navigator, [task], NavConfig(), grid, seed=seed, progress=False).decision_times_s
        rep.decision_us[name] = [1e6 * t for t in times]
    print("figure 12: done", flush=True)


# ------------------------------------------------------------------------------- figures
def plot_decision_times(decision_us: dict[str, list[float]], tasks: int, path: Path) -> Path:
    """Paper Figure 12: distribution of single-vehicle decision times (box plot, log scale)."""
    fig, ax = plt.subplots(figsize=(8, 4.8), constrained_layout=True)
    names = list(decision_us)
    ax.boxplot([decision_us[n] for n in names], showfliers=False, widths=0.5)
    ax.set_xticks(range(1, len(names) + 1), names, fontsize=9)
    ax.set_yscale("log")
    for label, seconds in DECISION_S.items():
        ax.axhline(seconds * 1e6, color="grey", linestyle="--", linewidth=1)
        ax.annotate(f"paper median, {label}: {seconds * 1e3:g} ms", (0.52, seconds * 1e6), xytext=(0, 3),
                    textcoords="offset points", fontsize=8, color="dimgrey")
    for i, n in enumerate(names, start=1):
        ax.annotate(f"median {np.median(decision_us[n]):.0f} µs", (i + 0.27, np.median(decision_us[n])),
                    fontsize=8, va="center")
    ax.set_ylabel("decision time per step (µs, log scale)")
    ax.set_title(f"Decision time of one vehicle, {tasks} identical {DECISION_TASK[0]}→{DECISION_TASK[1]} tasks, "
                 "this machine (1 core)", fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    return save_figure(fig, path)


def draw_figures(rep: Reproduction, grid: FieldGrid, city_runs: dict[str, Run], six_runs: dict[str, Run]) -> None:
    from geomagnav.experiments.train import plot_training_curves

    figures = rep.options.out / "figures"
    rep.figures["fig5"] = str(plot_field_maps(grid, figures / "fig5_field.png"))
    logs: dict[str, Path] = {}
    cards = [(label, Path(rep.models[label])) for label in ("ppo", "ppo-lstm-noisefree", "ppo-lstm")
             if label in rep.models]
    for label, card in cards:
        members = json.loads(card.read_text()).get("members", {})  # a pair: its members' curves
        cards += [(f"{label} ({role} member)", card.parent / file) for role, file in members.items()]
    for label, card in cards:
        # quick: the log shipped beside the model; full: the episodes.csv of this run's training
        name = json.loads(card.read_text()).get("training_log", "") if rep.options.quick else "episodes.csv"
        log = card.with_name(str(name)) if name else None
        if log is not None and log.is_file() and log.resolve() not in {p.resolve() for p in logs.values()}:
            logs[label] = log
    if logs:
        rep.figures["fig6"] = str(plot_training_curves(logs, figures / "fig6_training.png"))
    names = [f"{a} → {b}" for a, b in CITY_PAIRS]
    rep.figures["fig7"] = str(plot_trajectory_panels(grid, trajectory_panels(city_runs, grid, names),
                                                     figures / "fig7_city_pairs.png",
                                                     title="Figure 7: city pairs, no noise"))
    names = [t["name"] or f"task {i + 1}" for i, t in enumerate(rep.table3["tasks"])]
    rep.figures["fig10"] = str(plot_trajectory_panels(grid, trajectory_panels(six_runs, grid, names),
                                                      figures / "fig10_six_tasks.png",
                                                      title="Figure 10: six tasks with 100 nT noise (seed 0)"))
    if rep.decision_us:
        rep.figures["fig12"] = str(plot_decision_times(rep.decision_us, rep.options.decision_tasks,
                                                       figures / "fig12_decision_time.png"))


def reproduction_json(rep: Reproduction) -> dict[str, Any]:
    return {"command": rep.options.command, "quick": rep.options.quick, "seeds": rep.options.seeds,
            "tasks": rep.options.tasks, "wall_s": rep.wall_s, "train_wall_s": rep.train_wall_s,
            "models": rep.models, "table2": rep.table2, "table3": rep.table3, "figures": rep.figures,
            "decision_time_us_median": {k: float(np.median(v)) for k, v in rep.decision_us.items()},
            "paper": {"table2": protocols.TABLE2, "table3": protocols.TABLE3, "decision_s": DECISION_S}}


def reproduce(options: ReproduceOptions) -> Reproduction:
    """Run every protocol and write ``REPORT.md`` and ``report.json`` into ``options.out``."""
    if options.seeds < 1 or options.tasks < 1 or options.decision_tasks < 1:
        raise ValueError("--seeds, --tasks and --decision-tasks must be positive")
    options.out.mkdir(parents=True, exist_ok=True)  # fail before the work, not after it
    started = time.perf_counter()
    rep = Reproduction(options)
    grid = FieldGrid.load()
    learned = [e for e in (*PAPER_NAVIGATORS, *REFERENCES) if e.learned and shipped_model(e.model or e.agent)]
    for entry in learned:
        if options.quick:
            rep.models[entry.label] = str(shipped_model(entry.model or entry.agent))
        else:
            t = time.perf_counter()
            print(f"training {entry.label} from its recipe ...", flush=True)
            rep.models[entry.label] = str(retrain(entry, options.out, options.progress))
            rep.train_wall_s += time.perf_counter() - t
    compared = _available(PAPER_NAVIGATORS, rep.models)
    run_table2(rep, grid, compared + _available(REFERENCES, rep.models))
    six = load_task_file(table3_tasks_file(), grid.region)
    six_runs = run_table3(rep, grid, compared, six)
    cities = [place_task(grid.region, a, b) for a, b in CITY_PAIRS]
    city_runs = {e.label: run_tasks(_navigator(e, rep.models, 0), cities, NavConfig(), grid, seed=0, progress=False)
                 for e in [*compared, *_available(REFERENCES, rep.models)] if e.learned}
    measure_decision_times(rep, grid)
    draw_figures(rep, grid, city_runs, six_runs)
    rep.wall_s = time.perf_counter() - started
    write_text_atomic(options.out / "report.json", json.dumps(reproduction_json(rep), indent=1))
    write_text_atomic(options.out / "REPORT.md", report_markdown(rep))
    print(f"wrote {options.out / 'REPORT.md'} ({rep.wall_s / 60:.1f} min)", file=sys.stderr)
    return rep
