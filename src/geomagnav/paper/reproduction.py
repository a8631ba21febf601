"""What a run of ``geomagnav reproduce`` is asked (:class:`ReproduceOptions`) and what it measured
(:class:`Reproduction`): the record that the protocols fill and the report reads."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PROTOCOL_TASKS = 300
DECISION_TASKS = 200


@dataclass
class ReproduceOptions:
    """What ``geomagnav reproduce`` runs; the defaults are the full protocols of the paper."""

    # Folder for REPORT.md, figures and JSON.
    out: Path = Path("results/reproduce")
    # Evaluate the shipped models (True) or train every learned model again first (False).
    quick: bool = True
    # Evaluation seeds 0..seeds-1 (random task set and env seed each).
    seeds: int = 3
    # Random tasks per seed in Table 2 (the paper: 300).
    tasks: int = PROTOCOL_TASKS
    # Single-vehicle episodes of Figure 12 (the paper: 200).
    decision_tasks: int = DECISION_TASKS
    # Show progress bars.
    progress: bool = True
    # The command line, for the report.
    command: str = "geomagnav reproduce"


@dataclass
class Reproduction:
    """Everything measured, kept for the report and its JSON."""

    options: ReproduceOptions
    models: dict[str, str] = field(default_factory=dict)  # label -> model card used
    train_wall_s: float = 0.0
    table2: dict[str, dict[str, Any]] = field(default_factory=dict)
    table3: dict[str, Any] = field(default_factory=dict)
    decision_us: dict[str, list[float]] = field(default_factory=dict)
    figures: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0
