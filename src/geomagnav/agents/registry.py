"""Navigator names (the CLI's ``--agent``) -> constructors."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from geomagnav.agents.base import Navigator
from geomagnav.agents.classical.de import DE
from geomagnav.agents.classical.filter_oracle import FilterOracle
from geomagnav.agents.classical.mpsc import MPSC, MPSCOracle
from geomagnav.agents.classical.straight import StraightOracle

CLASSICAL: dict[str, Callable[[int], Navigator]] = {
    "mpsc": lambda seed: MPSC(),
    "mpsc-oracle": lambda seed: MPSCOracle(),
    "de": lambda seed: DE(seed=seed),
    "filter-oracle": lambda seed: FilterOracle(),
    "straight-oracle": lambda seed: StraightOracle(),
}
LEARNED = ("ppo", "ppo-lstm")
AGENT_NAMES = (*LEARNED, *CLASSICAL)


def make_navigator(name: str, model: str | Path | None = None, seed: int = 0) -> Navigator:
    """The navigator called ``name``; learned ones load ``model`` (or the shipped model)."""
    if name in CLASSICAL:
        if model is not None:
            raise ValueError(f"agent {name!r} takes no model file")
        return CLASSICAL[name](seed)
    if name in LEARNED:
        from geomagnav.agents.loading import load_learned_navigator

        return load_learned_navigator(name, model)
    raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENT_NAMES)}")
