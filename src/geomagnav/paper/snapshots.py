"""Train PPO-LSTM in chunks, keep a snapshot after each, and select one on a held-out task set.

``python -m geomagnav.paper.snapshots --out DIR --timesteps N --every K [train options]``
trains like ``geomagnav train --algo ppo-lstm`` but stops every K steps (the run resumes exactly
from its checkpoint), copies the model to ``DIR/snapshots/stepT.{json,safetensors}`` and measures
it on the **selection** tasks: 300 random tasks of seed 1 (never the Table 2 test set, seed 0),
without noise and at 100 nT. The snapshot with the best worse half (SR, then mean SPL) is copied
to ``DIR/best.{json,safetensors}`` (``--select none``: the best noise-free SR, then SPL, for a
noise-free model); ``DIR/selection.json`` lists every snapshot's numbers. Run again on the same
``DIR`` with a larger N, it goes on from the last snapshot and keeps the earlier ones' numbers.
"""

from __future__ import annotations

import argparse
import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

from geomagnav.atomic import write_text_atomic
from geomagnav.envs import NavConfig
from geomagnav.experiments.evaluate import measure_model
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import train_ppo_lstm
from geomagnav.field import FieldGrid
from geomagnav.inputs.estimator import RESIDUAL_FLOOR_NT
from geomagnav.inputs.kinds import InputOptions

SELECTION_TASKS, SELECTION_SEED = 300, 1


def measure_selection(card: Path, grid: FieldGrid) -> dict[str, float]:
    """SR and SPL of a model on the selection tasks (seed 1), without noise and at 100 nT."""
    out: dict[str, float] = {}
    for noise, m in measure_model("ppo-lstm", card, SELECTION_TASKS, SELECTION_SEED, grid).items():
        out[f"sr_{noise}"], out[f"spl_{noise}"] = round(float(m["sr"]), 4), round(float(m["spl"]), 4)
    return out


def score(row: dict[str, Any], select: str = "worse") -> tuple[float, float]:
    """Selection key: the worse half's SR, then the mean SPL (``select="none"``: noise-free SR, SPL)."""
    if select == "none":
        return row["sr_none"], row["spl_none"]
    return min(row["sr_none"], row["sr_100"]), (row["spl_none"] + row["spl_100"]) / 2


def train_with_snapshots(out: Path, total: int, every: int, seed: int, config: Path | None, nav: NavConfig,
                         inputs: str, select: str = "worse", input_options: InputOptions | None = None) -> Path:
    grid = FieldGrid.load()
    snaps = out / "snapshots"
    snaps.mkdir(parents=True, exist_ok=True)
    done = out / "selection.json"
    rows: list[dict[str, Any]] = json.loads(done.read_text()) if done.exists() else []
    t = (rows[-1]["timesteps"] // every + 1) * every if rows else every  # the next multiple of ``every``
    recipe = Recipe(seed=seed, nav=nav, inputs=inputs, input_options=input_options or InputOptions(),
                    config_file=str(config) if config else None)
    while True:
        t = min(t, total)
        card = train_ppo_lstm(out, replace(recipe, timesteps=t), resume=(out / "checkpoint.pt").exists(),
                              progress=False)
        doc = json.loads(card.read_text())
        steps = int(doc["trained"]["timesteps"])
        name = f"step{steps}"
        shutil.copyfile(out / doc["weights"], snaps / f"{name}.safetensors")
        doc["weights"] = f"{name}.safetensors"
        write_text_atomic(snaps / f"{name}.json", json.dumps(doc, indent=1))
        row = {"snapshot": name, "timesteps": steps, **measure_selection(snaps / f"{name}.json", grid)}
        rows.append(row)
        print(json.dumps(row), flush=True)
        write_text_atomic(out / "selection.json", json.dumps(rows, indent=1))
        if t >= total:
            break
        t += every
    best = max(rows, key=lambda row: score(row, select))
    doc = json.loads((snaps / f"{best['snapshot']}.json").read_text())
    shutil.copyfile(snaps / doc["weights"], out / "best.safetensors")
    doc["weights"] = "best.safetensors"
    rule = "noise-free SR (then SPL)" if select == "none" else "worse-half SR (then mean SPL), no noise and 100 nT,"
    doc["selection"] = {"rule": f"best {rule} on {SELECTION_TASKS} random tasks of seed {SELECTION_SEED}, "
                                f"among snapshots every {every} steps",
                        "chosen": best, "snapshots": rows}
    write_text_atomic(out / "best.json", json.dumps(doc, indent=1))
    print(f"best: {json.dumps(best)}")
    return out / "best.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--timesteps", type=int, required=True)
    parser.add_argument("--every", type=int, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", type=Path)
    parser.add_argument("--noise", default="none")
    parser.add_argument("--noise-scales")
    parser.add_argument("--inputs", default="estimator-features")
    parser.add_argument("--residual-floor", type=float, default=RESIDUAL_FLOOR_NT,
                        help="nT: the estimator's error-ellipse residual floor (default 0.1)")
    parser.add_argument("--beta", type=float, default=NavConfig.beta)
    parser.add_argument("--select", choices=("worse", "none"), default="worse",
                        help="worse: best worse half of the two noise levels (default); none: best noise-free")
    args = parser.parse_args()
    nav = NavConfig(beta=args.beta).replace(noise=args.noise)
    if args.noise_scales:
        nav = nav.replace(noise_scales=tuple(float(x) for x in args.noise_scales.split(",")))
    train_with_snapshots(args.out, args.timesteps, args.every, args.seed, args.config, nav, args.inputs, args.select,
                         InputOptions(residual_floor_nT=args.residual_floor))


if __name__ == "__main__":
    main()
