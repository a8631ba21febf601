"""The model card's schema: its version, its layout, and the one migration that reads a card of an older version.

A card written today carries ``schema_version`` (:data:`CARD_SCHEMA_VERSION`) and every key its readers need,
each once. A single model's card:

- ``format`` (``geomagnav-model``), ``schema_version``, ``algorithm`` (``ppo-lstm`` or ``ppo``) and ``weights``
  (the safetensors file beside the card; it records the network's shape too);
- ``inputs`` (an input kind) and ``input_options`` (how the kind computes them; ``{}``: its defaults);
- ``env``: the env it was trained in, as :meth:`~geomagnav.envs.NavConfig.as_dict` writes it: loading takes the
  model's sensor from it, ``geomagnav reproduce`` retrains in it;
- ``recipe``: the rest of what ``geomagnav train`` trained it from: ``timesteps`` (the budget), ``seed``,
  ``hyperparameters`` (the network and the optimizer: a ``PPOLSTMConfig`` or ``PPOConfig`` record),
  ``config_file`` (the YAML ``--config`` named, or null), ``init`` (the model a PPO run started from, or null) and
  ``imitation`` (DAgger's settings, or null for PPO). With ``algorithm``, ``inputs``, ``input_options`` and
  ``env`` it is the whole :class:`~geomagnav.experiments.recipe.Recipe` (``Recipe.to_card``, ``Recipe.from_card``);
  a card that no trainer wrote has none;
- ``trained``: what the run measured: ``timesteps`` (the steps trained: a run rounds its budget up to whole
  updates or rounds), ``rounds`` (DAgger's), ``train_wall_s`` and ``session_wall_s`` (s), ``date``, and
  ``command``, the ``geomagnav train`` line of the recipe, for a person to read: nothing parses it;
- ``evaluation``: its Table 2 figures (``python -m geomagnav.paper.ship``), and what shipping adds beside them:
  ``training_log`` (the run's episodes, gzipped, that Figure 6 draws) and notes such as ``selection``.

A noise-gated pair's card holds ``format``, ``schema_version``, ``algorithm``, ``kind``, ``members`` (role → card
file), ``env`` (its members'), ``gate``, ``command`` (the line that shipped it), ``members_trained`` and
``evaluation``.

A card without ``schema_version`` is of version 0, written before the version existed. What an older card's
keys meant lives here alone, so that a reader asks a migrated card for a key and never supplies a default of
its own. Version 1 adds to version 0:

- ``inputs`` and ``input_options`` on every single model (a card without ``inputs`` predates the input kinds:
  ``navigator-features``; without ``input_options``: the defaults);
- an ``env`` as ``NavConfig.as_dict`` writes it: ``sensor`` (its ``measurement_frame`` ``ned`` before the
  strapdown sensor), the grid's ``field`` (IGRF-14 before the field model was a choice), the disturbances
  (none before them);
- a pair's ``gate.line_fit`` (absent: false, the rule its figures were measured with).

Version 2 adds ``recipe``, built for a version-1 card from the keys it has: ``algorithm``, ``seed``, ``inputs``,
``input_options``, ``env``, ``config`` (the hyperparameters: a PPO-LSTM config without ``lstm_kernel`` was
trained on ``onednn``, nn.LSTM's update; where a run kept its checkpoints is its folder's, not the recipe's),
``init``, ``imitation`` (less the record's ``method`` and ``rounds``; without ``lead``: none), and from its
``command`` the budget it was given (``--timesteps``) and the YAML it named (``--config``). A card not written by
``geomagnav train`` (a noise-gated pair, a card without its training command) has no recipe.

Version 3 keeps each value once: the recipe loses ``algorithm``, ``inputs``, ``input_options`` and ``nav`` (the
card's own keys), and the top-level copies of the recipe and the run's measurements (``config``, ``seed``,
``init``, ``imitation``, ``command``, ``timesteps``, ``train_wall_s``, ``session_wall_s``, ``trained_on``, and a
memoryless PPO card's SB3 ``hyperparameters`` and ``num_envs``) go: what the run measured into ``trained``. A
pair's card changes its version alone.

Version 4 adds DAgger's ``flatness`` to a recipe's ``imitation`` (the student's rounding-flatness penalty,
:mod:`geomagnav.experiments.flatness`): 0, none, for a card of version 3 or older.

Version 5 adds ``flatness_along`` beside it (what the penalty moves the inputs by): ``scale``, the only way
there was, for a card of version 4 or older.

Version 6 adds ``flatness_tail`` (the share of a batch's steps the penalty weighs): 1, every step, for a card of
version 5 or older.
"""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Any

