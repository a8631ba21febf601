"""The model card's schema: a card of an older version reads as today's, a newer one is refused."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

import pytest

from geomagnav.agents.card_schema import CARD_SCHEMA_VERSION, migrate
from geomagnav.inputs.kinds import DEFAULT_INPUTS

MODELS = Path(str(resources.files("geomagnav"))) / "models"


def test_an_unversioned_card_takes_the_meaning_its_keys_had_when_it_was_written() -> None:
    single = migrate({"format": "geomagnav-model", "algorithm": "ppo",
                      "env": {"measurement_frame": "ned", "grid": {"spacing_km": 2.0}}}, "old.json")
    assert single["schema_version"] == CARD_SCHEMA_VERSION == 1
    assert single["inputs"] == DEFAULT_INPUTS and single["input_options"] == {}
    env = single["env"]
    assert env["sensor"] == "ned" and "measurement_frame" not in env and env["grid"]["field"] == "igrf14"
    assert env["external"] == "none" and env["bias_nT"] == [0.0, 0.0, 0.0]
    pair = migrate({"format": "geomagnav-model", "members": {"quiet": "a.json", "noisy": "b.json"},
                    "gate": {"threshold_nT": 5.0}}, "pair.json")
    assert pair["gate"] == {"line_fit": False, "threshold_nT": 5.0} and "inputs" not in pair


def test_a_current_card_is_read_as_it_is() -> None:
    card = {"schema_version": 1, "inputs": "ned-world", "input_options": {}, "gate": {"threshold_nT": 30.0},
            "members": {}}
    assert migrate(card, "new.json") == card


@pytest.mark.parametrize("version, message", [(2, "card schema 2, newer than this geomagnav reads (1)"),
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
        assert isinstance(data["gate"]["line_fit"], bool)
    else:
        assert data["inputs"] and isinstance(data["input_options"], dict)
