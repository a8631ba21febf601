"""Loading learned navigators from model files (weights + JSON card, never pickle)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from geomagnav.agents.base import Navigator
from geomagnav.agents.learned import CARD_FORMAT, LearnedNavigator
from geomagnav.envs.config import stored_sensor
from geomagnav.envs.sensor import Sensor
from geomagnav.inputs.kinds import DEFAULT_INPUTS


def shipped_model(name: str) -> Path | None:
    """The model card shipped with the package under ``name`` (e.g. ``ppo-lstm``), if any."""
    path = Path(str(resources.files("geomagnav"))) / "models" / f"{name}.json"
    return path if path.is_file() else None


def model_card_path(name: str, model: str | Path | None) -> Path:
    """The card of ``model`` (a card's path, the name of a shipped model, or None for the shipped ``name``)."""
    if model is not None and not Path(model).exists() and shipped_model(str(model)) is not None:
        model = shipped_model(str(model))
    path = Path(model) if model is not None else shipped_model(name)
    if path is None:
        raise ValueError(f"no {name} model is shipped with this version; train one "
                         f"(geomagnav train --algo {name}) and pass --model PATH")
    if not path.exists():
        raise ValueError(f"model file {path} not found")
    return path


def read_card(path: Path, name: str) -> dict:
    """The JSON card at ``path``, checked to be a geomagnav model card of algorithm ``name``."""
    try:
        card = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        raise ValueError(f"model file {path} is not a geomagnav model card (JSON)") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise ValueError(f"model file {path} is not a geomagnav model card")
    if card.get("algorithm") != name:
        raise ValueError(f"model file {path} holds a {card.get('algorithm')!r} model, not {name!r}")
    return card


def shipped_name(name: str, sensor: Sensor) -> str:
    """The shipped model that ``--agent name`` picks for ``sensor``: ``name`` itself for ned,
    ``name-strapdown`` for strapdown."""
    return name if sensor == "ned" else f"{name}-{sensor}"


def card_sensor(card: dict) -> Sensor:
    """The sensor a model was trained with (cards without one predate the strapdown sensor: ned)."""
    return stored_sensor(card["env"]) if isinstance(card.get("env"), dict) else "ned"


def load_learned_navigator(name: str, model: str | Path | None, sensor: Sensor | None = None) -> Navigator:
    """``model``: a card's path, the name of a shipped model, or None for the shipped model of ``name``
    for ``sensor`` (:func:`shipped_name`). With ``sensor`` given, a model trained with the other sensor
    is refused. A card with ``members`` is a noise-gated pair (:mod:`geomagnav.agents.gated`) of the
    cards it names (paths relative to its folder)."""
    if model is None and sensor is not None and sensor != "ned":
        model = shipped_model(shipped_name(name, sensor))
        if model is None:
            raise ValueError(f"no {name} model for the {sensor} sensor is shipped yet; train one (geomagnav train "
                             f"--algo {name} --sensor {sensor} --inputs observation --out DIR) and pass "
                             f"--model DIR/{name}.json")
    path = model_card_path(name, model)
    card = read_card(path, name)
    if "members" in card:
        navigator = _load_gated(path, card, name)
    else:
        navigator = _load_single(path, card, name)
    if sensor is not None and navigator.sensor != sensor:
        raise ValueError(f"model {path.name} was trained with the {navigator.sensor} sensor, not {sensor}; "
                         f"use it with --sensor {navigator.sensor} or pick a {sensor} model")
    return navigator


def _load_single(path: Path, card: dict, name: str) -> Navigator:
    weights = path.with_name(str(card.get("weights", "")))
    if not card.get("weights") or not weights.is_file():
        raise ValueError(f"model file {path}: its weights file {weights.name!r} is missing")
    if name == "ppo-lstm":
        from geomagnav.agents.fast_policy import NumpyLSTMActor
        from geomagnav.agents.ppo_lstm import PPOLSTMAgent

        try:
            policy = NumpyLSTMActor(PPOLSTMAgent.load(weights))
        except Exception as exc:  # safetensors raises its own types on damaged files
            raise ValueError(f"model weights {weights} are damaged or not a PPO-LSTM model: {exc}") from None
    else:
        from geomagnav.agents.sb3_ppo import SB3PPOPolicy

        try:
            policy = SB3PPOPolicy.load(weights)
        except Exception as exc:  # safetensors raises its own types on damaged files
            raise ValueError(f"model weights {weights} are damaged or not a PPO model: {exc}") from None
    return LearnedNavigator(name, policy, card.get("inputs", DEFAULT_INPUTS), card_sensor(card))


def _load_gated(path: Path, card: dict, name: str) -> Navigator:
    from geomagnav.agents.gated import NoiseGatedNavigator

    members = card["members"]
    if not isinstance(members, dict) or set(members) != {"quiet", "noisy"}:
        raise ValueError(f"model file {path}: 'members' must name a 'quiet' and a 'noisy' model card")
    loaded = {}
    for role, file in members.items():
        member = path.parent / str(file)
        if not member.is_file():
            raise ValueError(f"model file {path}: its {role} member {file!r} is missing")
        if member.resolve() == path.resolve():
            raise ValueError(f"model file {path}: its {role} member {file!r} is the pair itself")
        if "members" in read_card(member, name):  # checked before loading: pairs could name each other
            raise ValueError(f"model file {path}: its {role} member {file!r} is itself a pair")
        navigator = load_learned_navigator(name, member)
        assert isinstance(navigator, LearnedNavigator)
        loaded[role] = navigator
    gate = {k: v for k, v in card.get("gate", {}).items() if k in ("threshold_nT", "decide_at_step")}
    return NoiseGatedNavigator(name, loaded["quiet"], loaded["noisy"], **gate)  # its defaults where unset
