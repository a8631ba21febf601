"""The noise-gated pair: it picks the member for the sensor it reads, and steers exactly as that member."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pair_cards import write_pair_card

from geomagnav.agents.gated import NOISY, QUIET, UNDECIDED, NoiseGatedNavigator
from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid

MEMBERS = {"quiet": "ppo-lstm-noisefree", "noisy": "ppo-lstm-dagger-noise"}


def _pair_card(folder: Path, **gate: float | str | bool) -> Path:
    """A pair card beside copies of two shipped models."""
    return write_pair_card(folder, MEMBERS, **gate)


def test_without_noise_the_pair_flies_exactly_as_its_quiet_member(tmp_path: Path, grid: FieldGrid) -> None:
    pair = load_learned_navigator("ppo-lstm", _pair_card(tmp_path))
    assert isinstance(pair, NoiseGatedNavigator)
    tasks = random_tasks(grid, 20, seed=5)
    a = run_tasks(pair, tasks, NavConfig(), grid, seed=5, progress=False)
    b = run_tasks(load_learned_navigator("ppo-lstm", MEMBERS["quiet"]), tasks, NavConfig(), grid, seed=5,
                  progress=False)
    for ea, eb in zip(a.episodes, b.episodes, strict=True):
        np.testing.assert_array_equal(ea.trajectory, eb.trajectory)
    assert a.metrics()["sr"] >= 0.8  # and it navigates (the quiet member's card: 96 % on Table 2)


def test_each_vehicle_chooses_by_its_own_sensor_noise(tmp_path: Path, grid: FieldGrid) -> None:
    """Half the episodes noise-free, half at 100 nT (per-episode noise scales 0 or 1): by step 20 every
    vehicle has picked the member of its own sensor, read from its own estimator's residual."""
    pair = load_learned_navigator("ppo-lstm", _pair_card(tmp_path))
    core = NavCore(40, NavConfig(noise_scales=(0.0, 1.0)).replace(noise=100), grid, autoreset=False)
    obs, state, start = core.reset(seed=3), None, np.ones(40, dtype=bool)
    for _ in range(20):
        action, state = pair.predict(obs, state, start)
        start[:] = False
        np.testing.assert_array_equal(state.quiet.memory.previous_action, action)  # both told the action taken
        np.testing.assert_array_equal(state.noisy.memory.previous_action, action)
        obs, *_ = core.step(action)
    noisy = core.noise_scale > 0
    assert 5 < noisy.sum() < 35  # both kinds of sensor in the batch
    np.testing.assert_array_equal(state.choice, np.where(noisy, NOISY, QUIET))


def test_led_by_the_noisy_member_a_noisy_sensor_flies_exactly_as_that_member(tmp_path: Path,
                                                                            grid: FieldGrid) -> None:
    """``lead="noisy"``: the noisy member steers until the gate decides, so at 100 nT (where it is chosen)
    the pair's tracks are the noisy member's alone, from the first step; noise-free the quiet one takes over."""
    pair = load_learned_navigator("ppo-lstm", _pair_card(tmp_path, lead="noisy"))
    assert isinstance(pair, NoiseGatedNavigator) and pair.lead == "noisy"
    tasks = random_tasks(grid, 12, seed=6)
    noisy = NavConfig().replace(noise=100)
    a = run_tasks(pair, tasks, noisy, grid, seed=6, progress=False)
    b = run_tasks(load_learned_navigator("ppo-lstm", MEMBERS["noisy"]), tasks, noisy, grid, seed=6, progress=False)
    for ea, eb in zip(a.episodes, b.episodes, strict=True):
        np.testing.assert_array_equal(ea.trajectory, eb.trajectory)
    core = NavCore(6, NavConfig(), grid, autoreset=False)
    obs, state = core.reset(seed=2), None
    for t in range(25):  # this noisy member flies straight: its fit takes ~12 steps to be conditioned
        action, state = pair.predict(obs, state, np.full(6, t == 0))
        obs, *_ = core.step(action)
    assert (state.choice == QUIET).all()
    with pytest.raises(ValueError, match="lead must be one of quiet, noisy"):
        load_learned_navigator("ppo-lstm", _pair_card(tmp_path, lead="both"))


def test_a_high_threshold_keeps_the_quiet_member_under_noise(tmp_path: Path, grid: FieldGrid) -> None:
    pair = load_learned_navigator("ppo-lstm", _pair_card(tmp_path, threshold_nT=1e6))
    core = NavCore(8, NavConfig().replace(noise=100), grid, autoreset=False)
    obs, state = core.reset(seed=0), None
    for t in range(20):
        action, state = pair.predict(obs, state, np.full(8, t == 0))
        obs, *_ = core.step(action)
    assert (state.choice == QUIET).all()


