"""Navigators under the ``heading-ref`` sensor: those made for ``ned`` fly it, and at error 0 exactly as on ned."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from geomagnav.agents.classical.mpsc import MPSC
from geomagnav.agents.gated import NOISY, QUIET, UNDECIDED
from geomagnav.agents.referenced import BodyFromReference, ReferencedChoice
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.sensor import hull_reading, target_frame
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


@pytest.mark.parametrize(("agent", "model"), [("mpsc", None), ("de", None), ("filter-oracle", None),
                                             ("ppo-lstm", "ppo-lstm")])
def test_every_ned_navigator_flies_the_heading_reference(grid: FieldGrid, agent: str, model: str | None) -> None:
    """Built for --sensor heading-ref (ppo-lstm: the ned pair; the sensor's own default reads its heading): at
    error 0 its episodes are ned's, arrivals included."""
    tasks = random_tasks(grid, 12, seed=5)
    runs = {}
    for sensor in ("ned", "heading-ref"):
        runs[sensor] = run_tasks(make_navigator(agent, model, sensor=sensor), tasks, NavConfig(sensor=sensor), grid,
                                 seed=0, progress=False, label=agent)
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


def test_the_hull_reading_comes_back_exactly_whatever_the_error(grid: FieldGrid) -> None:
    """Turned back by the observed heading, a heading-ref reading is strapdown's (same seed, same actions,
    3° of error): tolerance 0.01 nT, a few float32 units of the 30,000-nT components (observations are
    float32, the reading and the heading each rounded once)."""
    body = NavCore(8, NavConfig(sensor="strapdown", max_steps=40), grid, autoreset=False)
    ref = NavCore(8, NavConfig(sensor="heading-ref", heading_error_deg=3.0, max_steps=40), grid, autoreset=False)
    a, b = body.reset(seed=4), ref.reset(seed=4)
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (40, 8, 2))
    for action in actions:
        np.testing.assert_allclose(hull_reading(b), a, atol=0.01)
        if not body.active.any():
            break
        a, *_ = body.step(action)
        b, *_ = ref.step(action)


def test_strapdown_navigators_fly_the_heading_reference_blind_to_its_error(grid: FieldGrid) -> None:
    """kalman through the hull reading: its arrivals at 1° of error are those at none (the error cancels; one
    flip of 20 allowed for rounding that a decision might meet), where mpsc steering by X and Y loses most."""
    tasks = random_tasks(grid, 20, seed=8)
    kalman = make_navigator("kalman", sensor="heading-ref")
    assert isinstance(kalman, BodyFromReference) and kalman.sensor == "heading-ref"
    arrivals = []
    for error in (0.0, 1.0):
        run = run_tasks(make_navigator("kalman", sensor="heading-ref"), tasks,
                        NavConfig(sensor="heading-ref", heading_error_deg=error), grid, seed=0, progress=False)
        arrivals.append(np.array([e.success for e in run.episodes]))
    assert (arrivals[0] != arrivals[1]).sum() <= 1 and arrivals[0].sum() >= 10
    with pytest.raises(ValueError, match="needs the strapdown sensor, not heading-ref"):
        make_navigator("mpsc+hard-iron", sensor="heading-ref")
    with pytest.raises(ValueError, match="fit-oracle reads the truth of its own sensor's core"):
        make_navigator("fit-oracle", sensor="heading-ref")


@pytest.mark.parametrize(("agent", "error", "mode"), [
    ("ppo-lstm", 0.0, "ned"), ("ppo-lstm", 0.01, "ned"), ("ppo-lstm", 0.1, "split"), ("ppo-lstm", 0.3, "body"),
    ("ppo", 0.01, "ned"), ("ppo", 0.1, "body"),  # a single model has no gate to split by
])
def test_the_default_chooses_its_reading_by_the_stated_error(grid: FieldGrid, agent: str, error: float,
                                                             mode: str) -> None:
    navigator = make_navigator(agent, sensor="heading-ref")
    assert isinstance(navigator, ReferencedChoice)
    navigator.bind(NavCore(1, NavConfig(sensor="heading-ref", heading_error_deg=error), grid))
    assert navigator.mode == mode


@pytest.mark.parametrize(("error", "mode"), [(0.01, "ned"), (0.05, "split"), (0.06, "body"), (0.1, "body")])
def test_away_from_home_the_default_flies_the_hull_reading_from_a_lower_error(grid: FieldGrid, error: float,
                                                                             mode: str) -> None:
    from geomagnav.field.world import world_regions

    navigator = make_navigator("ppo-lstm", sensor="heading-ref", region=dict(world_regions("held_out"))["Amazon"])
    assert isinstance(navigator, ReferencedChoice)
    navigator.bind(NavCore(1, NavConfig(sensor="heading-ref", heading_error_deg=error), grid))
    assert navigator.mode == mode


def test_the_default_keeps_most_targets_under_a_heading_error(grid: FieldGrid) -> None:
    """0.3° noise-free, 40 tasks: the default (the strapdown pair through the hull reading, its gate calling a
    clean sensor quiet) against the ned pair flown directly. Measured 80 against 23 % on 100 tasks
    (docs/navigators.md); asserted with a margin of 30 points, ~3 standard errors of the difference on 40
    tasks."""
    default, ned_pair = _default_and_ned_pair(grid, random_tasks(grid, 40, seed=9),
                                              NavConfig(sensor="heading-ref", heading_error_deg=0.3))
    assert np.mean([e.success for e in default]) >= np.mean([e.success for e in ned_pair]) + 0.30


