"""One registry of classical and learned navigators."""

from __future__ import annotations

import pytest

from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.registry import NAVIGATORS, NavigatorSpec, make_navigator, navigator_names


@pytest.mark.parametrize("name", navigator_names("classical"))
def test_a_classical_spec_says_what_its_navigator_is(name: str) -> None:
    navigator = make_navigator(name)
    assert navigator.privileged == NAVIGATORS[name].privileged == name.endswith("-oracle")
    with pytest.raises(ValueError, match="takes no model file"):
        make_navigator(name, "ppo-lstm-noisefree")


def test_learned_specs_load_the_shipped_model_by_default_or_the_one_named() -> None:
    assert navigator_names("learned") == ["ppo", "ppo-lstm"]
    assert make_navigator("ppo").name == "ppo"
    member = make_navigator("ppo-lstm", "ppo-lstm-noisefree")
    assert isinstance(member, LearnedNavigator) and member.inputs == "estimator-uncertainty"


def test_unknown_names_and_mislabelled_oracles_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown agent 'nope'; choose from ppo, ppo-lstm, mpsc"):
        make_navigator("nope")
    with pytest.raises(ValueError, match="end in -oracle"):
        NavigatorSpec("peek", lambda model, seed: make_navigator("mpsc"), "classical", "x", privileged=True)
