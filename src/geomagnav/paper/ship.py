"""Measure a trained model on the Table 2 protocol and ship it with the package.

``python -m geomagnav.paper.ship CARD NAME`` evaluates the model of ``CARD`` on 300 random
tasks (seed 0) without noise and with 100 nT noise, writes SR/SPL/false-success rate and the
commands into the card, and copies card and weights to ``src/geomagnav/models/NAME.{json,safetensors}``.
A model whose training curve Figure 6 draws (:data:`TRAINING_LOG_MODELS`) ships with its run's per-episode
training log too (``episodes.csv`` up to the model's last timestep, gzipped: ``NAME.episodes.csv.gz``, from
which ``geomagnav reproduce`` draws the figure without training); the others ship what loading needs, and
their curves are their runs' (the card's training command writes ``episodes.csv``).

``python -m geomagnav.paper.ship --pair QUIET NOISY NAME`` ships a noise-gated pair
(:mod:`geomagnav.agents.gated`) of two shipped PPO-LSTM models under NAME, measured the same way.

``python -m geomagnav.paper.ship --remeasure [NAME ...]`` measures shipped models again (all by default)
and writes their cards' ``evaluation`` anew, nothing else: after a change of how a navigator assembles its
inputs, the cards say what the shipped weights do now.

``python -m geomagnav.paper.ship --migrate-cards [NAME ...]`` writes shipped cards (all by default) anew in the
current card schema, as :func:`~geomagnav.agents.card_schema.migrate` reads them: every value kept, the weights
and the ``evaluation`` untouched.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import math
import shutil
from pathlib import Path
from typing import Any

from geomagnav.agents.card_schema import CARD_SCHEMA_VERSION, migrate
from geomagnav.agents.gated import DEFAULT_THRESHOLD_NT, LEADS, pair_sensor
from geomagnav.agents.loading import card_sensor
from geomagnav.atomic import write_atomic, write_text_atomic
from geomagnav.envs.sensor import DEFAULT_SENSOR
from geomagnav.experiments.evaluate import measure_model
from geomagnav.field import FieldGrid

MODELS = Path(__file__).resolve().parents[1] / "models"
TRAINING_LOG_MODELS = ("ppo", "ppo-lstm-noisefree", "ppo-lstm-dagger-noise")
"""The models whose training curves Figure 6 draws: ``ppo`` and the members of the default pair ``ppo-lstm``."""
PROTOCOL_TASKS, PROTOCOL_SEED = 300, 0


def read_migrated(path: Path) -> dict[str, Any]:
    """The card at ``path`` in the current schema (:func:`~geomagnav.agents.card_schema.migrate`)."""
    return migrate(json.loads(path.read_text()), path)


def measure(card_path: Path) -> dict[str, dict[str, float | str]]:
    card = read_migrated(card_path)
    metrics = measure_model(card["algorithm"], card_path, PROTOCOL_TASKS, PROTOCOL_SEED, FieldGrid.load())
    out: dict[str, dict[str, float | str]] = {}
    for noise, m in metrics.items():
        out[noise] = {k: round(float(m[k]), 4) for k in ("sr", "spl", "false_success_rate", "final_error_km_median")}
        sensor = card_sensor(card)
        out[noise]["command"] = (f"geomagnav evaluate --agent {card['algorithm']} --model NAME --tasks "
                                 f"{PROTOCOL_TASKS} --seed {PROTOCOL_SEED} --noise {noise}"
                                 + (f" --sensor {sensor}" if sensor != DEFAULT_SENSOR else ""))
    return out


def ship_training_log(episodes_csv: Path, name: str, last_timestep: int) -> str:
    """Gzip the rows of a run's ``episodes.csv`` up to ``last_timestep`` (a run resumed past the
    shipped model logs later rows too) into ``models/NAME.episodes.csv.gz``; returns the file name."""
    with episodes_csv.open(newline="") as fh:
        rows = list(csv.reader(fh))
    text = io.StringIO()
    csv.writer(text).writerows([rows[0], *[r for r in rows[1:] if int(r[0]) <= last_timestep]])
    target = MODELS / f"{name}.episodes.csv.gz"
    # mtime=0: the same log gives the same bytes, so re-shipping does not churn the repository.
    write_atomic(target, lambda fh: fh.write(gzip.compress(text.getvalue().encode(), mtime=0)))
    return target.name


def ship(card_path: Path, name: str) -> Path:
    card = read_migrated(card_path)
    card["evaluation"] = measure(card_path)
    MODELS.mkdir(exist_ok=True)
    weights = MODELS / f"{name}.safetensors"
    shutil.copyfile(card_path.with_name(card["weights"]), weights)
    card["weights"] = weights.name
    log = card_path.with_name("episodes.csv")
    card.pop("training_log", None)
    if name in TRAINING_LOG_MODELS and log.exists():
        card["training_log"] = ship_training_log(log, name, int(card["trained"]["timesteps"]))
    for noise in card["evaluation"].values():
        noise["command"] = str(noise["command"]).replace("NAME", name)
    target = MODELS / f"{name}.json"
    write_text_atomic(target, json.dumps(card, indent=1))
    return target


def ship_pair(name: str, quiet: str, noisy: str, threshold_nT: float = DEFAULT_THRESHOLD_NT, decide_at_step: int = 4,
              lead: str = "quiet", line_fit: bool = True) -> Path:
    """Ship the noise-gated pair (:mod:`geomagnav.agents.gated`) of the shipped models ``quiet`` and ``noisy``
    as ``NAME.json``; ``lead``: the member that steers until the gate decides.
    ``threshold_nT``: the gate's residual above which a vehicle's sensor counts as noisy. With ``line_fit`` (every
    shipped pair but the paper-region one) the gate reads a vehicle whose track is still nearly
    straight at its step by the fit along each axis its positions spread along; without it such a vehicle waits
    for a fit in two dimensions (the rule the paper-region pair was measured with)."""
    cards = {}
    roles = {"quiet": quiet, "noisy": noisy}
    for member in roles.values():
        if not (MODELS / f"{member}.json").is_file():
            raise ValueError(f"no shipped model {member!r} to pair")
        cards[member] = read_migrated(MODELS / f"{member}.json")
    sensors = {member: card_sensor(c) for member, c in cards.items()}
    sensor = pair_sensor(sensors[quiet], sensors[noisy])
    if sensor is None:
        raise ValueError("a pair's members read one sensor, or one that feeds the other's: "
                         + ", ".join(f"{member} reads {read}" for member, read in sensors.items()))
    flier = noisy if sensors[noisy] == sensor else quiet  # the member whose sensor the pair reads
    statistic = ("estimator feature 19; on a nearly straight track the fit along each axis the positions spread "
                 "along, line_fit" if line_fit else "estimator feature 19, once the fit spans two dimensions")
    gate: dict = {"statistic": f"the long fit's RMS residual per component ({statistic}), nT",
                  "threshold_nT": threshold_nT, "decide_at_step": decide_at_step, "lead": lead,
                  "line_fit": line_fit}
    card: dict = {
        "format": "geomagnav-model", "schema_version": CARD_SCHEMA_VERSION, "algorithm": "ppo-lstm",
        "kind": "noise-gated pair",
        "members": {role: f"{member}.json" for role, member in roles.items()},
        # the members' env (sensor, regions): what the pair is measured and retrained with
        **({"env": cards[flier]["env"]} if "env" in cards[flier] else {}),
        "gate": gate,
        "command": f"python -m geomagnav.paper.ship --pair {quiet} {noisy} {name}"
                   + (f" --lead {lead}" if lead != "quiet" else "")
                   + (f" --threshold {threshold_nT:g}" if threshold_nT != DEFAULT_THRESHOLD_NT else "")
                   + ("" if line_fit else " --no-line-fit")
                   + " (the members' training commands are in their cards)",
        "members_trained": {role: _member_trained(cards[member]) for role, member in roles.items()},
    }
    target = MODELS / f"{name}.json"
    tmp = MODELS / f".{name}.pair.json"  # measured under its own name, before it replaces anything
    write_text_atomic(tmp, json.dumps(card, indent=1))
    try:
        card["evaluation"] = measure(tmp)
    finally:
        tmp.unlink()
    for noise in card["evaluation"].values():
        noise["command"] = str(noise["command"]).replace("NAME", name)
    write_text_atomic(target, json.dumps(card, indent=1))
    return target


def _member_trained(card: dict[str, Any]) -> dict[str, Any]:
    """What a pair's card says of how a member (a migrated card) was trained, for a person to read."""
    recipe, trained = card.get("recipe") or {}, card.get("trained") or {}
    return {"inputs": card.get("inputs"), "seed": recipe.get("seed"), "timesteps": trained.get("timesteps"),
            "train_wall_s": trained.get("train_wall_s"), "command": trained.get("command")}


