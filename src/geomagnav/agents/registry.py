"""Every navigator by name (the CLI's ``--agent``): one registry of classical and learned navigators.

A navigator that reads the truth (the true gradient, heading or position, through the core it is
bound to) is ``privileged`` and named ``*-oracle``; learned ones load a model (a card's path, a
shipped model's name, or by default the shipped model of their name). Register a
:class:`NavigatorSpec` in :data:`NAVIGATORS` and ``--agent NAME`` works in every command.

A navigator of another package needs no registration here (docs/extending.md): ``--agent
package.module:factory`` imports ``factory``, and an installed distribution's entry point in the group
:data:`ENTRY_POINT_GROUP` makes ``--agent NAME`` find it by name. The factory is called as
``factory(sensor=..., seed=..., model=...)`` and returns a :class:`~geomagnav.agents.base.Navigator`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Literal

from geomagnav.agents.base import Navigator
from geomagnav.agents.calibrated import HardIronCalibrated
from geomagnav.agents.classical.de import DE
from geomagnav.agents.classical.filter_oracle import FilterOracle, MagneticFilterOracle
from geomagnav.agents.classical.fit import Fit, FitOracle
from geomagnav.agents.classical.kalman import Kalman
from geomagnav.agents.classical.map_oracle import MapOracle
from geomagnav.agents.classical.mpsc import MPSC, MPSCOracle
from geomagnav.agents.classical.straight import StraightOracle
from geomagnav.agents.referenced import BodyFromReference
from geomagnav.agents.search import StuckSearch
from geomagnav.envs.sensor import SENSORS, SensorName, get_sensor
from geomagnav.field import Region

Model = str | Path | None


@dataclass(frozen=True)
class NavigatorSpec:
    """How to make the navigator ``name``: ``factory(model, seed, sensor)``; ``kind`` says whether it
    loads a trained model; ``reference`` marks a yardstick or teacher that the demo does not race."""

    name: str
    factory: Callable[[Model, int, SensorName | None, Region | None], Navigator]
    kind: Literal["classical", "learned", "external"]
    summary: str
    privileged: bool = False
    reference: bool = False
    readings: tuple[str, ...] = ("ned", "body")
    """The axes of the readings it can interpret (:attr:`geomagnav.envs.sensor.Sensor.reading`)."""

    @property
    def sensors(self) -> tuple[SensorName, ...]:
        """The registered magnetometers it reads, directly or through the reading one gives back
        (:mod:`geomagnav.agents.referenced`); with the first, when a command names none."""
        return tuple(s.name for s in SENSORS.values() if s.reading in self.readings
                     or (s.recovers is not None and get_sensor(s.recovers).reading in self.readings))

    def reads_directly(self, sensor: SensorName) -> bool:
        """Whether it reads ``sensor``'s observations as they are (else through the reading it gives back)."""
        return get_sensor(sensor).reading in self.readings

    def __post_init__(self) -> None:
        if self.privileged != self.name.endswith("-oracle"):
            raise ValueError(f"navigator {self.name!r}: privileged navigators, and only they, end in -oracle")


def _learned(name: str) -> Callable[[Model, int, SensorName | None, Region | None], Navigator]:
    def load(model: Model, seed: int, sensor: SensorName | None, region: Region | None) -> Navigator:
        from geomagnav.agents.loading import load_learned_navigator  # torch and the models load on demand

        return load_learned_navigator(name, model, sensor, region)

    return load


def _classical(make: Callable[[int, SensorName], Navigator]
               ) -> Callable[[Model, int, SensorName | None, Region | None], Navigator]:
    # make_navigator gives a classical navigator a sensor (its spec's first when none is named); the
    # oracles read the sensor (and the truth) from the core they are bound to; no region matters
    def make_classical(model: Model, seed: int, sensor: SensorName | None, region: Region | None) -> Navigator:
        assert sensor is not None
        return make(seed, sensor)

    return make_classical


