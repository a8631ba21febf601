"""What every worker of a study shares: the held-out evaluation (:class:`Evaluation`) and the study's
settings (:class:`StudySpec`), apart from the modules that run trials and workers so that neither imports
the other."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .defaults import EVAL_SEED, EVAL_TASKS

if TYPE_CHECKING:  # the env and the field load only where a trial is evaluated (workers start fast)
    from geomagnav.envs import NavConfig


@dataclass
class Evaluation:
    """The fixed held-out tasks of a study and the env settings they run with."""

    nav: NavConfig
    tasks: int = EVAL_TASKS
    seed: int = EVAL_SEED
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def run(self, algo: str, card: Path) -> dict[str, float]:
        """SR and SPL (fractions) of the model ``card`` on the held-out tasks."""
        from geomagnav.agents.registry import make_navigator
        from geomagnav.envs.tasks import random_tasks
        from geomagnav.experiments.evaluate import run_tasks
        from geomagnav.field import FieldGrid

        if "tasks" not in self._cache:
            grid = FieldGrid.load(self.nav.grid)
            lo, hi = self.nav.task_km
            self._cache.update(grid=grid, tasks=random_tasks(grid, self.tasks, seed=self.seed, min_km=lo, max_km=hi))
        run = run_tasks(make_navigator(algo, card), self._cache["tasks"], self.nav, self._cache["grid"],
                        seed=self.seed, progress=False)
        m = run.metrics()
        return {"sr": m["sr"], "spl": m["spl"]}


@dataclass
class StudySpec:
    """What every worker of a study must agree on (stored in the study's user attributes)."""

    kind: str  # "tune" or "sweep"
    algo: str
    timesteps: int
    seed: int
    evaluation: Evaluation
    out: Path
    config_text: str
    seeds: list[int] = field(default_factory=list)  # a sweep's training seeds

    def attrs(self) -> dict[str, Any]:
        return {"kind": self.kind, "algo": self.algo, "timesteps": self.timesteps, "seed": self.seed,
                **({"seeds": self.seeds} if self.seeds else {}),
                "eval_tasks": self.evaluation.tasks, "eval_seed": self.evaluation.seed,
                "env": self.evaluation.nav.as_dict(), "config": self.config_text}
