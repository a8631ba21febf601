"""A change of one float32 unit in the readings barely moves a shipped default's decisions.

For each shipped default (every sensor, the NED world pair, noise-free and at 100 nT) an ``mpsc`` flight
of 12 vehicles × 3 episodes × 60 steps is replayed twice, once with every reading multiplied by
1 ± 1e-7 (:mod:`geomagnav.experiments.sensitivity`). The bound: the 90th percentile of the action change
at most 2.5e-4 and at most 3 % of the steps changed by more than 1e-3; a gated pair's gate switching in no
more than one vehicle-episode in 12. The largest measured (seeds 0 and 1) are the strapdown defaults'
noise-free, 1.5e-4 to 1.9e-4 and 0.9 to 2.9 %: one of the 36 episodes circles its target a few km off,
where the direction to it, and so the decision, turns on the last bits (the classical ``kalman``, which
no training touched, changes 2.4 % of the flight's steps). The figures, and why the replay tells the navigator
the moves really flown: docs/reproducibility.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.agents.registry import make_navigator
from geomagnav.experiments import sensitivity
from geomagnav.experiments.sensitivity import CHANGED, DEFAULTS, default_flight, measure, perturbed, replay

CASES = [pytest.param(agent, sensor, region, noise,
                      id=f"{agent}-{sensor}-{'paper' if region is None else 'world'}-{noise}")
         for agent, sensor, region in DEFAULTS for noise in ("none", "100")]


@pytest.mark.parametrize(("agent", "sensor", "region", "noise"), CASES)
def test_a_float32_unit_in_the_readings_moves_no_decision(agent, sensor, region, noise) -> None:
    s = measure(make_navigator(agent, sensor=sensor, region=region), default_flight(sensor, region, noise))
    assert s.steps > 1500  # most of the 2,160 vehicle-steps are still flying
    assert s.p90 <= 2.5e-4, s
    assert s.changed <= 0.03, s
    assert s.gate_switches <= 1 / 12, s


def test_the_perturbation_is_one_float32_unit_and_the_replay_as_flown_is_told_the_moves() -> None:
    """The statistics measure what they say: every reading moves by exactly 1e-7 of itself; the replay as
    flown tells the navigator the recorded moves, so a navigator whose memory counts its own actions gives
    the same actions in both replays only when it is told the same moves."""
    flight = default_flight("ned", None, "none")
    moved = perturbed(flight.obs)
    np.testing.assert_allclose(np.abs(moved / flight.obs - 1.0), 1e-7, rtol=1e-6)  # float64 rounding of 1e-7
    navigator = make_navigator("ppo-lstm", "ppo-lstm-noisefree")
    own, _ = replay(navigator, flight.obs, flight.starts)
    as_flown, _ = replay(navigator, flight.obs, flight.starts, flight.actions)
    assert np.array_equal(own[0], as_flown[0])  # the first decision precedes any move: one code path
    assert np.abs(own - as_flown).max() > 10 * CHANGED  # later ones read where the vehicle really went
    # an unperturbed replay measures nothing
    same = sensitivity.measure(navigator, flight, relative=0.0)
    assert same.max == 0.0 and same.changed == 0.0


def test_the_command_measures_one_navigator_and_refuses_what_it_cannot(capsys: pytest.CaptureFixture[str]) -> None:
    sensitivity.main(["--agent", "mpsc", "--sensor", "strapdown"])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| mpsc |")]
    assert [row.split(" | ")[3] for row in rows] == ["none", "100"]  # one row a noise level, mpsc's own flight
    assert "| 0.0e+00 |" not in rows[0]  # the replay of its own flight still moves by the rounding
    for argv, message in ((["--model", "ppo-strapdown"], "give --agent"), (["--sensor", "ned"], "give --agent"),
                          (["--agent", "no-such-navigator"], "no-such-navigator")):
        with pytest.raises(SystemExit) as exit_:
            sensitivity.main(argv)
        assert exit_.value.code == 2
        assert message in capsys.readouterr().err


def test_the_flatness_scale_keeps_its_flights_drawn_as_one_set() -> None:
    # The shipped recipes with a flatness penalty measured their scale on 4 vehicles whose tasks were drawn as
    # one set and whose headings and noise came from the env's one stream: that flight stays, so that the
    # recipes retrain to what they gave.
    from geomagnav.envs import NavConfig, NavCore
    from geomagnav.envs.tasks import TaskSampler
    from geomagnav.experiments.sensitivity import flatness_flight
    from geomagnav.field import FieldGrid

    grid = FieldGrid.load()
    flight = flatness_flight("strapdown", None, "100", seed=0)
    starts, targets = TaskSampler(grid).sample(np.random.default_rng(0), 4)
    core = NavCore(4, NavConfig(sensor="strapdown", noise=sensitivity.parse_noise("100")), grid, autoreset=False)
    first = core.reset(seed=0, starts=starts, targets=targets)
    np.testing.assert_allclose(flight.obs[0], first, rtol=1e-9, atol=1e-6)  # the tasks' lat/lon round trip
