"""Measure a trained model on the Table 2 protocol and ship it with the package.

``python -m geomagnav.experiments.ship CARD NAME`` evaluates the model of ``CARD`` on 300 random
tasks (seed 0) without noise and with 100 nT noise, writes SR/SPL/false-success rate and the
commands into the card, and copies card and weights to ``src/geomagnav/models/NAME.{json,safetensors}``,
with the run's per-episode training log (``episodes.csv`` up to the model's last timestep, gzipped:
``NAME.episodes.csv.gz``, from which ``geomagnav reproduce`` draws Figure 6 without training).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import shutil
from pathlib import Path

from geomagnav.atomic import write_atomic, write_text_atomic
from geomagnav.experiments.evaluate import measure_model
from geomagnav.field import FieldGrid

MODELS = Path(__file__).resolve().parents[1] / "models"
PROTOCOL_TASKS, PROTOCOL_SEED = 300, 0


def measure(card_path: Path) -> dict[str, dict[str, float | str]]:
    card = json.loads(card_path.read_text())
    metrics = measure_model(card["algorithm"], card_path, PROTOCOL_TASKS, PROTOCOL_SEED, FieldGrid.load())
    out: dict[str, dict[str, float | str]] = {}
    for noise, m in metrics.items():
        out[noise] = {k: round(float(m[k]), 4) for k in ("sr", "spl", "false_success_rate", "final_error_km_median")}
        out[noise]["command"] = (f"geomagnav evaluate --agent {card['algorithm']} --model NAME --tasks "
                                 f"{PROTOCOL_TASKS} --seed {PROTOCOL_SEED} --noise {noise}")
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
    card = json.loads(card_path.read_text())
    card["evaluation"] = measure(card_path)
    MODELS.mkdir(exist_ok=True)
    weights = MODELS / f"{name}.safetensors"
    shutil.copyfile(card_path.with_name(card["weights"]), weights)
    card["weights"] = weights.name
    log = card_path.with_name("episodes.csv")
    if log.exists():
        card["training_log"] = ship_training_log(log, name, int(card["timesteps"]))
    for noise in card["evaluation"].values():
        noise["command"] = str(noise["command"]).replace("NAME", name)
    target = MODELS / f"{name}.json"
    write_text_atomic(target, json.dumps(card, indent=1))
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("card", type=Path)
    parser.add_argument("name")
    args = parser.parse_args()
    target = ship(args.card, args.name)
    print(f"shipped {target}: {json.dumps(json.loads(target.read_text())['evaluation'])}")


if __name__ == "__main__":
    main()
