"""Shipping a noise-gated pair: a card that loads as the pair, measured, with nothing left behind."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from geomagnav.agents.gated import NoiseGatedNavigator
from geomagnav.agents.loading import load_learned_navigator, shipped_model
from geomagnav.paper import ship


def _shipped_copies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, names: tuple[str, ...]) -> None:
    for name in names:
        card = shipped_model(name)
        assert card is not None
        shutil.copy(card, tmp_path / card.name)
        shutil.copy(card.with_name(json.loads(card.read_text())["weights"]), tmp_path)
    monkeypatch.setattr(ship, "MODELS", tmp_path)
    monkeypatch.setattr(ship, "PROTOCOL_TASKS", 8)  # the protocol's bookkeeping, on a few tasks


def test_ship_pair_writes_a_measured_card_of_its_members(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _shipped_copies(tmp_path, monkeypatch, ("ppo-lstm-noisefree", "ppo-lstm-dagger-noise"))
    path = ship.ship_pair("pair", "ppo-lstm-noisefree", "ppo-lstm-dagger-noise")
    card = json.loads(path.read_text())
    assert card["members"] == {"quiet": "ppo-lstm-noisefree.json", "noisy": "ppo-lstm-dagger-noise.json"}
    assert card["gate"]["threshold_nT"] == 10.0 and card["gate"]["decide_at_step"] == 4
    assert card["gate"]["line_fit"] and "--threshold" not in card["command"] and "--no-line-fit" not in card["command"]
    waiting = ship.ship_pair("waits", "ppo-lstm-noisefree", "ppo-lstm-dagger-noise", threshold_nT=5.0, line_fit=False)
    card_w = json.loads(waiting.read_text())
    assert not card_w["gate"]["line_fit"] and card_w["command"].startswith(
        "python -m geomagnav.paper.ship --pair ppo-lstm-noisefree ppo-lstm-dagger-noise waits "
        "--threshold 5 --no-line-fit")
    pair_w = load_learned_navigator("ppo-lstm", waiting)
    assert isinstance(pair_w, NoiseGatedNavigator) and not pair_w.line_fit and pair_w.threshold_nT == 5.0
    noisy = ship.read_migrated(tmp_path / "ppo-lstm-dagger-noise.json")
    assert card["members_trained"]["noisy"] == {"inputs": noisy["inputs"], "seed": noisy["recipe"]["seed"],
                                                **{k: noisy["trained"][k] for k in ("timesteps", "train_wall_s",
                                                                                    "command")}}
    for noise in ("none", "100"):
        assert 0.0 <= card["evaluation"][noise]["sr"] <= 1.0
        assert card["evaluation"][noise]["command"].endswith(f"--model pair --tasks 8 --seed 0 --noise {noise}")
    assert isinstance(load_learned_navigator("ppo-lstm", path), NoiseGatedNavigator)
    assert sorted(p.name for p in tmp_path.glob(".*")) == []  # the card measured under a temporary name is gone
    with pytest.raises(ValueError, match="no shipped model 'nothing'"):
        ship.ship_pair("pair2", "ppo-lstm-noisefree", "nothing")


def test_a_strapdown_pair_is_measured_and_loaded_with_its_members_sensor(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    _shipped_copies(tmp_path, monkeypatch, ("ppo-lstm-strapdown-kalman", "ppo-lstm-strapdown-noise",
                                            "ppo-lstm-noisefree"))
    path = ship.ship_pair("pair", "ppo-lstm-strapdown-kalman", "ppo-lstm-strapdown-noise", lead="noisy",
                          threshold_nT=3.0)
    card = json.loads(path.read_text())
    assert card["env"]["sensor"] == "strapdown"
    assert card["gate"]["threshold_nT"] == 3.0 and "--threshold 3 " in card["command"]
    assert card["gate"]["lead"] == "noisy" and "--lead noisy" in card["command"]
    assert card["members"] == {"quiet": "ppo-lstm-strapdown-kalman.json", "noisy": "ppo-lstm-strapdown-noise.json"}
    assert card["members_trained"]["quiet"]["command"].startswith("geomagnav train --algo ppo-lstm --teacher kalman")
    assert card["evaluation"]["100"]["command"].endswith("--noise 100 --sensor strapdown")
    pair = load_learned_navigator("ppo-lstm", path, sensor="strapdown")
    assert isinstance(pair, NoiseGatedNavigator) and pair.sensor == "strapdown" and pair.lead == "noisy"
    assert pair.threshold_nT == 3.0
    with pytest.raises(ValueError, match="read one sensor"):
        ship.ship_pair("pair2", "ppo-lstm-noisefree", "ppo-lstm-strapdown-noise")


def test_the_package_ships_the_training_logs_figure_6_draws_and_no_other() -> None:
    """Figure 6 draws ``ppo``, ``ppo-lstm-noisefree`` and the default pair's members from their shipped logs; the
    other models ship what loading needs."""
    pair = json.loads(ship.MODELS.joinpath("ppo-lstm.json").read_text())
    drawn = {"ppo", "ppo-lstm-noisefree", *(Path(f).stem for f in pair["members"].values())}
    assert drawn == set(ship.TRAINING_LOG_MODELS)
    logs = {p.name.removesuffix(".episodes.csv.gz") for p in ship.MODELS.glob("*.episodes.csv.gz")}
    assert logs == drawn
    for card in ship.MODELS.glob("*.json"):
        named = json.loads(card.read_text()).get("training_log")
        assert (named is not None) == (card.stem in drawn), card.name
        assert named is None or (ship.MODELS / named).is_file()


def test_ship_writes_a_training_log_only_for_a_model_figure_6_draws(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    _shipped_copies(tmp_path, monkeypatch, ("ppo-strapdown",))
    run = tmp_path / "run"
    run.mkdir()
    card = json.loads((tmp_path / "ppo-strapdown.json").read_text())
    (run / "ppo.json").write_text(json.dumps(card))
    shutil.copy(tmp_path / card["weights"], run / card["weights"])
    (run / "episodes.csv").write_text("timestep,env,success,return,length\n512,0,1,1.0,10\n")
    monkeypatch.setattr(ship, "measure", lambda path: {})  # the protocol is tested above; here the files
    assert "training_log" not in json.loads(ship.ship(run / "ppo.json", "other").read_text())
    assert not (tmp_path / "other.episodes.csv.gz").exists()
    shipped = json.loads(ship.ship(run / "ppo.json", "ppo").read_text())
    assert shipped["training_log"] == "ppo.episodes.csv.gz" and (tmp_path / "ppo.episodes.csv.gz").is_file()


def test_migrate_cards_writes_an_older_card_anew_in_the_current_schema(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """Every value kept: the card reads back as it was written in today's schema, its weights untouched; a card
    already in it is written as it is."""
    _shipped_copies(tmp_path, monkeypatch, ("ppo-lstm-noisefree", "ppo-lstm-dagger-noise"))
    path = tmp_path / "ppo-lstm-noisefree.json"
    card = ship.read_migrated(path)
    recipe, trained = card["recipe"], card["trained"]
    older = {**{k: v for k, v in card.items() if k not in ("recipe", "trained")}, "schema_version": 1,
             "config": recipe["hyperparameters"], "seed": recipe["seed"], "timesteps": trained["timesteps"],
             "train_wall_s": trained["train_wall_s"], "session_wall_s": trained["session_wall_s"],
             "trained_on": trained["date"], "command": trained["command"]}
    path.write_text(json.dumps(older, indent=1))
    weights = (tmp_path / card["weights"]).read_bytes()
    assert ship.migrate_cards(["ppo-lstm-noisefree"]) == [path]
    assert json.loads(path.read_text()) == card and (tmp_path / card["weights"]).read_bytes() == weights
    current = path.read_text()
    assert len(ship.migrate_cards([])) == 2 and path.read_text() == current
    with pytest.raises(SystemExit, match="no shipped model 'nothing'"):
        ship.migrate_cards(["nothing"])