CARD_SCHEMA_VERSION = 6
UNVERSIONED_INPUTS = "navigator-features"
"""What a single model's card without ``inputs`` (schema 0) was trained on: the trainer's default then."""
RECIPE_KEYS = ("timesteps", "seed", "hyperparameters", "config_file", "init", "imitation")
"""The keys of a card's ``recipe``."""
SINGLE_MODEL_KEYS = ("format", "schema_version", "algorithm", "weights", "inputs", "input_options", "env", "recipe",
                     "trained", "evaluation")
"""The keys of a single model's card, in the order it is written (what shipping adds comes after them)."""

# What version 0's env meant where it lacks a key that version 1 has: its measurement frame (the one sensor
# then, ned), the field model and the disturbances.
_VERSION_0_FRAME = "ned"
_VERSION_0_FIELD = "igrf14"
_VERSION_0_DISTURBANCES: dict[str, Any] = {"external": "none", "speed_m_s": 2.0, "bias_nT": [0.0, 0.0, 0.0]}
# Hyperparameters whose default changed since configs were first recorded: the value such a record had.
_RECORDED_BEFORE_THE_KEY: dict[str, dict[str, Any]] = {"ppo-lstm": {"lstm_kernel": "onednn"}}
# DAgger's lead, as a record without it means: none.
_NO_LEAD: dict[str, Any] = {"lead": "", "lead_steps": 4}
# DAgger's rounding-flatness penalty, as a record of version 3 or older means: none.
_NO_FLATNESS: dict[str, Any] = {"flatness": 0.0}
# What the penalty moved the inputs by, as a record of version 4 or older means: each input's rounding scale.
_FLATNESS_ALONG_SCALE: dict[str, Any] = {"flatness_along": "scale"}
# Which steps the penalty weighed, as a record of version 5 or older means: every one.
_FLATNESS_EVERY_STEP: dict[str, Any] = {"flatness_tail": 1.0}
# What version 3 moves from the top of a single model's card into the recipe and ``trained``, or drops.
_MOVED_IN_VERSION_3 = ("config", "seed", "init", "imitation", "command", "timesteps", "train_wall_s",
                       "session_wall_s", "trained_on", "hyperparameters", "num_envs")


def migrate(card: dict[str, Any], path: Path | str) -> dict[str, Any]:
    """``card`` (read from ``path``) as a card of :data:`CARD_SCHEMA_VERSION`; ValueError (one line) for a
    version this geomagnav does not know, or a version-0 env of a sensor that no longer exists."""
    version = card.get("schema_version", 0)
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise ValueError(f"model file {path}: schema_version must be a whole number, got {version!r}")
    if version > CARD_SCHEMA_VERSION:
        raise ValueError(f"model file {path} has card schema {version}, newer than this geomagnav reads "
                         f"({CARD_SCHEMA_VERSION}): upgrade geomagnav")
    if version == 0:
        card = _version_1(card, path)
    if version <= 1:
        card = _version_2(card)
    if version <= 2:
        card = _version_3(card)
    if version <= 3:
        card = _version_4(card)
    if version <= 4:
        card = _version_5(card)
    if version <= 5:
        card = _version_6(card)
    return card


def _version_1(card: dict[str, Any], path: Path | str) -> dict[str, Any]:
    out = dict(card)
    if "members" not in out:
        out.setdefault("inputs", UNVERSIONED_INPUTS)
        out.setdefault("input_options", {})
    if isinstance(out.get("env"), dict):
        out["env"] = _env_of_version_0(out["env"], path)
    if "members" in out and isinstance(out.get("gate", {}), dict):
        out["gate"] = {"line_fit": False, **out.get("gate", {})}
    out["schema_version"] = 1
    return out


