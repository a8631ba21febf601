"""The training recipe: one validated value that the CLI builds, the trainers run and the model card stores."""

from __future__ import annotations

import dataclasses
import json
import re
from importlib import resources
from pathlib import Path

import pytest

from geomagnav.agents.card_schema import CARD_SCHEMA_VERSION, migrate
from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.sb3_ppo import PPOConfig
from geomagnav.cli import build_parser, main, training_recipe
from geomagnav.envs import NavConfig
from geomagnav.experiments.imitation_config import ImitationConfig
from geomagnav.experiments.recipe import Recipe, world_config
from geomagnav.experiments.trainers import train_recipe
from geomagnav.field import GridSpec
from geomagnav.field.world import world_regions
from geomagnav.inputs.kinds import InputOptions

MODELS = Path(str(resources.files("geomagnav"))) / "models"
SINGLE_CARDS = sorted(p for p in MODELS.glob("*.json") if "members" not in json.loads(p.read_text()))
TINY_DAGGER = ImitationConfig(num_envs=16, steps=60, epochs_first=3, epochs=2, batch_episodes=8)


def _read_back(recipe: Recipe) -> Recipe:
    return Recipe.from_card(json.loads(json.dumps(recipe.to_card())))


def test_the_default_recipe_is_the_papers() -> None:
    recipe = Recipe()
    assert recipe.algorithm == "ppo-lstm" and recipe.hyperparameters == PPOLSTMConfig()  # Table 1
    assert recipe.command() == "geomagnav train --algo ppo-lstm --seed 0 --inputs estimator-uncertainty"  # ned's
    assert Recipe(algorithm="ppo", seed=3).hyperparameters == PPOConfig(seed=3)  # the seed is the recipe's


@pytest.mark.parametrize("recipe", [
    Recipe(),
    Recipe(algorithm="ppo", timesteps=2048, seed=5, inputs="estimator-features",
           nav=NavConfig().replace(noise="rm3100", beta=0.3), hyperparameters=PPOConfig(net_arch_pi=[32])),
    Recipe(timesteps=1_000_000, inputs="strapdown-world", init="ppo-lstm-strapdown-dagger",
           input_options=InputOptions(residual_floor_nT=1.0, reach_km=300.0),
           config_file="configs/ppo_lstm_finetune.yaml",
           hyperparameters=PPOLSTMConfig(learning_rate=2.5e-5, bptt_len=256),
           nav=world_config(NavConfig(sensor="strapdown").replace(noise=100, noise_scales=(0.0, 1.0)))),
    Recipe(algorithm="ppo", timesteps=1920, seed=3, inputs="estimator-uncertainty", nav=NavConfig().replace(noise=100),
           imitation=dataclasses.replace(TINY_DAGGER, teacher_margin=0.5, lead="ppo-lstm-world-noise")),
], ids=["default", "ppo", "world-stage", "dagger"])
def test_a_recipe_round_trips_through_its_card(recipe: Recipe) -> None:
    again = _read_back(recipe)
    assert again == recipe and again.command() == recipe.command()
    assert json.loads(json.dumps(recipe.to_card())) == recipe.to_card()  # JSON values only


@pytest.mark.parametrize("card", SINGLE_CARDS, ids=lambda p: p.stem)
def test_every_shipped_cards_recipe_gives_the_command_its_training_record_keeps(card: Path) -> None:
    data = json.loads(card.read_text())
    recipe = Recipe.from_card(data)
    assert recipe.command() == data["trained"]["command"]
    assert recipe.seed == data["recipe"]["seed"] and recipe.inputs == data["inputs"]


def test_the_cards_recipe_is_the_one_the_cli_built(tmp_path: Path) -> None:
    """``geomagnav train ARGV`` writes a card whose recipe reads back as the recipe ARGV gives."""
    config = tmp_path / "tiny.yaml"
    PPOLSTMConfig(num_envs=4, n_steps=32, batch_size=32, n_epochs=1).to_yaml(config)
    argv = ["train", "--algo", "ppo-lstm", "--timesteps", "256", "--seed", "2", "--config", str(config),
            "--noise", "100", "--noise-scales", "0,1", "--beta", "0.2", "--inputs", "estimator-uncertainty",
            "--residual-floor", "1"]
    built = training_recipe(build_parser().parse_args(argv))
    assert main([*argv, "--out", str(tmp_path / "run")]) == 0
    card = json.loads((tmp_path / "run" / "ppo-lstm.json").read_text())
    assert card["schema_version"] == CARD_SCHEMA_VERSION == 6
    assert Recipe.from_card(migrate(card, "ppo-lstm.json")) == built
    assert card["trained"]["command"] == built.command() == (
        f"geomagnav train --algo ppo-lstm --timesteps 256 --seed 2 --inputs estimator-uncertainty --residual-floor 1 "
        f"--config {config} --noise 100 --noise-scales 0,1 --beta 0.2")