NAVIGATORS: dict[str, NavigatorSpec] = {spec.name: spec for spec in (
    NavigatorSpec("ppo", _learned("ppo"), "learned", "Stable-Baselines3 PPO, MLP [64, 64]"),
    NavigatorSpec("ppo-lstm", _learned("ppo-lstm"), "learned",
                  "recurrent PPO (LSTM 64); by default the shipped noise-gated pair"),
    NavigatorSpec("mpsc", _classical(lambda seed, sensor: MPSC(sensor=sensor)), "classical",
                  "multiparameter simultaneous convergence on its own gradient fit"),
    NavigatorSpec("mpsc-oracle", _classical(lambda seed, sensor: MPSCOracle()), "classical",
                  "MPSC with the true gradient and heading", privileged=True),
    NavigatorSpec("de", _classical(lambda seed, sensor: DE(seed=seed, sensor=sensor)), "classical",
                  "differential evolution over headings, every fitness a real move"),
    NavigatorSpec("fit", _classical(lambda seed, sensor: Fit(sensor)), "classical",
                  "heads for its own field fit's least-squares target", readings=("body",)),
    NavigatorSpec("kalman", _classical(lambda seed, sensor: Kalman(sensor)), "classical",
                  "tracks H, Z and their gradient at the vehicle (a Kalman filter); fit on a noisy sensor",
                  readings=("body",)),
    NavigatorSpec("fit-oracle", _classical(lambda seed, sensor: FitOracle(sensor)), "classical",
                  "fit with the true gradient of H and Z (what knowing it is worth)", privileged=True,
                  reference=True, readings=("body",)),
    NavigatorSpec("filter-oracle", _classical(lambda seed, sensor: FilterOracle()), "classical",
                  "least-squares filter of the target with the true gradient and heading", privileged=True),
    NavigatorSpec("magnetic-filter-oracle", _classical(lambda seed, sensor: MagneticFilterOracle()), "classical",
                  "filter-oracle on H and Z alone (no declination): a teacher for strapdown students",
                  privileged=True, reference=True),
    NavigatorSpec("map-oracle", _classical(lambda seed, sensor: MapOracle()), "classical",
                  "knows the field map and its position, not the target's: flies to the nearest place the "
                  "success test calls arrived (what the field makes reachable)", privileged=True, reference=True),
    NavigatorSpec("straight-oracle", _classical(lambda seed, sensor: StraightOracle()), "classical",
                  "flies the true straight line (a yardstick of the success test)", privileged=True,
                  reference=True),
)}


ENTRY_POINT_GROUP = "geomagnav.navigators"
"""The entry-point group of navigators that other distributions install (name -> ``module:factory``)."""


def external_navigators() -> dict[str, str]:
    """Installed plug-in navigators: entry-point name -> ``module:factory``."""
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _external(name: str, target: str) -> NavigatorSpec:
    """The spec of a plug-in navigator: ``target`` is ``module:factory`` (an entry point's value or --agent's)."""
    module_name, _, attr = target.partition(":")

    def make(model: Model, seed: int, sensor: SensorName | None, region: Region | None) -> Navigator:
        try:
            factory = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"agent {name!r}: cannot import {target}: {exc}") from None
        try:
            navigator = factory(sensor=sensor or "ned", seed=seed, model=None if model is None else str(model))
        except TypeError as exc:  # most often a factory of another signature; its message says which
            raise ValueError(f"agent {name!r}: {target}(sensor=..., seed=..., model=...) failed: {exc}") from None
        if not isinstance(navigator, Navigator):
            raise ValueError(f"agent {name!r}: {target} returned {type(navigator).__name__}, not a "
                             "geomagnav.agents.base.Navigator")
        if navigator.privileged != navigator.name.endswith("-oracle"):
            raise ValueError(f"agent {name!r}: its navigator {navigator.name!r} is privileged="
                             f"{navigator.privileged}; privileged navigators, and only they, end in -oracle")
        return navigator

    if not module_name or not attr.isidentifier():
        raise ValueError(f"agent {name!r}: expected package.module:factory, got {target!r}")
    return NavigatorSpec(name, make, "external", f"plug-in {target}", privileged=name.endswith("-oracle"))


