"""``NAME+search``: a navigator circling at a minimum of the signature distance is sent away, and reaches
more targets of a strong crustal anomaly; nothing changes where it is not stuck."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from geomagnav.agents.base import Navigator, heading_to_action
from geomagnav.agents.calibrated import HardIronCalibrated
from geomagnav.agents.registry import make_navigator, navigator_spec
from geomagnav.agents.search import END_GAME_PATIENCE, LEG_KM, PATIENCE, StuckSearch
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec, Region

KURSK = Region(46.0, 56.0, 32.0, 42.0)
"""The Kursk magnetic anomaly, the strongest crustal field on land (WMMHR ~415 nT RMS over the box;
``python -m analysis.crust_scan``)."""
LEG_STEPS = int(np.ceil(LEG_KM / 5.0))


class Circling(Navigator):
    """Turns by the same angle every step at the middle step (a circle ~6 km across, or a straight line);
    records the episode starts it is given."""

    def __init__(self, turn_rad: float = 0.6, sensor: str = "ned") -> None:
        self.turn_rad, self.sensor, self.starts, self.shapes = turn_rad, sensor, [], []

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        n = len(observation)
        self.shapes.append(np.shape(observation))
        self.starts.append(np.zeros(n, bool) if episode_start is None else np.array(episode_start, bool))
        return np.repeat(heading_to_action(np.array([self.turn_rad]), np.array([4.0])), n, axis=0), state


def fly(navigator: StuckSearch, readings: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The actions (T, 2) of one vehicle given ``readings`` (T, 3) nT one after another."""
    state, actions = None, []
    for t, reading in enumerate(readings):
        obs = np.concatenate([reading, target])[None]
        action, state = navigator.predict(obs, state, np.array([t == 0]))
        actions.append(action[0])
    return np.array(actions)


TARGET = np.array([20000.0, -1000.0, -22000.0])
STUCK = TARGET + np.array([300.0, 400.0, 0.0])  # m = 500 nT wherever it goes


def test_a_navigator_circling_without_progress_is_sent_on_an_escape_leg_and_then_starts_afresh() -> None:
    inner = Circling()
    actions = fly(StuckSearch(inner), np.tile(STUCK, (PATIENCE + LEG_STEPS + 5, 1)), TARGET)
    own = actions[:PATIENCE]
    np.testing.assert_allclose(own, np.repeat(actions[:1], PATIENCE, axis=0))  # the inner's circle
    leg = actions[PATIENCE:PATIENCE + LEG_STEPS]
    assert (leg[:, 1] == 1.0).all()  # the longest step all the way
    np.testing.assert_allclose(leg[1:, 0], 0.0, atol=1e-6)  # one turn onto the leg, then straight on
    starts = np.array([s[0] for s in inner.starts])
    assert np.flatnonzero(starts).tolist() == [0, PATIENCE + LEG_STEPS]  # its episode begins again after it
    np.testing.assert_allclose(actions[PATIENCE + LEG_STEPS:], np.repeat(actions[:1], 5, axis=0))


@pytest.mark.parametrize("case", ["noisy reading", "flying straight"])
def test_it_does_not_escape_on_a_noisy_sensor_or_while_it_moves_on(case: str) -> None:
    """On a noisy sensor a slow approach looks stuck; a vehicle flying on across a ridge of m is not circling."""
    steps = 3 * (PATIENCE + LEG_STEPS)
    readings = np.tile(STUCK, (steps, 1))
    inner = Circling()
    if case == "noisy reading":
        readings = readings + np.random.default_rng(0).normal(0.0, 100.0, readings.shape)
    else:
        inner = Circling(turn_rad=0.0)
    actions = fly(StuckSearch(inner), readings, TARGET)
    assert (actions[:, 1] < 1.0).all()  # never a leg's longest step: the inner navigator flew throughout
    assert sum(s[0] for s in inner.starts) == 1


class ComesBack(Circling):
    """Circles through its first episode; in each later one turns about at its first step and flies straight
    on: back along the escape leg that brought it there, over the trap it left."""

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        super().predict(observation, state, episode_start, deterministic)
        episodes = sum(int(s[0]) for s in self.starts)
        turn = self.turn_rad if episodes == 1 else np.pi if self.starts[-1][0] else 0.0
        return heading_to_action(np.array([turn]), np.array([4.0])), state