@pytest.mark.parametrize(("members", "message"), [
    ({"quiet": "ppo-lstm-noisefree.json"}, "must name a 'quiet' and a 'noisy'"),
    ({"quiet": "ppo-lstm-noisefree.json", "noisy": "missing.json"}, "noisy member 'missing.json' is missing"),
    ({"quiet": "ppo-lstm-noisefree.json", "noisy": "pair.json"}, "noisy member 'pair.json' is the pair itself"),
])
def test_bad_pair_cards_give_clear_errors(tmp_path: Path, members: dict[str, str], message: str) -> None:
    path = _pair_card(tmp_path)
    card = json.loads(path.read_text())
    path.write_text(json.dumps({**card, "members": members}))
    with pytest.raises(ValueError, match=message):
        load_learned_navigator("ppo-lstm", path)


def test_pairs_naming_each_other_are_refused(tmp_path: Path) -> None:
    a = _pair_card(tmp_path)
    b = tmp_path / "other.json"
    card = json.loads(a.read_text())
    b.write_text(json.dumps({**card, "members": {"quiet": "pair.json", "noisy": "ppo-lstm-dagger-noise.json"}}))
    a.write_text(json.dumps({**card, "members": {"quiet": "other.json", "noisy": "ppo-lstm-dagger-noise.json"}}))
    with pytest.raises(ValueError, match=r"quiet member 'other\.json' is itself a pair"):
        load_learned_navigator("ppo-lstm", a)


def test_members_need_estimator_inputs() -> None:
    """A member fed navigator features has no fit residual for the gate to read: refused. (No such model
    is shipped; the noisy member's policy stands in, as the check reads the inputs, not the weights.)"""
    from geomagnav.agents.learned import LearnedNavigator

    estimator = load_learned_navigator("ppo-lstm", MEMBERS["noisy"])
    navigator_features = LearnedNavigator("ppo-lstm", estimator.policy, "navigator-features")
    with pytest.raises(ValueError, match="estimator inputs"):
        NoiseGatedNavigator("x", navigator_features, estimator)


class _Scripted:
    """A stand-in policy: turning by ``drift`` (an action, π rad a unit) for ``straight`` decisions, then by 0.2."""

    def __init__(self, straight: int, drift: float = 0.0) -> None:
        self.straight, self.drift, self.t = straight, drift, 0

    def predict(self, x: np.ndarray, state: object, starts: np.ndarray, deterministic: bool = True) -> tuple:
        self.t += 1
        turn = self.drift if self.t <= self.straight else 0.2
        return np.tile(np.float32([turn, 0.0]), (len(x), 1)), None


@pytest.mark.parametrize(("noise", "expected"), [("100", NOISY), ("none", QUIET)])
def test_with_line_fit_a_vehicle_flying_straight_decides_at_step_4(grid: FieldGrid, noise: str,
                                                                   expected: int) -> None:
    """Flying straight, the positions lie on a line and the 2-D fit does not exist, but the fit along the
    track has a residual: the gate decides at step 4, noisy at 100 nT, quiet on a clean sensor."""
    from geomagnav.agents.learned import LearnedNavigator

    quiet = LearnedNavigator("quiet", _Scripted(straight=20), "estimator-features")
    noisy = LearnedNavigator("noisy", _Scripted(straight=20), "estimator-uncertainty")
    pair = NoiseGatedNavigator("pair", quiet, noisy, line_fit=True)
    core = NavCore(8, NavConfig().replace(noise=noise), grid, autoreset=False)
    obs, state = core.reset(seed=1), None
    for t in range(6):
        action, state = pair.predict(obs, state, np.full(8, t == 0))
        assert (state.choice == (UNDECIDED if t < 4 else expected)).all(), t
        assert (state.noisy.inputs[:, pair.noisy.kind.long_fit + 3:pair.noisy.kind.long_fit + 10] == 0).all()
        obs, *_ = core.step(action)


