"""The held-out regions under a heading reference: rows per region, pooled by task count."""

from __future__ import annotations

import pytest

from analysis.heading_world import Row, heading_world, paired, pooled


def test_pooled_figures_weigh_each_region_by_its_tasks() -> None:
    rows = [Row("Iberia", "none", "mpsc", 100, 0.9, 0.5, 0.0), Row("Borneo", "none", "mpsc", 300, 0.5, 0.1, 0.02)]
    sr, spl, false = pooled(rows)[("none", "mpsc")]
    assert (sr, spl, false) == pytest.approx(((90 + 150) / 400, (50 + 30) / 400, 6 / 400))


def test_kalman_flies_a_held_out_region_blind_to_the_error() -> None:
    """kalman on the hull's reading: at 3° of error its arrivals are those at none (4 tasks, noise-free)."""
    rows = {e: heading_world(e, 4, 0, agents=("kalman",), regions=("Iberia",)) for e in (0.0, 3.0)}
    assert [(r.region, r.noise, r.agent, r.n_tasks) for r in rows[3.0]] == [("Iberia", "none", "kalman", 4),
                                                                           ("Iberia", "100", "kalman", 4)]
    assert rows[0.0][0].sr == rows[3.0][0].sr


def test_the_default_is_compared_with_mpsc_on_the_same_tasks() -> None:
    rows = heading_world(0.3, 4, 0, agents=("ppo-lstm", "mpsc"), regions=("Iberia",))
    comparisons = paired(rows)
    assert [(c[0], c[1]) for c in comparisons] == [("Iberia", "none"), ("Iberia", "100")]
    for (_, noise, p, diff), (a, b) in zip(comparisons, [rows[0:2], rows[2:4]], strict=True):
        assert a.noise == b.noise == noise and 0.0 <= p <= 1.0 and len(a.spls) == len(b.spls) == 4
        assert diff.value == pytest.approx(a.spl - b.spl, abs=1e-12)  # the mean difference is the SPLs' difference


def test_the_crust_is_flown_on_the_same_tasks_at_the_noises_asked() -> None:
    """``field="wmmhr"``: the same tasks (every navigator's task order shared) on the core and the crust."""
    igrf = heading_world(0.3, 3, 0, agents=("mpsc",), regions=("Iberia",), noises=("none",))
    crust = heading_world(0.3, 3, 0, agents=("mpsc",), regions=("Iberia",), field="wmmhr", noises=("none", "5"))
    assert [(r.noise, r.n_tasks) for r in crust] == [("none", 3), ("5", 3)]
    assert len(crust[0].spls) == len(igrf[0].spls) == 3