@pytest.mark.parametrize("revisit_km", [0.0, 30.0])
def test_a_vehicle_back_at_a_trap_it_escaped_escapes_again_at_once_with_revisits(revisit_km: float) -> None:
    """After its escape leg (150 km) the vehicle flies straight back, 4 km a step, m as flat as at the trap.
    Moving on, it is never circling; with revisits it escapes again once it is back within 30 km of the trap:
    (150 − 30) / 4 = 30 steps after its fresh start, give or take the circle's few km."""
    inner = ComesBack()
    fly(StuckSearch(inner, revisit_km=revisit_km), np.tile(STUCK, (PATIENCE + 2 * LEG_STEPS + 45, 1)), TARGET)
    starts = np.flatnonzero([s[0] for s in inner.starts]).tolist()
    assert starts[:2] == [0, PATIENCE + LEG_STEPS]
    if revisit_km == 0.0:
        assert len(starts) == 2  # flying on is not being stuck
    else:
        back = starts[2] - LEG_STEPS - starts[1]  # the steps from its fresh start to the second escape
        assert len(starts) == 3 and 27 <= back <= 33


def test_revisits_need_a_radius_of_zero_or_more() -> None:
    with pytest.raises(ValueError, match="revisit_km >= 0"):
        StuckSearch(Circling(), revisit_km=-1.0)


def test_the_wrapped_navigator_reads_a_heading_references_observation_whole() -> None:
    inner = Circling(sensor="heading-ref")
    obs = np.concatenate([np.tile(np.concatenate([STUCK, TARGET]), (3, 1)), np.zeros((3, 1))], axis=1)
    StuckSearch(inner).predict(obs, None, np.ones(3, bool))
    assert inner.shapes == [(3, 7)]  # its observed heading too


@pytest.mark.parametrize("settles_at, patience", [(600.0, PATIENCE), (400.0, END_GAME_PATIENCE)])
def test_in_the_end_game_it_circles_longer_before_it_escapes(settles_at: float, patience: int) -> None:
    """m falls smoothly from 5000 nT and settles: above a tenth of its start value the vehicle is stuck after
    ``PATIENCE`` steps without progress, below it (the end game, where a navigator near its target may circle
    a while) after ``END_GAME_PATIENCE``; the smoothed m takes some steps to settle (progress while it falls)."""
    t = np.arange(END_GAME_PATIENCE + 80)[:, None]
    readings = TARGET + np.array([0.6, 0.8, 0.0]) * (settles_at + (5000.0 - settles_at) * np.exp(-t / 5.0))
    actions = fly(StuckSearch(Circling()), readings, TARGET)
    first_leg = np.flatnonzero(actions[:, 1] == 1.0)[0]
    assert patience <= first_leg < patience + 40


def test_a_place_where_h_and_z_match_is_left_after_the_end_games_patience() -> None:
    """An H/Z ghost: the reading turned 20° from the target's signature in the horizontal, H and Z equal. Under
    strapdown and a heading reference ``m`` compares H and Z (a heading reference's error turns X and Y at the
    target itself): 0 there, the end game, yet the env's arrival test does not pass, and after circling
    ``END_GAME_PATIENCE`` steps it leaves."""
    c, s = np.cos(np.radians(20.0)), np.sin(np.radians(20.0))
    ghost = np.array([c * TARGET[0] - s * TARGET[1], s * TARGET[0] + c * TARGET[1], TARGET[2]])
    obs = np.concatenate([ghost, TARGET, [0.0]])[None]
    for sensor, columns in (("heading-ref", 7), ("strapdown", 6)):
        navigator, state, legs = StuckSearch(Circling(sensor=sensor)), None, []
        for t in range(END_GAME_PATIENCE + 2):
            action, state = navigator.predict(obs[:, :columns], state, np.array([t == 0]))
            legs.append(action[0, 1] == 1.0)
        assert np.flatnonzero(legs).tolist() == [END_GAME_PATIENCE, END_GAME_PATIENCE + 1]


def test_on_the_kursk_anomaly_it_reaches_more_targets_than_the_navigator_it_wraps() -> None:
    """``filter-oracle`` (the true local gradient) follows the field into the anomaly's local minima; measured
    on these 60 tasks 25 arrivals alone and 44 with the search. The margin is half of that gain, so rounding on
    another CPU cannot decide it."""
    config = NavConfig(grid=GridSpec(region=KURSK, field="wmmhr"))
    grid = FieldGrid.load(config.grid)
    tasks = random_tasks(grid, 60, seed=1)
    alone, searching = (sum(ep.success for ep in run_tasks(make_navigator(name), tasks, config, grid, seed=1,
                                                          progress=False).episodes)
                        for name in ("filter-oracle", "filter-oracle+search"))
    assert searching >= alone + 9