@pytest.mark.parametrize(("noise", "expected"), [("30", NOISY), ("none", QUIET)])
def test_a_nearly_straight_vehicle_is_gated_at_a_few_nt(grid: FieldGrid, noise: str, expected: int) -> None:
    """Drifting by ~1.8° a step its positions spread ~0.1 km across the track, too little for the 2-D fit:
    the gate reads the fit along both axes at step 4, and a 3 nT threshold tells 30 nT from a clean sensor."""
    from geomagnav.agents.learned import LearnedNavigator

    quiet = LearnedNavigator("quiet", _Scripted(straight=20, drift=0.01), "estimator-features")
    noisy = LearnedNavigator("noisy", _Scripted(straight=20, drift=0.01), "estimator-uncertainty")
    pair = NoiseGatedNavigator("pair", quiet, noisy, threshold_nT=3.0, lead="noisy", line_fit=True)
    core = NavCore(8, NavConfig().replace(noise=noise), grid, autoreset=False)
    obs, state = core.reset(seed=1), None
    for t in range(5):
        action, state = pair.predict(obs, state, np.full(8, t == 0))
        obs, *_ = core.step(action)
    fit = state.noisy.inputs[:, pair.noisy.kind.long_fit:]
    assert (fit[:, 3:5] == 0).all() and ((0.05 < fit[:, 8]) & (fit[:, 8] < 1.0)).all()  # no 2-D fit; spread, km
    assert (state.choice == expected).all()


def test_without_line_fit_no_decision_while_the_plane_fit_does_not_exist(grid: FieldGrid) -> None:
    """The paper-region pair's rule: flying straight, a vehicle waits for a fit in two dimensions (at 100 nT
    it must not be taken for a clean one meanwhile); it decides once it has turned."""
    from geomagnav.agents.learned import LearnedNavigator

    quiet = LearnedNavigator("quiet", _Scripted(straight=9), "estimator-features")
    noisy = LearnedNavigator("noisy", _Scripted(straight=0), "estimator-uncertainty")
    pair = NoiseGatedNavigator("pair", quiet, noisy, line_fit=False)
    core = NavCore(4, NavConfig().replace(noise=100), grid, autoreset=False)
    obs, state = core.reset(seed=1), None
    for t in range(14):
        action, state = pair.predict(obs, state, np.full(4, t == 0))
        if t == 8:
            assert (state.choice == UNDECIDED).all()  # step 9: still on a straight line
        obs, *_ = core.step(action)
    assert (state.choice == NOISY).all()


def test_line_fit_is_read_from_the_card_and_false_where_it_is_missing(tmp_path: Path) -> None:
    assert not load_learned_navigator("ppo-lstm", _pair_card(tmp_path)).line_fit  # cards written before it
    assert load_learned_navigator("ppo-lstm", _pair_card(tmp_path, line_fit=True)).line_fit
    assert not load_learned_navigator("ppo-lstm", "ppo-lstm").line_fit  # the paper-region pair's rule
    assert load_learned_navigator("ppo-lstm", "ppo-lstm-strapdown").line_fit
    with pytest.raises(ValueError, match="gate line_fit must be true or false, got 'yes'"):
        load_learned_navigator("ppo-lstm", _pair_card(tmp_path, line_fit="yes"))


def test_episode_start_of_the_wrong_length_is_refused() -> None:
    from geomagnav.agents.base import as_batch

    obs = np.zeros((3, 6))
    assert as_batch(obs, True)[1].tolist() == [True] * 3
    assert as_batch(obs, np.array([True, False, True]))[1].tolist() == [True, False, True]
    with pytest.raises(ValueError, match="one per observation"):
        as_batch(obs, np.array([True, False]))


@pytest.mark.parametrize(("gate", "message"), [
    ({"threshold_nT": float("nan")}, "threshold_nT must be a number of nT > 0, got nan"),
    ({"threshold_nT": -5}, "threshold_nT must be a number of nT > 0, got -5"),
    ({"threshold_nT": 0}, "threshold_nT must be a number of nT > 0, got 0"),
    ({"threshold_nT": "10"}, "threshold_nT must be a number of nT > 0, got '10'"),
    ({"threshold_nT": [10]}, r"threshold_nT must be a number of nT > 0, got \[10\]"),
    ({"threshold_nT": True}, "threshold_nT must be a number of nT > 0, got True"),
    ({"decide_at_step": 2.5}, "decide_at_step must be an integer >= 4, got 2.5"),
    ({"decide_at_step": 3}, "decide_at_step must be an integer >= 4, got 3"),
    ({"decide_at_step": None}, "decide_at_step must be an integer >= 4, got None"),
])
def test_gate_values_of_the_wrong_type_or_range_are_refused(tmp_path: Path, gate: dict, message: str) -> None:
    path = _pair_card(tmp_path)
    card = json.loads(path.read_text())
    path.write_text(json.dumps({**card, "gate": {**card["gate"], **gate}}))
    with pytest.raises(ValueError, match=message):
        load_learned_navigator("ppo-lstm", path)


