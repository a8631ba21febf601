"""A model's card states how its inputs are computed (``input_options``); the navigator flies with them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.loading import shipped_model
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig, NavCore
from geomagnav.inputs.env import InputEnv
from geomagnav.inputs.kinds import InputOptions, input_kind


def _card_with(tmp_path: Path, **extra: object) -> Path:
    """A copy of a shipped card in ``tmp_path`` without its input options, with ``extra`` keys."""
    card = shipped_model("ppo-lstm-noisefree")
    assert card is not None
    data = json.loads(card.read_text())
    shutil.copy(card.with_name(data["weights"]), tmp_path)
    path = tmp_path / "model.json"
    data.pop("input_options", None)
    path.write_text(json.dumps({**data, **extra}))
    return path


def test_a_card_without_input_options_flies_the_defaults_and_one_with_them_flies_them(tmp_path: Path) -> None:
    assert make_navigator("ppo-lstm", _card_with(tmp_path)).kind.options == InputOptions()
    floored = make_navigator("ppo-lstm", _card_with(tmp_path, input_options={"residual_floor_nT": 1.0}))
    assert floored.kind.options.residual_floor_nT == 1.0 and floored.kind.params[8] == 1.0
    far = make_navigator("ppo-lstm", _card_with(tmp_path, input_options={"far_km": 30}))
    assert far.kind.options == InputOptions(far_km=30.0) and far.kind.params[9] == 30.0


def test_a_card_with_an_unknown_input_option_is_refused_naming_the_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"model file .*model\.json: unknown input option"):
        make_navigator("ppo-lstm", _card_with(tmp_path, input_options={"floor": 1.0}))


def test_the_training_env_keeps_a_configured_kinds_options(grid) -> None:
    kind = input_kind("estimator-uncertainty", "ned", InputOptions(residual_floor_nT=1.0))
    env = InputEnv(NavCore(2, NavConfig(grid=grid.spec), grid), kind)
    assert env.kind.options == kind.options
    assert np.isfinite(env.reset(seed=0)).all()


def test_the_shipped_paper_quiet_member_flies_with_the_floor_it_was_trained_with() -> None:
    navigator = make_navigator("ppo-lstm", "ppo-lstm-noisefree")
    assert navigator.kind.options.residual_floor_nT == 1.0


@pytest.mark.parametrize(("kind", "distances"), [
    # the two fits' ‖Δp*‖ (estimator features 5, 15), ‖Δp_u‖ and ellipse axes (23–25, 30–32), after 14 inputs
    ("estimator-uncertainty", [19, 29, 37, 38, 39, 44, 45, 46]),
    # the same after 8, then the Kalman aim's ‖aim‖, ‖d‖ and ellipse axes (aim features 2, 5, 6, 7 after 45)
    ("strapdown-kalman", [13, 23, 31, 32, 33, 38, 39, 40, 47, 50, 51, 52]),
])
def test_far_estimates_level_off_as_the_option_states_and_nothing_else_moves(grid, kind: str,
                                                                             distances: list[int]) -> None:
    """With ``far_km`` each log(1 + x) of a distance or spread becomes log(1 + x / (1 + x / far)) of the same x;
    the Kalman aim's far end (its lookahead) moves the aim's own three features only."""
    sensor = "strapdown" if kind.startswith("strapdown") else "ned"
    core = NavCore(8, NavConfig(grid=grid.spec, sensor=sensor), grid, autoreset=False)
    plain, far = input_kind(kind, sensor), input_kind(kind, sensor, InputOptions(far_km=30.0))
    sp, sf = plain.start(8), far.start(8)
    rng = np.random.default_rng(1)
    obs, action = core.reset(seed=1), np.zeros((8, 2))
    checked = 0
    for t in range(40):
        xp = plain.step(sp, obs, action, np.full(8, t == 0)).astype(np.float64)
        xf = far.step(sf, obs, action, np.full(8, t == 0)).astype(np.float64)
        aim = [45, 46, 47] if kind == "strapdown-kalman" else []
        others = [c for c in range(plain.width) if c not in distances and c not in aim]
        np.testing.assert_array_equal(xf[:, others], xp[:, others])  # the same kernels on the same numbers
        levelled = [c for c in distances if c not in aim]
        x = np.expm1(xp[:, levelled])
        # float32 inputs: a relative 1e-6 covers their rounding on both sides
        np.testing.assert_allclose(xf[:, levelled], np.log1p(x / (1 + x / 30.0)), rtol=1e-6, atol=1e-6)
        checked += int((x > 30).sum())
        action = rng.uniform(-1, 1, (8, 2))
        obs = core.step(action)[0]
    assert checked > 0  # some estimates were far enough to level off