def shipped_cards(names: list[str]) -> list[Path]:
    """The cards of the shipped models ``names`` (all when empty); SystemExit for a name not shipped."""
    cards = [MODELS / f"{name}.json" for name in names] or sorted(MODELS.glob("*.json"))
    for path in cards:
        if not path.is_file():
            raise SystemExit(f"no shipped model {path.stem!r} in {MODELS}")
    return cards


def migrate_cards(names: list[str]) -> list[Path]:
    """Write the cards of the shipped models ``names`` (all when empty) anew as :func:`read_migrated` reads them."""
    cards = shipped_cards(names)
    for path in cards:
        write_text_atomic(path, json.dumps(read_migrated(path), indent=1))
    return cards


def remeasure(names: list[str]) -> list[Path]:
    """:func:`measure` every shipped model ``names`` (all when empty) and write its card's ``evaluation`` (the
    card in the current schema)."""
    cards = shipped_cards(names)
    for path in cards:
        card = read_migrated(path)
        card["evaluation"] = measure(path)
        for noise in card["evaluation"].values():
            noise["command"] = str(noise["command"]).replace("NAME", path.stem)
        write_text_atomic(path, json.dumps(card, indent=1))
        print(f"{path.stem}: {json.dumps({k: [v['sr'], v['spl']] for k, v in card['evaluation'].items()})}",
              flush=True)
    return cards


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("card", type=Path, nargs="?")
    parser.add_argument("name", nargs="?")
    parser.add_argument("--pair", nargs=3, metavar=("QUIET", "NOISY", "NAME"))
    parser.add_argument("--remeasure", nargs="*", metavar="NAME",
                        help="measure shipped models again (default all) and write their cards' evaluation")
    parser.add_argument("--migrate-cards", nargs="*", metavar="NAME",
                        help="write shipped cards (default all) anew in the current card schema, values kept")
    parser.add_argument("--lead", choices=LEADS, default="quiet",
                        help="with --pair: the member that steers until the gate decides (default quiet)")
    parser.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD_NT, metavar="NT",
                        help="with --pair: the gate's residual above which a vehicle's sensor is noisy, nT "
                             f"(default {DEFAULT_THRESHOLD_NT:g})")
    parser.add_argument("--no-line-fit", dest="line_fit", action="store_false",
                        help="with --pair: a vehicle flying straight waits for a fit in two dimensions before the "
                             "gate reads it (the paper-region pair's rule)")
    args = parser.parse_args()
    if not (math.isfinite(args.threshold) and args.threshold > 0):
        parser.error(f"--threshold must be a number of nT > 0, got {args.threshold:g}")
    if args.remeasure is not None:
        remeasure(args.remeasure)
        return
    if args.migrate_cards is not None:
        for path in migrate_cards(args.migrate_cards):
            print(f"{path.stem}: card schema {CARD_SCHEMA_VERSION}", flush=True)
        return
    if args.pair:
        target = ship_pair(args.pair[2], args.pair[0], args.pair[1], threshold_nT=args.threshold, lead=args.lead,
                           line_fit=args.line_fit)
    elif args.card and args.name:
        target = ship(args.card, args.name)
    else:
        parser.error("give CARD NAME, or --pair QUIET NOISY NAME")
    print(f"shipped {target}: {json.dumps(json.loads(target.read_text())['evaluation'])}")


if __name__ == "__main__":
    main()
