"""The model card's schema: a card of an older version reads as today's, a newer one is refused."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

import pytest

from geomagnav.agents.card_schema import CARD_SCHEMA_VERSION, migrate

MODELS = Path(str(resources.files("geomagnav"))) / "models"


def test_an_unversioned_card_takes_the_meaning_its_keys_had_when_it_was_written() -> None:
    single = migrate({"format": "geomagnav-model", "algorithm": "ppo",
                      "env": {"measurement_frame": "ned", "grid": {"spacing_km": 2.0}}}, "old.json")
    assert single["schema_version"] == CARD_SCHEMA_VERSION == 2
    assert single["inputs"] == "navigator-features" and single["input_options"] == {}
    env = single["env"]
    assert env["sensor"] == "ned" and "measurement_frame" not in env and env["grid"]["field"] == "igrf14"
    assert env["external"] == "none" and env["bias_nT"] == [0.0, 0.0, 0.0]
    pair = migrate({"format": "geomagnav-model", "members": {"quiet": "a.json", "noisy": "b.json"},
                    "gate": {"threshold_nT": 5.0}}, "pair.json")
    assert pair["gate"] == {"line_fit": False, "threshold_nT": 5.0} and "inputs" not in pair
    assert "recipe" not in single and "recipe" not in pair  # neither records the command that trained it


def test_a_version_1_card_gets_its_recipe_from_the_keys_it_has() -> None:
    """Its budget and YAML come from its command: ``timesteps`` counts the steps trained, rounded up to whole
    updates; a DAgger card's ``imitation`` record loses its ``method`` and ``rounds``."""
    card = {"schema_version": 1, "format": "geomagnav-model", "algorithm": "ppo-lstm", "inputs": "ned-world",
            "input_options": {"residual_floor_nT": 1.0}, "env": {"sensor": "ned"}, "config": {"gamma": 0.99},
            "seed": 3, "timesteps": 1001472, "init": "ppo-lstm-world-dagger",
            "command": "geomagnav train --algo ppo-lstm --timesteps 1000000 --seed 3 --inputs ned-world "
                       "--init ppo-lstm-world-dagger --residual-floor 1 --config 'my configs/a.yaml' --world"}
    migrated = migrate(card, "old.json")
    assert migrated["schema_version"] == 2 and {k: migrated[k] for k in card if k != "schema_version"} == {
        k: v for k, v in card.items() if k != "schema_version"}
    assert migrated["recipe"] == {"algorithm": "ppo-lstm", "timesteps": 1000000, "seed": 3, "inputs": "ned-world",
                                  "input_options": {"residual_floor_nT": 1.0}, "nav": {"sensor": "ned"},
                                  "hyperparameters": {"gamma": 0.99}, "config_file": "my configs/a.yaml",
                                  "init": "ppo-lstm-world-dagger", "imitation": None}
    dagger = migrate({**card, "command": "geomagnav train --algo ppo --teacher fit --seed 3 --inputs ned-world",
                      "imitation": {"method": "dagger", "teacher": "fit", "rounds": 2}}, "old.json")
    assert dagger["recipe"]["imitation"] == {"teacher": "fit"} and dagger["recipe"]["timesteps"] == 1001472
    assert dagger["recipe"]["config_file"] is None


def test_a_current_card_is_read_as_it_is() -> None:
    card = {"schema_version": 2, "inputs": "ned-world", "input_options": {}, "gate": {"threshold_nT": 30.0},
            "members": {}}
    assert migrate(card, "new.json") == card


@pytest.mark.parametrize("version, message", [(3, "card schema 3, newer than this geomagnav reads (2)"),
                                              ("1", "schema_version must be a whole number"),
                                              (True, "schema_version must be a whole number"),
                                              (-1, "schema_version must be a whole number")])
def test_a_card_of_an_unknown_version_is_refused_in_one_line(version: object, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)) as caught:
        migrate({"schema_version": version}, "model.json")
    assert "model file model.json" in str(caught.value) and "\n" not in str(caught.value)


@pytest.mark.parametrize("card", sorted(MODELS.glob("*.json")), ids=lambda p: p.stem)
def test_every_shipped_card_reads_as_the_current_schema(card: Path) -> None:
    data = migrate(json.loads(card.read_text()), card)
    assert data["schema_version"] == CARD_SCHEMA_VERSION
    if "members" in data:
        assert isinstance(data["gate"]["line_fit"], bool) and "recipe" not in data
    else:
        assert data["inputs"] and isinstance(data["input_options"], dict) and data["recipe"]["nav"] == data["env"]
