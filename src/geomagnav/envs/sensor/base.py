"""The :class:`Sensor` type: one magnetometer, what it reads and what the vehicle observes of it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: A sensor's registered name, as ``--sensor``, ``NavConfig.sensor`` and a model card's ``env`` spell it.
SensorName = str

# How the compiled step forms a reading (the env kernel's switch; a sensor with new physics adds one):
MEASURE_NED = 0
"""The field's X, Y, Z, the noise and the bias drawn per NED axis."""
MEASURE_BODY = 1
"""Forward, right, down of a level magnetometer fixed to the hull, noise and bias per body axis."""
MEASURE_REFERENCED = 2
"""A hull-fixed magnetometer resolved into NED by the heading its reference gives (true heading plus the
reference's error), that heading observed too."""


@dataclass(frozen=True)
class Sensor:
    """A magnetometer and what the vehicle observes of it.

    The first six observation columns are always the reading (three components, nT, in :attr:`reading`
    axes) and the target's signature (X_t, Y_t, Z_t in NED, nT, exact); a sensor that observes more appends
    columns (:attr:`obs_dim`). Navigators and input kinds ask the sensor these questions instead of
    comparing names.
    """

    name: SensorName
    summary: str
    """One line: what it reads (``--sensor``'s help)."""
    reading: Literal["ned", "body"]
    """The axes of observations 0–2: ``ned`` (north, east, down; with a heading reference, as far as its heading
    is right) or ``body`` (forward, right, down: only H and Z are rotation-invariant, the declination is lost)."""
    measure: int
    """How the env's compiled step forms the reading (``MEASURE_*``)."""
    observes_heading: bool = False
    """Observation 6 is the heading (rad, clockwise from grid north, in [-π, π)) that the vehicle's heading
    reference gives, its error included."""
    model_suffix: str = ""
    """What the names of the shipped models for this sensor end with (``ppo-lstm`` + suffix)."""
    extends: SensorName | None = None
    """The sensor whose observation this one's begins with (its reading in the same axes, with this one's
    errors): the navigators and shipped models made for that one fly with this one too."""

    default_inputs: str = "estimator-uncertainty"
    """The input kind a policy trains on under this sensor unless told otherwise (``geomagnav train --inputs``;
    :mod:`geomagnav.inputs.kinds`): the one its shipped models read."""

    recovers: SensorName | None = None
    """The sensor whose reading this one's observation gives back exactly: a navigator made for that one flies
    with this one through a conversion (:mod:`geomagnav.agents.referenced`)."""

    def feeds(self, sensor: SensorName) -> bool:
        """Whether a navigator made for ``sensor`` can fly with this one (its own, or the one it extends)."""
        return sensor in (self.name, self.extends)

    @property
    def obs_dim(self) -> int:
        """Columns of an observation."""
        return 7 if self.observes_heading else 6

    @property
    def body_frame(self) -> bool:
        """Whether the reading turns with the hull (a navigator then works in the magnetic frame, H and Z)."""
        return self.reading == "body"

    @property
    def hull_fixed(self) -> bool:
        """Whether the magnetometer is fixed to the hull: its noise and a bias are in body axes, and a bias
        turns with the heading in NED."""
        return self.measure != MEASURE_NED
