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
from geomagnav.inputs.estimator import P_RESIDUAL_FLOOR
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
    """An unversioned card (from before input options) flies the defaults, as its migration says; a card of
    today's schema states its options, and one without them is refused in one line."""
    old = _card_with(tmp_path)
    old.write_text(json.dumps({k: v for k, v in json.loads(old.read_text()).items() if k != "schema_version"}))
    assert make_navigator("ppo-lstm", old).kind.options == InputOptions()
    floored = make_navigator("ppo-lstm", _card_with(tmp_path, input_options={"residual_floor_nT": 1.0}))
    assert floored.kind.options.residual_floor_nT == 1.0 and floored.kind.params[P_RESIDUAL_FLOOR] == 1.0
    with pytest.raises(ValueError, match=r"model file .*model\.json: its card has no 'input_options'$"):
        make_navigator("ppo-lstm", _card_with(tmp_path))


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
