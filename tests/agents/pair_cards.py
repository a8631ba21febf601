"""Pair cards built from copies of shipped models, for the tests of pairs
(imported by name: pytest puts this folder on the path of its tests)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from geomagnav.agents.loading import shipped_model


def write_pair_card(folder: Path, members: dict[str, str], name: str = "pair.json", **gate: float | str | bool) -> Path:
    """A pair card ``folder/name`` naming ``members`` (role -> shipped model), beside copies of them."""
    for model in members.values():
        card = shipped_model(model)
        assert card is not None
        shutil.copy(card, folder / card.name)
        shutil.copy(card.with_name(json.loads(card.read_text())["weights"]), folder)
    path = folder / name
    path.write_text(json.dumps({"format": "geomagnav-model", "algorithm": "ppo-lstm",
                                "members": {role: f"{model}.json" for role, model in members.items()},
                                "gate": {"threshold_nT": 10.0, "decide_at_step": 4, **gate}}))
    return path