def test_a_dagger_card_stores_the_recipe_it_was_trained_from(tmp_path: Path) -> None:
    """The CLI's DAgger recipe, on rounds small enough for a test (settings the command line does not give)."""
    argv = ["train", "--algo", "ppo-lstm", "--teacher", "filter-oracle", "--teacher-margin", "0.5",
            "--timesteps", "1000", "--noise", "100", "--inputs", "estimator-uncertainty"]
    cli = training_recipe(build_parser().parse_args(argv))
    assert cli.imitation == ImitationConfig(teacher_margin=0.5)
    recipe = dataclasses.replace(cli, imitation=dataclasses.replace(TINY_DAGGER, teacher_margin=0.5))
    card = json.loads(train_recipe(recipe, tmp_path).read_text())
    assert Recipe.from_card(card) == recipe and card["trained"]["command"] == (
        "geomagnav train --algo ppo-lstm --teacher filter-oracle --timesteps 1000 --seed 0 "
        "--inputs estimator-uncertainty --teacher-margin 0.5 --noise 100")
    assert card["trained"]["rounds"] == 2 and card["trained"]["timesteps"] == 2 * 16 * 60  # whole rounds


@pytest.mark.parametrize(("changes", "message"), [
    ({"algorithm": "dqn"}, "--algo must be ppo-lstm or ppo, got 'dqn'"),
    ({"timesteps": 0}, "--timesteps must be positive, got 0"),
    ({"seed": 1.5}, "--seed must be a whole number, got 1.5"),
    ({"inputs": "telepathy"}, "unknown policy inputs 'telepathy'"),
    ({"inputs": "estimator-uncertainty", "nav": NavConfig(sensor="strapdown")}, "sensor, not strapdown; under the"),
    ({"algorithm": "ppo", "init": "ppo-lstm-dagger-noise"}, "--init starts a run of --algo ppo-lstm"),
    ({"algorithm": "ppo", "init": "ppo-lstm-dagger-noise", "imitation": TINY_DAGGER},
     "from a trained model; not --algo ppo"),
    ({"input_options": InputOptions(residual_floor_nT=0.0)}, "--residual-floor must be a positive number of nT"),
    ({"algorithm": "ppo", "input_options": InputOptions(residual_floor_nT=1.0)},
     "--residual-floor: a setting of ppo-lstm runs and DAgger students"),
    ({"input_options": InputOptions(reach_km=0.0)}, "--reach must be a positive number of km"),
    ({"algorithm": "ppo", "input_options": InputOptions(residual_floor_nT=1.0, reach_km=300.0)},
     "--residual-floor and --reach: a setting of ppo-lstm runs and DAgger students"),
    ({"hyperparameters": PPOConfig()}, "the hyperparameters of --algo ppo-lstm are a PPOLSTMConfig, not a PPOConfig"),
])
def test_an_invalid_recipe_is_refused_in_one_line(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)) as caught:
        Recipe(**changes)
    assert "\n" not in str(caught.value)


def test_a_card_without_a_whole_recipe_is_refused_in_one_line() -> None:
    pair = json.loads((MODELS / "ppo-lstm.json").read_text())
    with pytest.raises(ValueError, match="records no training recipe; cannot retrain it"):
        Recipe.from_card(migrate(pair, "ppo-lstm.json"))
    card = Recipe().to_card()
    record = {k: v for k, v in card["recipe"].items() if k != "seed"}
    with pytest.raises(ValueError, match=r"^the recipe of model m\.safetensors is incomplete or damaged") as caught:
        Recipe.from_card({**card, "weights": "m.safetensors", "recipe": record})
    assert "\n" not in str(caught.value)
    with pytest.raises(ValueError, match="cannot retrain it from its card"):  # an env the command line cannot give
        _read_back(Recipe(nav=NavConfig(max_steps=50)))


def test_a_crustal_world_trains_where_the_crust_is_strong_too() -> None:
    """The core field's world is the 31 boxes; a world with the crust adds Bangui and Kola (train_crust)."""
    core = world_config(NavConfig())
    crust = world_config(NavConfig(grid=GridSpec(field="wmmhr")))
    assert len(core.regions) == 31 and crust.regions[:31] == core.regions
    assert [r for _, r in world_regions("train_crust")] == list(crust.regions[31:])
