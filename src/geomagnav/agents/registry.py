"""Navigator names (the CLI's ``--agent``) -> constructors."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from geomagnav.agents.base import Navigator
from geomagnav.agents.classical.de import DE
from geomagnav.agents.classical.filter_oracle import FilterOracle
from geomagnav.agents.classical.mpsc import MPSC, MPSCOracle
from geomagnav.agents.classical.straight import StraightOracle
from geomagnav.envs.sensor import Sensor, check_sensor

# (seed, sensor) -> navigator; the oracles read the sensor (and the truth) from the core they are bound to.
CLASSICAL: dict[str, Callable[[int, Sensor], Navigator]] = {
    "mpsc": lambda seed, sensor: MPSC(sensor=sensor),
    "mpsc-oracle": lambda seed, sensor: MPSCOracle(),
    "de": lambda seed, sensor: DE(seed=seed, sensor=sensor),
    "filter-oracle": lambda seed, sensor: FilterOracle(),
    "straight-oracle": lambda seed, sensor: StraightOracle(),
}
LEARNED = ("ppo", "ppo-lstm")
AGENT_NAMES = (*LEARNED, *CLASSICAL)


def make_navigator(name: str, model: str | Path | None = None, seed: int = 0, sensor: Sensor | None = None
                   ) -> Navigator:
    """The navigator called ``name`` for the magnetometer ``sensor``; learned ones load ``model`` (or the
    shipped model for ``sensor``). ``sensor`` None: ned for the classical navigators, the model's own for
    a learned one."""
    if sensor is not None:
        check_sensor(sensor)
    if name in CLASSICAL:
        if model is not None:
            raise ValueError(f"agent {name!r} takes no model file")
        return CLASSICAL[name](seed, sensor or "ned")
    if name in LEARNED:
        from geomagnav.agents.loading import load_learned_navigator

        return load_learned_navigator(name, model, sensor)
    raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENT_NAMES)}")