def test_the_heading_reading_pair_is_shorter_at_100_nt_than_the_ned_pair(grid: FieldGrid) -> None:
    """An exact reference at 100 nT, the same 60 tasks: the default, whose noisy member reads the observed heading
    (north known from the start), against the ned pair, which must find north along its track. Measured 94.7 /
    69.4 against 90.0 / 58.7 % on 300 tasks (their cards); asserted SPL at least 4 points higher, ~2 standard
    errors of the paired difference on 60 tasks."""
    default, ned_pair = _default_and_ned_pair(grid, random_tasks(grid, 60, seed=5),
                                              NavConfig(sensor="heading-ref", heading_error_deg=0.0,
                                                        noise=parse_noise("100")))
    assert np.mean([e.spl for e in default]) >= np.mean([e.spl for e in ned_pair]) + 0.04


def _default_and_ned_pair(grid: FieldGrid, tasks: list, config: NavConfig) -> tuple[list, list]:
    """The episodes of ``--agent ppo-lstm --sensor heading-ref`` and of the ned pair flown directly (``--model
    ppo-lstm``) on the same ``tasks`` under ``config``, env seed 0."""
    runs = [run_tasks(make_navigator("ppo-lstm", model, sensor="heading-ref"), tasks, config, grid, seed=0,
                      progress=False) for model in (None, "ppo-lstm")]
    return runs[0].episodes, runs[1].episodes


def test_target_frame_puts_a_heading_error_across_the_targets_field() -> None:
    """The target's horizontal field along the first axis, nothing across; a reading equal to the target's but
    turned by ε has along H cos ε and across H sin ε (hand-computed), Z untouched. Tolerance 1e-9 nT: a few
    float64 units of the 20,000-nT components."""
    x_t, y_t, z_t, eps = 20_000.0, -1_500.0, -15_000.0, np.radians(0.3)
    turned = (x_t * np.cos(eps) - y_t * np.sin(eps), x_t * np.sin(eps) + y_t * np.cos(eps))  # reading = R(ε) B_t
    out = target_frame(np.array([[*turned, z_t, x_t, y_t, z_t]]))[0]
    h_t = np.hypot(x_t, y_t)
    np.testing.assert_allclose(out, [h_t * np.cos(eps), h_t * np.sin(eps), z_t, h_t, 0.0, z_t], atol=1e-9)


def test_mpsc_weighing_the_across_component_reaches_more_targets_under_a_heading_error(grid: FieldGrid) -> None:
    """0.3° noise-free, the same 60 tasks: MPSC told the reference's error (its across component weighed down)
    against the NED MPSC (``heading_error_deg=0``, steering by X and Y). Measured 59 against 22 % on 100 tasks
    (docs/navigators.md); asserted with a margin of 15 points, ~2 standard errors of the difference."""
    tasks = random_tasks(grid, 60, seed=7)
    config = NavConfig(sensor="heading-ref", heading_error_deg=0.3)
    sr = {}
    for told in (None, 0.0):
        run = run_tasks(MPSC(sensor="heading-ref", heading_error_deg=told), tasks, config, grid, seed=0,
                        progress=False, label="mpsc")
        sr[told] = np.mean([e.success for e in run.episodes])
    assert sr[None] >= sr[0.0] + 0.15


@pytest.mark.parametrize("error", [0.05, 0.15])
@pytest.mark.parametrize(("noise", "called", "pair"), [("none", QUIET, "body"), ("100", NOISY, "ned")])
def test_between_the_thresholds_each_vehicle_flies_the_pair_its_gate_calls_for(grid: FieldGrid, noise: str,
                                                                                called: int, pair: str,
                                                                                error: float) -> None:
    """0.05° and 0.15°: the strapdown pair's gate, on the hull's reading, calls a clean sensor quiet and a 100-nT
    one noisy (at 0.3° a gate on the NED reading, whose fit residual holds the error's drift, called clean
    sensors noisy), and from its call on each vehicle's action is the one its pair (the strapdown pair on the
    hull reading / the heading reference's own pair) gives from its own memory (asked on a copy, so that asking
    changes nothing): 8 vehicles, 30 steps."""
    navigator = make_navigator("ppo-lstm", sensor="heading-ref")
    core = NavCore(8, NavConfig(sensor="heading-ref", heading_error_deg=error, max_steps=40).replace(noise=noise),
                   grid, autoreset=False)
    navigator.bind(core)
    assert navigator.mode == "split"
    obs, state = core.reset(seed=11), None
    for step in range(30):
        before = copy.deepcopy(state)
        action, state = navigator.predict(obs, state, np.array([step == 0] * 8))
        decided = state.body.choice != UNDECIDED
        assert (state.body.choice[decided] == called).all()
        if step > 0 and decided.any():
            member = getattr(navigator, pair)
            expected, _ = member.predict(obs, copy.deepcopy(getattr(before, pair)), np.zeros(8, dtype=bool))
            np.testing.assert_array_equal(action[decided], expected[decided])
        obs, *_ = core.step(action)
    assert decided.all()
