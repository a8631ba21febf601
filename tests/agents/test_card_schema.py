"""The model card's schema: a card of an older version reads as today's, a newer one is refused, and the
shipped cards are written in today's."""

from __future__ import annotations

import dataclasses
import json
import re
from importlib import resources
from pathlib import Path
from typing import Any

import pytest

from geomagnav.agents.card_schema import CARD_SCHEMA_VERSION, RECIPE_KEYS, SINGLE_MODEL_KEYS, migrate
from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.sb3_ppo import PPOConfig
from geomagnav.envs import NavConfig
from geomagnav.experiments.imitation_config import ImitationConfig
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import trained_card
from geomagnav.inputs.kinds import InputOptions

MODELS = Path(str(resources.files("geomagnav"))) / "models"
#: What shipping adds to a single model's card beside its evaluation: notes for a person, the training log.
SHIPPING_NOTES = {"training_log", "selection", "selection_command", "replaces"}


def test_an_unversioned_card_takes_the_meaning_its_keys_had_when_it_was_written() -> None:
    single = migrate({"format": "geomagnav-model", "algorithm": "ppo",
                      "env": {"measurement_frame": "ned", "grid": {"spacing_km": 2.0}}}, "old.json")
    assert single["schema_version"] == CARD_SCHEMA_VERSION == 6
    assert single["inputs"] == "navigator-features" and single["input_options"] == {}
    env = single["env"]
    assert env["sensor"] == "ned" and "measurement_frame" not in env and env["grid"]["field"] == "igrf14"
    assert env["external"] == "none" and env["speed_m_s"] == 2.0 and env["bias_nT"] == [0.0, 0.0, 0.0]
    assert migrate({"env": {"sensor": "strapdown", "external": "quiet"}}, "old.json")["env"]["external"] == "quiet"
    pair = migrate({"format": "geomagnav-model", "members": {"quiet": "a.json", "noisy": "b.json"},
                    "gate": {"threshold_nT": 5.0}}, "pair.json")
    assert pair["gate"] == {"line_fit": False, "threshold_nT": 5.0} and "inputs" not in pair
    assert "recipe" not in single and "recipe" not in pair  # neither records the command that trained it


def test_an_unversioned_env_of_a_frame_that_no_longer_exists_is_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match=r"model file old\.json: its env's measurement_frame 'body' predates the "
                                         r"strapdown sensor; retrain it with --sensor strapdown$"):
        migrate({"env": {"measurement_frame": "body"}}, "old.json")


def test_a_version_1_card_gets_its_recipe_from_the_keys_it_has() -> None:
    """Its budget and YAML come from its command: ``timesteps`` counts the steps trained, rounded up to whole
    updates; a PPO-LSTM config without ``lstm_kernel`` was on nn.LSTM's; the run folder is not the recipe's."""
    card = {"schema_version": 1, "format": "geomagnav-model", "algorithm": "ppo-lstm", "inputs": "ned-world",
            "input_options": {"residual_floor_nT": 1.0}, "env": {"sensor": "ned"},
            "config": {"gamma": 0.99, "checkpoint_dir": "results/run"}, "seed": 3, "timesteps": 1001472,
            "init": "ppo-lstm-world-dagger", "train_wall_s": 12.5, "trained_on": "2026-12-01",
            "command": "geomagnav train --algo ppo-lstm --timesteps 1000000 --seed 3 --inputs ned-world "
                       "--init ppo-lstm-world-dagger --residual-floor 1 --config 'my configs/a.yaml' --world"}
    migrated = migrate(card, "old.json")
    assert migrated == {"schema_version": 6, "format": "geomagnav-model", "algorithm": "ppo-lstm",
                        "inputs": "ned-world", "input_options": {"residual_floor_nT": 1.0}, "env": {"sensor": "ned"},
                        "recipe": {"timesteps": 1000000, "seed": 3,
                                   "hyperparameters": {"gamma": 0.99, "checkpoint_dir": None, "lstm_kernel": "onednn"},
                                   "config_file": "my configs/a.yaml", "init": "ppo-lstm-world-dagger",
                                   "imitation": None},
                        "trained": {"timesteps": 1001472, "train_wall_s": 12.5, "date": "2026-12-01",
                                    "command": card["command"]}}
    assert tuple(migrated["recipe"]) == RECIPE_KEYS
    dagger = migrate({**card, "algorithm": "ppo", "command": "geomagnav train --algo ppo --teacher fit --seed 3",
                      "imitation": {"method": "dagger", "teacher": "fit", "rounds": 2}}, "old.json")
    assert dagger["recipe"]["imitation"] == {"teacher": "fit", "lead": "", "lead_steps": 4, "flatness": 0.0,
                                             "flatness_along": "scale", "flatness_tail": 1.0}
    assert dagger["recipe"]["timesteps"] == 1001472 and dagger["recipe"]["config_file"] is None
    assert dagger["trained"]["rounds"] == 2 and "lstm_kernel" not in dagger["recipe"]["hyperparameters"]


