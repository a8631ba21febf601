"""Navigators under the ``heading-ref`` sensor: those made for ``ned`` fly it, and at error 0 exactly as on ned."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.agents.classical.mpsc import MPSC
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid


def test_mpsc_flies_a_heading_reference_without_error_exactly_as_ned(grid: FieldGrid) -> None:
    """Whole flights (arrivals and truncations included): the same actions, readings, rewards and ends."""
    ned = NavCore(16, NavConfig(sensor="ned", max_steps=150), grid, autoreset=False)
    ref = NavCore(16, NavConfig(sensor="heading-ref", max_steps=150), grid, autoreset=False)
    a, b = ned.reset(seed=3), ref.reset(seed=3)
    pilot_a, pilot_b = MPSC(), MPSC(sensor="heading-ref")
    pilot_a.bind(ned)
    pilot_b.bind(ref)
    state_a = state_b = None
    successes = 0
    while ned.active.any():
        act_a, state_a = pilot_a.predict(a, state_a)
        act_b, state_b = pilot_b.predict(b, state_b)
        np.testing.assert_array_equal(act_b, act_a)
        (a, ra, ta, ua, info), (b, rb, tb, ub, _) = ned.step(act_a), ref.step(act_b)
        np.testing.assert_array_equal(b[:, :6], a)
        np.testing.assert_array_equal(rb, ra)
        assert (ta == tb).all() and (ua == ub).all()
        successes += int(info["success"].sum())
    assert successes >= 12  # mpsc reaches most noise-free targets: arrivals were compared too


@pytest.mark.parametrize("agent", ["mpsc", "de", "filter-oracle", "ppo-lstm"])
def test_every_ned_navigator_flies_the_heading_reference(grid: FieldGrid, agent: str) -> None:
    """Built for --sensor heading-ref (ppo-lstm: the ned default, as no model of its own is shipped): at
    error 0 its episodes are ned's, arrivals included."""
    tasks = random_tasks(grid, 12, seed=5)
    runs = {}
    for sensor in ("ned", "heading-ref"):
        runs[sensor] = run_tasks(make_navigator(agent, sensor=sensor), tasks, NavConfig(sensor=sensor), grid, seed=0,
                                 progress=False, label=agent)
    assert [(e.success, e.steps, e.path_km) for e in runs["heading-ref"].episodes] == \
        [(e.success, e.steps, e.path_km) for e in runs["ned"].episodes]
    assert sum(e.success for e in runs["ned"].episodes) >= 2  # arrivals were compared too (de reaches few)


def test_the_filter_oracle_reads_through_the_heading_error(grid: FieldGrid) -> None:
    """Privileged, it rotates the reading back by the true error: 3° change none of its outcomes. A navigator
    that steers by X and Y is led off by H·ε (~1,000 nT at 3°, ~36 nT at 0.1°; docs/environment.md)."""
    tasks = random_tasks(grid, 12, seed=6)
    outcomes = []
    for error in (0.0, 3.0):
        config = NavConfig(sensor="heading-ref", heading_error_deg=error)
        run = run_tasks(make_navigator("filter-oracle", sensor="heading-ref"), tasks, config, grid, seed=0,
                        progress=False, label="filter-oracle")
        outcomes.append([e.success for e in run.episodes])
    assert outcomes[0] == outcomes[1] and sum(outcomes[0]) >= 10


def test_navigators_made_for_a_body_reading_refuse_the_heading_reference() -> None:
    with pytest.raises(ValueError, match=r"agent 'kalman' reads the strapdown sensor, not heading-ref"):
        make_navigator("kalman", sensor="heading-ref")
    with pytest.raises(ValueError, match="needs the strapdown sensor, not heading-ref"):
        make_navigator("mpsc+hard-iron", sensor="heading-ref")
