"""The model card's schema: its version, and the one migration that reads a card of an older version.

A card written today carries ``schema_version`` (:data:`CARD_SCHEMA_VERSION`) and every key its readers
need. A card without the key is of version 0, written before the version existed: the keys added since
take the meaning they had then. That meaning lives here alone, so a reader asks a migrated card for a key
and never supplies a default of its own.

Version 1 adds to an unversioned card (version 0):

- ``inputs`` and ``input_options`` on every single model (a card without ``inputs`` predates the input kinds:
  ``navigator-features``; without ``input_options``: the defaults);
- ``env`` as :meth:`~geomagnav.envs.NavConfig.as_dict` writes it (``sensor``, the grid's ``field``, the
  disturbances: :func:`~geomagnav.envs.config.without_legacy_keys`);
- a pair's ``gate.line_fit`` (absent: false, the rule its figures were measured with).

Version 2 adds ``recipe`` to a single model's card: what ``geomagnav train`` trained it from, every value
structured (:meth:`geomagnav.experiments.recipe.Recipe.to_card`). A version-1 card's recipe is built here from
the keys it has: ``algorithm``, ``seed``, ``inputs``, ``input_options``, ``env`` (the recipe's ``nav``),
``config`` (its ``hyperparameters``), ``init``, ``imitation`` (less the record's ``method`` and ``rounds``), and
from its ``command`` the budget it was given (``--timesteps``: ``timesteps`` counts the steps trained, which a
run rounds up to whole updates or rounds) and the YAML it named (``--config``). A card not written by
``geomagnav train`` (a noise-gated pair, a card without its training command) has no recipe.
"""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Any

from geomagnav.envs.config import without_legacy_keys

CARD_SCHEMA_VERSION = 2
UNVERSIONED_INPUTS = "navigator-features"
"""What a single model's card without ``inputs`` (schema 0) was trained on: the trainer's default then."""


def migrate(card: dict[str, Any], path: Path | str) -> dict[str, Any]:
    """``card`` (read from ``path``) as a card of :data:`CARD_SCHEMA_VERSION`; ValueError (one line) for a
    version this geomagnav does not know."""
    version = card.get("schema_version", 0)
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise ValueError(f"model file {path}: schema_version must be a whole number, got {version!r}")
    if version > CARD_SCHEMA_VERSION:
        raise ValueError(f"model file {path} has card schema {version}, newer than this geomagnav reads "
                         f"({CARD_SCHEMA_VERSION}): upgrade geomagnav")
    if version == 0:
        card = _version_1(card)
    if version <= 1:
        card = _version_2(card)
    return card


def _version_1(card: dict[str, Any]) -> dict[str, Any]:
    out = dict(card)
    if "members" not in out:
        out.setdefault("inputs", UNVERSIONED_INPUTS)
        out.setdefault("input_options", {})
    if isinstance(out.get("env"), dict):
        out["env"] = without_legacy_keys(out["env"])
    if "members" in out and isinstance(out.get("gate", {}), dict):
        out["gate"] = {"line_fit": False, **out.get("gate", {})}
    out["schema_version"] = 1
    return out


def _version_2(card: dict[str, Any]) -> dict[str, Any]:
    out = dict(card)
    recipe = _recipe_of_version_1(out)
    if recipe is not None:
        out["recipe"] = recipe
    out["schema_version"] = 2
    return out


def _recipe_of_version_1(card: dict[str, Any]) -> dict[str, Any] | None:
    """The ``recipe`` of a version-1 card (module docstring), as plain values; None for a card that has none."""
    command = card.get("command")
    if "members" in card or not isinstance(command, str) or not command.startswith("geomagnav train "):
        return None
    try:
        words = shlex.split(command)
    except ValueError:  # an unbalanced quote: no command geomagnav wrote
        return None

    def given(option: str) -> str | None:
        return words[words.index(option) + 1] if option in words[:-1] else None

    budget, imitation = given("--timesteps"), card.get("imitation")
    timesteps = int(budget) if budget is not None and budget.isdigit() else card.get("timesteps")
    return {"algorithm": card.get("algorithm"), "timesteps": timesteps,
            "seed": card.get("seed"), "inputs": card.get("inputs"), "input_options": card.get("input_options"),
            "nav": card.get("env"), "hyperparameters": card.get("config"), "config_file": given("--config"),
            "init": card.get("init"),
            "imitation": {k: v for k, v in imitation.items() if k not in ("method", "rounds")}
            if isinstance(imitation, dict) else None}