def test_a_gate_that_is_not_an_object_is_refused(tmp_path: Path) -> None:
    path = _pair_card(tmp_path)
    path.write_text(json.dumps({**json.loads(path.read_text()), "gate": [10, 4]}))
    with pytest.raises(ValueError, match="'gate' must be an object, got list"):
        load_learned_navigator("ppo-lstm", path)


@pytest.mark.parametrize("threshold", [float("nan"), -5.0, 0.0, float("inf")])
def test_the_navigator_itself_refuses_a_threshold_that_cannot_gate(threshold: float) -> None:
    member = load_learned_navigator("ppo-lstm", MEMBERS["noisy"])
    assert isinstance(member, LearnedNavigator)
    with pytest.raises(ValueError, match="threshold_nT must be a number of nT > 0"):
        NoiseGatedNavigator("pair", member, member, threshold_nT=threshold)


@pytest.mark.parametrize("where", ["../outside.json", "/etc/passwd", "sub/../../outside.json", 7])
def test_members_must_lie_inside_the_cards_folder(tmp_path: Path, where: object) -> None:
    folder = tmp_path / "cards"
    folder.mkdir()
    path = _pair_card(folder)
    shutil.copy(folder / "ppo-lstm-noisefree.json", tmp_path / "outside.json")  # a real card, out of bounds
    card = json.loads(path.read_text())
    path.write_text(json.dumps({**card, "members": {**card["members"], "quiet": where}}))
    with pytest.raises(ValueError, match=r"outside the card's folder|must be a file name"):
        load_learned_navigator("ppo-lstm", path)


def test_a_card_whose_inputs_do_not_match_its_weights_is_refused_at_load(tmp_path: Path) -> None:
    """The weights take 49 inputs (estimator-uncertainty); a card claiming estimator-features (35) used
    to load and fail part-way through the first step with a reshape error."""
    _pair_card(tmp_path)
    card = tmp_path / "ppo-lstm-dagger-noise.json"
    card.write_text(json.dumps({**json.loads(card.read_text()), "inputs": "estimator-features"}))
    with pytest.raises(ValueError, match=r"inputs 'estimator-features' are 35 numbers, but its weights "
                                         r"ppo-lstm-dagger-noise\.safetensors take 49"):
        load_learned_navigator("ppo-lstm", card)


def test_a_card_naming_a_parallel_member_or_gate_is_refused_in_one_line(tmp_path: Path) -> None:
    """A pair has a quiet and a noisy member only: a card naming a ``parallel`` member, or a gate key of one,
    is refused naming the file, as is any other extra member."""
    for card, message in (
            (write_pair_card(tmp_path, {**MEMBERS, "parallel": MEMBERS["quiet"]}, "trio.json"),
             "a pair has no 'parallel' member, only a 'quiet' and a 'noisy' one"),
            (_pair_card(tmp_path, parallel_deg=5.0), "a pair's gate has no 'parallel_deg'"),
            (write_pair_card(tmp_path, {**MEMBERS, "spare": MEMBERS["quiet"]}, "spare.json"),
             "'members' must name a 'quiet' and a 'noisy' model card")):
        with pytest.raises(ValueError) as refused:
            load_learned_navigator("ppo-lstm", card)
        assert str(refused.value).startswith(f"model file {card}: {message}") and "\n" not in str(refused.value)


def test_a_pair_flies_the_sensor_that_feeds_both_its_members() -> None:
    """A ned member beside one that reads a heading reference: the pair flies ``heading-ref``, whose first six
    columns are ned's; members no one sensor feeds are refused."""
    from geomagnav.agents.gated import pair_sensor

    assert pair_sensor("ned", "heading-ref") == "heading-ref" and pair_sensor("heading-ref", "ned") == "heading-ref"
    assert pair_sensor("strapdown", "strapdown") == "strapdown"
    assert pair_sensor("ned", "strapdown") is None
    quiet, noisy = load_learned_navigator("ppo-lstm", "ppo-lstm-noisefree"), load_learned_navigator(
        "ppo-lstm", "ppo-lstm-heading-ref-noise")
    assert NoiseGatedNavigator("pair", quiet, noisy).sensor == "heading-ref"
    with pytest.raises(ValueError, match="members that one sensor feeds, not ned and strapdown"):
        NoiseGatedNavigator("pair", quiet, load_learned_navigator("ppo-lstm", "ppo-lstm-strapdown-noise"))