def test_a_current_card_is_read_as_it_is() -> None:
    card = {"schema_version": 6, "inputs": "ned-world", "input_options": {}, "gate": {"threshold_nT": 30.0},
            "members": {}}
    assert migrate(card, "new.json") == card


def test_a_version_3_dagger_recipe_flew_without_a_flatness_penalty() -> None:
    card = {"schema_version": 3, "algorithm": "ppo", "recipe": {"imitation": {"teacher": "fit"}, "seed": 0}}
    migrated = migrate(card, "v3.json")
    assert migrated["schema_version"] == 6
    assert migrated["recipe"]["imitation"] == {"teacher": "fit", "flatness": 0.0, "flatness_along": "scale",
                                               "flatness_tail": 1.0}
    assert migrate({**card, "recipe": {"imitation": None}}, "v3.json")["recipe"] == {"imitation": None}


def test_a_version_4_penalty_moved_the_inputs_by_their_rounding_scale() -> None:
    card = {"schema_version": 4, "algorithm": "ppo", "recipe": {"imitation": {"teacher": "fit", "flatness": 1e7}}}
    migrated = migrate(card, "v4.json")
    assert migrated["schema_version"] == 6
    assert migrated["recipe"]["imitation"] == {"teacher": "fit", "flatness": 1e7, "flatness_along": "scale",
                                               "flatness_tail": 1.0}


def test_a_version_5_penalty_weighed_every_step() -> None:
    card = {"schema_version": 5, "algorithm": "ppo-lstm",
            "recipe": {"imitation": {"teacher": "kalman", "flatness": 1.5e7, "flatness_along": "scale"}}}
    migrated = migrate(card, "v5.json")
    assert migrated["schema_version"] == 6
    assert migrated["recipe"]["imitation"] == {"teacher": "kalman", "flatness": 1.5e7, "flatness_along": "scale",
                                               "flatness_tail": 1.0}


@pytest.mark.parametrize("version, message", [(7, "card schema 7, newer than this geomagnav reads (6)"),
                                              ("1", "schema_version must be a whole number"),
                                              (True, "schema_version must be a whole number"),
                                              (-1, "schema_version must be a whole number")])
def test_a_card_of_an_unknown_version_is_refused_in_one_line(version: object, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)) as caught:
        migrate({"schema_version": version}, "model.json")
    assert "model file model.json" in str(caught.value) and "\n" not in str(caught.value)


# ------------------------------------------------------------------ an older trainer's card of today's run
TINY_DAGGER = ImitationConfig(num_envs=16, steps=60, teacher_margin=0.5)
RUNS = {  # a recipe and what its run measured
    "ppo-lstm": (Recipe(timesteps=4096, seed=2, inputs="estimator-features", init="ppo-lstm-dagger-noise",
                        config_file="configs/a.yaml", nav=NavConfig().replace(noise=100, beta=0.2),
                        hyperparameters=PPOLSTMConfig(learning_rate=2.5e-5, lstm_kernel="onednn")),
                 {"timesteps": 6144, "train_wall_s": 3.5, "session_wall_s": 4.0}),
    "floor": (Recipe(timesteps=2048, inputs="estimator-uncertainty", input_options=InputOptions(residual_floor_nT=1.0),
                     nav=NavConfig().replace(noise=100, noise_scales=(0.0, 1.0))),
              {"timesteps": 2048, "train_wall_s": 1.5, "session_wall_s": 2.0}),
    "strapdown": (Recipe(timesteps=2048, nav=NavConfig(sensor="strapdown")),
                  {"timesteps": 2048, "train_wall_s": 1.5, "session_wall_s": 2.0}),
    "dagger": (Recipe(algorithm="ppo", timesteps=1920, inputs="estimator-uncertainty", imitation=TINY_DAGGER,
                      nav=NavConfig().replace(noise=100)),
               {"timesteps": 1920, "rounds": 2, "train_wall_s": 9.5, "session_wall_s": 10.0}),
    "led": (Recipe(timesteps=960, inputs="estimator-uncertainty",
                   imitation=dataclasses.replace(TINY_DAGGER, lead="ppo-lstm-noisefree", lead_steps=6)),
            {"timesteps": 960, "rounds": 1, "train_wall_s": 9.5, "session_wall_s": 10.0}),
    "ppo": (Recipe(algorithm="ppo", timesteps=2048, seed=5, inputs="estimator-features",
                   hyperparameters=PPOConfig(net_arch_pi=[32])),
            {"timesteps": 2048, "train_wall_s": 7.5}),
}
#: The runs a card of version 0 could describe: of the default input options and the ned sensor.
VERSION_0_RUNS = ("ppo-lstm", "dagger", "ppo")


def _fresh(run: str) -> dict[str, Any]:
    recipe, measured = RUNS[run]
    return json.loads(json.dumps(trained_card(recipe, Path(f"{recipe.algorithm}.safetensors"), **measured)))


