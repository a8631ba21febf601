"""``geomagnav export``: a learned navigator, whole (inputs, field estimator, tracker, gate, policies), as one
ONNX graph for edge devices (:mod:`geomagnav.agents.onnx`)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING, Self

if TYPE_CHECKING:
    from geomagnav.agents.onnx import StateLayout

NAME = "export"
HELP = "export a learned PPO-LSTM navigator, whole, as one ONNX graph for edge devices"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav export`` to its parser."""
    p.add_argument("--model", help="model card or shipped model name (default: the shipped ppo-lstm)")
    p.add_argument("--onnx", required=True, metavar="OUT", help="output .onnx file")


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav export``."""

    model: str | None
    """Model card path or shipped model name (None: the shipped ppo-lstm)."""
    onnx: str
    """The .onnx file written."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(model=args.model, onnx=args.onnx)


def run(options: Options) -> None:
    """Write the ONNX graph and print its inputs, outputs and the state's columns."""
    from geomagnav.agents.loading import load_learned_navigator
    from geomagnav.agents.onnx import export_navigator_onnx
    from geomagnav.atomic import resolve_output  # export renames its own file: a symlink is written through
    from geomagnav.envs.sensor import get_sensor

    navigator = load_learned_navigator("ppo-lstm", options.model)
    path, layout = export_navigator_onnx(navigator, resolve_output(options.onnx))
    s = layout.width
    sensor = get_sensor(navigator.sensor)
    observed = "nT, the sensor's observation" + (" and its heading reference's heading (rad)"
                                                 if sensor.observes_heading else "")
    print(f"wrote {path}: the whole {navigator.name} navigator of the {navigator.sensor} sensor, one decision step "
          f"(inputs: observation (N, {sensor.obs_dim}) float64 {observed}; previous_action (N, 2) float32; "
          f"episode_start (N,) bool; state (N, {s}) float64, zeros for a new vehicle; "
          f"outputs: action (N, 2) float32, state_out (N, {s}) float64)")
    print(f"state columns: {_columns(layout)}")


def _columns(layout: StateLayout) -> str:
    """The state's columns in one line (docs: geomagnav.agents.onnx)."""
    parts = ["0-5 last observation", "6 gate choice (-1 undecided, 0 quiet, 1 noisy)", "7 steps"]
    for m in layout.members:
        parts.append(f"{m.name} ({m.inputs}) memory {m.memory.start}-{m.memory.stop - 1}, "
                     f"h {m.h.start}-{m.h.stop - 1}, c {m.c.start}-{m.c.stop - 1}")
    return "; ".join(parts)
