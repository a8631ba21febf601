"""analysis.identifiability: the task classes, a ghost first, then a deceptive downhill, else clear."""

from __future__ import annotations

import numpy as np

from analysis.identifiability import task_classes


def test_a_ghost_outranks_a_deceptive_downhill() -> None:
    ghost = np.array([True, True, False, False])
    deceptive = np.array([True, False, True, False])
    assert task_classes(ghost, deceptive).tolist() == ["ghost", "ghost", "deceptive", "clear"]