def _env_of_version_0(env: dict[str, Any], path: Path | str) -> dict[str, Any]:
    """A version-0 env as version 1 writes it (module docstring)."""
    frame = env.get("measurement_frame", _VERSION_0_FRAME)
    if frame != _VERSION_0_FRAME and "sensor" not in env:
        raise ValueError(f"model file {path}: its env's measurement_frame {frame!r} predates the strapdown sensor; "
                         "retrain it with --sensor strapdown")
    out = {k: v for k, v in env.items() if k != "measurement_frame"}
    out.setdefault("sensor", _VERSION_0_FRAME)
    if isinstance(out.get("grid"), dict):
        out["grid"] = {**out["grid"], "field": out["grid"].get("field", _VERSION_0_FIELD)}
    return {**out, **{k: v for k, v in _VERSION_0_DISTURBANCES.items() if k not in out}}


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

    budget, imitation, config = given("--timesteps"), card.get("imitation"), card.get("config")
    timesteps = int(budget) if budget is not None and budget.isdigit() else card.get("timesteps")
    if isinstance(config, dict):
        before = _RECORDED_BEFORE_THE_KEY.get(str(card.get("algorithm")), {})
        config = {**config, **{k: v for k, v in before.items() if k not in config}}
        if "checkpoint_dir" in config:
            config["checkpoint_dir"] = None
    return {"algorithm": card.get("algorithm"), "timesteps": timesteps,
            "seed": card.get("seed"), "inputs": card.get("inputs"), "input_options": card.get("input_options"),
            "nav": card.get("env"), "hyperparameters": config, "config_file": given("--config"),
            "init": card.get("init"),
            "imitation": {**{k: v for k, v in imitation.items() if k not in ("method", "rounds")},
                          **{k: imitation.get(k, v) for k, v in _NO_LEAD.items()}}
            if isinstance(imitation, dict) else None}


def _version_3(card: dict[str, Any]) -> dict[str, Any]:
    if "members" in card:
        rest = {k: v for k, v in card.items() if k != "schema_version"}
        return {**{k: card[k] for k in ("format",) if k in card}, "schema_version": 3, **rest}
    out = {k: v for k, v in card.items() if k not in _MOVED_IN_VERSION_3}
    recipe = card.get("recipe")
    if isinstance(recipe, dict):
        out["recipe"] = {k: recipe.get(k) for k in RECIPE_KEYS}
    imitation = card.get("imitation")
    trained = {key: card[key] for key in ("timesteps",) if key in card}
    if isinstance(imitation, dict) and "rounds" in imitation:
        trained["rounds"] = imitation["rounds"]
    for old, new in (("train_wall_s", "train_wall_s"), ("session_wall_s", "session_wall_s"), ("trained_on", "date"),
                     ("command", "command")):
        if old in card:
            trained[new] = card[old]
    if trained:
        out["trained"] = trained
    out["schema_version"] = 3
    return {**{k: out[k] for k in SINGLE_MODEL_KEYS if k in out},
            **{k: v for k, v in out.items() if k not in SINGLE_MODEL_KEYS}}


def _version_4(card: dict[str, Any]) -> dict[str, Any]:
    return _imitation_stated(card, 4, _NO_FLATNESS)


def _version_5(card: dict[str, Any]) -> dict[str, Any]:
    return _imitation_stated(card, 5, _FLATNESS_ALONG_SCALE)


def _version_6(card: dict[str, Any]) -> dict[str, Any]:
    return _imitation_stated(card, 6, _FLATNESS_EVERY_STEP)


def _imitation_stated(card: dict[str, Any], version: int, meant: dict[str, Any]) -> dict[str, Any]:
    """``card`` as of ``version``: a DAgger recipe's ``imitation`` states the settings ``meant`` by their
    absence."""
    out = {**card, "schema_version": version}
    recipe = card.get("recipe")
    if isinstance(recipe, dict) and isinstance(recipe.get("imitation"), dict):
        imitation = recipe["imitation"]
        stated = {k: imitation.get(k, v) for k, v in meant.items()}
        out["recipe"] = {**recipe, "imitation": {**imitation, **stated}}
    return out