def test_any_navigator_takes_the_suffix() -> None:
    assert navigator_spec("ppo-lstm+search").kind == "learned"
    mpsc = make_navigator("mpsc+search")
    assert isinstance(mpsc, StuckSearch) and mpsc.name == "mpsc+search" and not mpsc.privileged
    assert make_navigator("filter-oracle+search").privileged
    calibrated = make_navigator("mpsc+hard-iron+search", sensor="strapdown")
    assert isinstance(calibrated, StuckSearch) and isinstance(calibrated.inner, HardIronCalibrated)
    with pytest.raises(ValueError, match="unknown agent"):
        make_navigator("nope+search")


@pytest.mark.parametrize("args", [dict(patience=0), dict(improve=1.0), dict(leg_km=0.0), dict(max_escapes=-1)])
def test_parameters_that_cannot_search_are_refused(args: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="search needs"):
        StuckSearch(Circling(), **args)


def fly_field(navigator: StuckSearch, gradient: np.ndarray, target_at: np.ndarray, steps: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """One vehicle in a linear field X, Y, Z = TARGET + ``gradient`` (3×2, nT/km) · (place − ``target_at``), flown
    from (0, 0) heading north with the env's kinematics before binding (turns of ±π, steps of 3–5 km): its
    places (T+1, 2) km and actions (T, 2)."""
    state, place, heading, places, actions = None, np.zeros(2), 0.0, [np.zeros(2)], []
    for t in range(steps):
        obs = np.concatenate([TARGET + gradient @ (place - target_at), TARGET])[None]
        action, state = navigator.predict(obs, state, np.array([t == 0]))
        heading += float(action[0, 0]) * np.pi
        place = place + (4.0 + float(action[0, 1])) * np.array([np.cos(heading), np.sin(heading)])
        places.append(place)
        actions.append(action[0])
    return np.array(places), np.array(actions)


VALLEY = np.array([[8.0, 0.2], [2.0, 0.0], [-6.0, 0.4]])
"""A field that changes 10 nT/km north–south and ~0.45 nT/km east–west: a valley of m whose floor runs east."""


@pytest.mark.parametrize("sensor", ["ned", "strapdown"])
def test_a_vehicle_stuck_on_a_valley_floor_walks_along_it_and_starts_afresh_where_m_has_fallen(sensor: str) -> None:
    """The inner navigator circles; the target lies 150 km east along the floor, where m is ~67 nT at the circle.
    The fit finds the valley (its singular values ~0.04 apart), and the vehicle walks east or west along the floor
    (here west first, to the escape's side, turning back after 250 km), and hands over once m, ~0.45 nT a km along
    the floor, has fallen by 30 %: some 100 km short of the target, near the floor. Circling there again, it walks
    on (three walks at most). A strapdown search compares H and Z, whose gradient here is as nearly rank one."""
    inner = Circling(sensor=sensor)
    places, actions = fly_field(StuckSearch(inner, walk_ratio=0.3), VALLEY, np.array([0.0, 150.0]), 240)
    starts = np.flatnonzero([s[0] for s in inner.starts]).tolist()
    assert starts[0] == 0 and 2 <= len(starts) <= 4
    handed = places[starts[1]]
    assert 30.0 < handed[1] < 70.0 and abs(handed[0]) < 10.0  # east, on the floor; 0.7 of m left
    walk = actions[PATIENCE:starts[1]]
    assert (walk[:, 1] == 1.0).all()  # the longest step throughout
    along = np.diff(places[PATIENCE + 1:starts[1] + 1], axis=0)
    assert np.all(np.abs(along[5:, 0]) < 0.5 * np.abs(along[5:, 1]))  # along the valley, not across it


def test_a_trap_in_a_field_that_changes_both_ways_is_left_on_a_straight_leg() -> None:
    """The same, in a field whose gradient is as strong east–west as north–south: no valley, so an escape leg."""
    inner = Circling()
    round_field = np.array([[8.0, 0.0], [0.0, 8.0], [-6.0, 6.0]])
    _, walking = fly_field(StuckSearch(inner, walk_ratio=0.3), round_field, np.array([0.0, 150.0]), 80)
    _, legs = fly_field(StuckSearch(Circling()), round_field, np.array([0.0, 150.0]), 80)
    np.testing.assert_allclose(walking, legs, rtol=0.0, atol=1e-9)


def test_valley_walks_need_a_ratio_under_one_and_a_length() -> None:
    for args in (dict(walk_ratio=1.0), dict(walk_ratio=-0.1), dict(walk_km=0.0)):
        with pytest.raises(ValueError, match="valley walks need"):
            StuckSearch(Circling(), **args)
