"""Loading learned navigators from model files (weights + JSON card, never pickle)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from geomagnav.agents.base import Navigator
from geomagnav.agents.learned import CARD_FORMAT, LearnedNavigator


def shipped_model(name: str) -> Path | None:
    """The model card shipped with the package under ``name`` (e.g. ``ppo-lstm``), if any."""
    path = Path(str(resources.files("geomagnav"))) / "models" / f"{name}.json"
    return path if path.is_file() else None


def load_learned_navigator(name: str, model: str | Path | None) -> Navigator:
    """``model``: a card's path, the name of a shipped model, or None for the shipped ``name``."""
    if model is not None and not Path(model).exists() and shipped_model(str(model)) is not None:
        model = shipped_model(str(model))
    path = Path(model) if model is not None else shipped_model(name)
    if path is None:
        raise ValueError(f"no {name} model is shipped with this version; train one "
                         f"(geomagnav train --algo {name}) and pass --model PATH")
    if not path.exists():
        raise ValueError(f"model file {path} not found")
    try:
        card = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        raise ValueError(f"model file {path} is not a geomagnav model card (JSON)") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise ValueError(f"model file {path} is not a geomagnav model card")
    if card.get("algorithm") != name:
        raise ValueError(f"model file {path} holds a {card.get('algorithm')!r} model, not {name!r}")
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
    return LearnedNavigator(name, policy, card.get("inputs", "navigator-features"))