HARD_IRON = "+hard-iron"
"""Suffix of any strapdown navigator's name: the same navigator calibrating its magnetometer's hard iron
in flight (``--agent mpsc+hard-iron``; :mod:`geomagnav.agents.calibrated`)."""
SEARCH = "+search"
"""Suffix of any navigator's name (after ``+hard-iron``, if both): the same navigator with a stuck detector
and an escape leg (``--agent ppo-lstm+search``; :mod:`geomagnav.agents.search`)."""


def navigator_names(kind: str | None = None) -> list[str]:
    """The registered names, of one ``kind`` (classical, learned) or all."""
    return [name for name, spec in NAVIGATORS.items() if kind is None or spec.kind == kind]


def split_wrappers(name: str) -> tuple[str, bool, bool]:
    """``name`` without its suffixes, and whether it had :data:`HARD_IRON` and :data:`SEARCH`."""
    search = name.endswith(SEARCH)
    name = name[:-len(SEARCH)] if search else name
    hard_iron = name.endswith(HARD_IRON)
    return (name[:-len(HARD_IRON)] if hard_iron else name), hard_iron, search


def navigator_spec(name: str) -> NavigatorSpec:
    """The spec of the navigator called ``name`` (of a ``NAME+hard-iron`` or ``NAME+search``: NAME's): a
    registered one, a ``module:factory`` or an installed plug-in's entry point; ValueError if none."""
    base = split_wrappers(name)[0]
    spec = NAVIGATORS.get(base)
    if spec is not None:
        return spec
    if ":" in base:
        return _external(base, base)
    plugins = external_navigators()
    if base in plugins:
        return _external(base, plugins[base])
    raise ValueError(f"unknown agent {base!r}; choose from {', '.join([*NAVIGATORS, *plugins])}, "
                     "or give package.module:factory")


def make_navigator(name: str, model: Model = None, seed: int = 0, sensor: SensorName | None = None,
                   region: Region | None = None) -> Navigator:
    """The navigator called ``name`` for the magnetometer ``sensor`` in ``region``; learned ones load
    ``model`` (or the shipped model for ``sensor`` and ``region``: :func:`~geomagnav.agents.loading.shipped_name`).
    ``sensor`` None: ned for the classical navigators, the model's own for a learned one. A name ending
    in :data:`HARD_IRON` is that navigator flown by :class:`~geomagnav.agents.calibrated.HardIronCalibrated`
    (strapdown only), one ending in :data:`SEARCH` by :class:`~geomagnav.agents.search.StuckSearch` (once: some
    shipped defaults search already, :data:`~geomagnav.agents.loading.SEARCHING_DEFAULTS`)."""
    name, hard_iron, search = split_wrappers(name)
    spec = navigator_spec(name)
    if sensor is not None:
        get_sensor(sensor)
        if sensor not in spec.sensors:
            raise ValueError(f"agent {name!r} reads the {' or '.join(spec.sensors)} sensor, not {sensor}")
    elif spec.kind == "classical":
        sensor = spec.sensors[0]
    if spec.kind == "classical" and model is not None:
        raise ValueError(f"agent {name!r} takes no model file")
    if hard_iron and sensor is not None and not get_sensor(sensor).body_frame:  # before a model loads
        raise ValueError(f"{name}{HARD_IRON} needs the strapdown sensor, not {sensor}: a bias in the NED "
                         "reading's own axes never turns with the vehicle and cannot be told from the field")
    if spec.kind == "classical" and sensor is not None and not spec.reads_directly(sensor):
        recovered = get_sensor(sensor).recovers
        assert recovered is not None  # spec.sensors admitted it for the reading it gives back
        navigator: Navigator = BodyFromReference(spec.factory(model, seed, recovered, region), sensor)
    else:
        navigator = spec.factory(model, seed, sensor, region)
        if spec.kind == "external" and sensor is not None and get_sensor(sensor).recovers == navigator.sensor:
            navigator = BodyFromReference(navigator, sensor)  # a plug-in made for the reading this sensor gives back
    searching = isinstance(navigator, StuckSearch)  # a shipped default away from home searches already
    if searching and hard_iron:  # the search watches the calibrated reading, as in NAME+hard-iron+search
        navigator = navigator.inner
    navigator = HardIronCalibrated(navigator) if hard_iron else navigator
    return StuckSearch(navigator) if (search or searching) and not isinstance(navigator, StuckSearch) else navigator
