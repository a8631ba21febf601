"""Loading learned navigators from model files (weights + JSON card, never pickle)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from geomagnav.agents.base import Navigator


def shipped_model(name: str) -> Path | None:
    """The model shipped with the package for ``name``, if any."""
    path = Path(str(resources.files("geomagnav"))) / "models" / f"{name}.json"
    return path if path.is_file() else None


def load_learned_navigator(name: str, model: str | Path | None) -> Navigator:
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
    if not isinstance(card, dict) or card.get("format") != "geomagnav-model":
        raise ValueError(f"model file {path} is not a geomagnav model card")
    if card.get("algorithm") != name:
        raise ValueError(f"model file {path} holds a {card.get('algorithm')!r} model, not {name!r}")
    raise ValueError(f"model file {path}: loading {name} models is not supported by this version")
