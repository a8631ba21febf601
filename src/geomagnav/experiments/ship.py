"""Measure a trained model on the Table 2 protocol and ship it with the package.

``python -m geomagnav.experiments.ship CARD NAME`` evaluates the model of ``CARD`` on 300 random
tasks (seed 0) without noise and with 100 nT noise, writes SR/SPL/false-success rate and the
commands into the card, and copies card and weights to ``src/geomagnav/models/NAME.{json,safetensors}``.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from geomagnav.agents.loading import load_learned_navigator
from geomagnav.atomic import write_text_atomic
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid

MODELS = Path(__file__).resolve().parents[1] / "models"
PROTOCOL_TASKS, PROTOCOL_SEED = 300, 0


def measure(card_path: Path) -> dict[str, dict[str, float | str]]:
    card = json.loads(card_path.read_text())
    grid = FieldGrid.load()
    tasks = random_tasks(grid, PROTOCOL_TASKS, seed=PROTOCOL_SEED)
    out: dict[str, dict[str, float | str]] = {}
    for noise in ("none", "100"):
        nav = load_learned_navigator(card["algorithm"], card_path)
        m = run_tasks(nav, tasks, NavConfig().replace(noise=noise), grid, seed=PROTOCOL_SEED, progress=False).metrics()
        out[noise] = {k: round(float(m[k]), 4) for k in ("sr", "spl", "false_success_rate", "final_error_km_median")}
        out[noise]["command"] = (f"geomagnav evaluate --agent {card['algorithm']} --model NAME --tasks "
                                 f"{PROTOCOL_TASKS} --seed {PROTOCOL_SEED} --noise {noise}")
    return out


def ship(card_path: Path, name: str) -> Path:
    card = json.loads(card_path.read_text())
    card["evaluation"] = measure(card_path)
    MODELS.mkdir(exist_ok=True)
    weights = MODELS / f"{name}.safetensors"
    shutil.copyfile(card_path.with_name(card["weights"]), weights)
    card["weights"] = weights.name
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