def _as_version_2(card: dict[str, Any]) -> dict[str, Any]:
    """``card`` (a trainer's, today's schema) as a trainer wrote it in schema 2."""
    recipe, trained = card["recipe"], card["trained"]
    config = dict(recipe["hyperparameters"])
    if card["algorithm"] == "ppo-lstm" and recipe["imitation"] is None:  # the run folder, as the run applied it
        config["checkpoint_dir"] = "results/train/run"
    extra: dict[str, Any] = {"timesteps": trained["timesteps"]}
    if recipe["imitation"] is not None:  # the lead's keys only where there was one
        kept = {k: v for k, v in recipe["imitation"].items() if recipe["imitation"]["lead"] or "lead" not in k}
        extra["imitation"] = {"method": "dagger", **kept, "rounds": trained["rounds"]}
    if card["algorithm"] == "ppo" and recipe["imitation"] is None:
        extra |= {"hyperparameters": PPOConfig(**config).sb3_kwargs(), "num_envs": config["num_envs"]}
    extra |= {k: trained[k] for k in ("train_wall_s", "session_wall_s") if k in trained}
    extra |= {"init": recipe["init"]} if recipe["init"] else {}
    return {"format": card["format"], "schema_version": 2, "algorithm": card["algorithm"], "weights": card["weights"],
            "inputs": card["inputs"], "input_options": card["input_options"], "env": card["env"], "config": config,
            "seed": recipe["seed"], **extra, "trained_on": trained["date"], "command": trained["command"],
            "recipe": {"algorithm": card["algorithm"], "timesteps": recipe["timesteps"], "seed": recipe["seed"],
                       "inputs": card["inputs"], "input_options": card["input_options"], "nav": card["env"],
                       **{k: recipe[k] for k in ("hyperparameters", "config_file", "init", "imitation")}}}


def _as_version_1(card: dict[str, Any]) -> dict[str, Any]:
    return {**{k: v for k, v in _as_version_2(card).items() if k != "recipe"}, "schema_version": 1}


def _as_version_0(card: dict[str, Any]) -> dict[str, Any]:
    """Before the version: no ``input_options``, the env's sensor its ``measurement_frame``, no field model or
    disturbances, and a PPO-LSTM config without ``lstm_kernel`` (its run on nn.LSTM's update)."""
    old = {k: v for k, v in _as_version_1(card).items() if k not in ("schema_version", "input_options")}
    env = {k: v for k, v in old["env"].items() if k not in ("sensor", "external", "speed_m_s", "bias_nT")}
    env["measurement_frame"] = "ned"
    env["grid"] = {k: v for k, v in env["grid"].items() if k != "field"}
    config = {k: v for k, v in old["config"].items() if k != "lstm_kernel"}
    return {**old, "env": env, "config": config}


@pytest.mark.parametrize("run", sorted(RUNS))
@pytest.mark.parametrize("version", [0, 1, 2])
def test_an_older_trainers_card_migrates_to_the_card_a_trainer_writes_today(run: str, version: int) -> None:
    if version == 0 and run not in VERSION_0_RUNS:
        pytest.skip("a card of version 0 has no input options and no other sensor than ned")
    fresh = _fresh(run)
    older = {0: _as_version_0, 1: _as_version_1, 2: _as_version_2}[version](fresh)
    assert migrate(json.loads(json.dumps(older)), "old.json") == fresh
    assert Recipe.from_card(migrate(older, "old.json")) == RUNS[run][0]


@pytest.mark.parametrize("run", sorted(RUNS))
def test_a_trainers_card_holds_each_value_once(run: str) -> None:
    card = _fresh(run)
    assert tuple(card) == SINGLE_MODEL_KEYS[:-1] and tuple(card["recipe"]) == RECIPE_KEYS  # evaluation: ship's
    assert migrate(card, "new.json") == card
    assert card["trained"]["command"] == RUNS[run][0].command() and set(card["trained"]) >= {"timesteps", "date"}


@pytest.mark.parametrize("card", sorted(MODELS.glob("*.json")), ids=lambda p: p.stem)
def test_every_shipped_card_is_written_in_the_current_schema(card: Path) -> None:
    data = json.loads(card.read_text())
    assert data["schema_version"] == CARD_SCHEMA_VERSION and migrate(data, card) == data
    if "members" in data:
        assert isinstance(data["gate"]["line_fit"], bool) and "recipe" not in data
    else:
        assert set(data) - set(SINGLE_MODEL_KEYS) <= SHIPPING_NOTES
        assert data["inputs"] and isinstance(data["input_options"], dict) and tuple(data["recipe"]) == RECIPE_KEYS
        assert Recipe.from_card(data).command() == data["trained"]["command"]


def test_the_documented_card_layout_is_the_schemas() -> None:
    docs = Path(__file__).resolve().parents[2] / "docs" / "extending.md"
    section = docs.read_text().split("## Model cards")[1].split("\n## ")[0]
    assert f"schema {CARD_SCHEMA_VERSION}" in section
    for key in (*SINGLE_MODEL_KEYS, *RECIPE_KEYS, "rounds", "train_wall_s", "session_wall_s", "date", "command"):
        assert f"`{key}`" in section, key
