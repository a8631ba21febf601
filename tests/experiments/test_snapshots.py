"""Snapshot selection ranks by the worse half (or the noise-free half) on the held-out tasks."""

from __future__ import annotations

from geomagnav.experiments.ship import PROTOCOL_SEED
from geomagnav.experiments.snapshots import SELECTION_SEED, score


def test_selection_never_uses_the_table2_tasks() -> None:
    assert SELECTION_SEED != PROTOCOL_SEED


def test_score_prefers_the_better_worse_half_then_spl() -> None:
    a = {"sr_none": 0.95, "spl_none": 0.8, "sr_100": 0.60, "spl_100": 0.3}
    b = {"sr_none": 0.90, "spl_none": 0.7, "sr_100": 0.70, "spl_100": 0.3}
    c = {"sr_none": 0.90, "spl_none": 0.8, "sr_100": 0.70, "spl_100": 0.3}
    assert max([a, b, c], key=score) is c
    assert max([a, b, c], key=lambda r: score(r, "none")) is a
