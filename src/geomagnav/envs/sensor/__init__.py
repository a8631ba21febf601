"""The magnetometers, one :class:`Sensor` each, registered once in :data:`SENSORS`.

| name (module) | reads (observations 0–2) | observes beyond the target |
|---|---|---|
| ``ned`` (:mod:`.ned`), the default | X, Y, Z in NED: the paper's literal reading | — |
| ``strapdown`` (:mod:`.strapdown`) | forward, right, down of a hull-fixed magnetometer | — |
| ``heading-ref`` (:mod:`.heading_reference`) | the hull's reading resolved by a heading reference | its heading (6) |

Observations 3–5 are the target's signature X_t, Y_t, Z_t in NED (exact) under every sensor. The env,
the input kinds and the navigators take the sensor by name (``NavConfig.sensor``, a card's ``env``) and ask
:func:`get_sensor` what it reads. Adding a sensor is one module defining a :class:`Sensor` and one entry in
:data:`SENSORS`; one with new physics also adds a ``MEASURE_*`` case to the env's compiled measurement
(:mod:`geomagnav.envs.core`). Either sensor may carry a bias (:mod:`.bias`).
"""

from __future__ import annotations

from geomagnav.envs.sensor.base import (
    MEASURE_BODY,
    MEASURE_NED,
    MEASURE_REFERENCED,
    Sensor,
    SensorName,
)
from geomagnav.envs.sensor.bias import MAX_BIAS_NT, parse_bias
from geomagnav.envs.sensor.frames import (
    body_from_ned,
    hull_reading,
    magnetic_frame,
    magnetic_frame_kernel,
    ned_from_body,
    target_frame,
)
from geomagnav.envs.sensor.heading_reference import HEADING_REF
from geomagnav.envs.sensor.ned import NED
from geomagnav.envs.sensor.strapdown import STRAPDOWN

#: Every sensor by name, in ``--sensor``'s order.
SENSORS: dict[SensorName, Sensor] = {s.name: s for s in (NED, STRAPDOWN, HEADING_REF)}
DEFAULT_SENSOR: SensorName = NED.name


def check_sensor(name: str) -> SensorName:
    """``name`` itself if a sensor is registered under it; ValueError (one line) otherwise."""
    if name not in SENSORS:
        raise ValueError(f"unknown sensor {name!r}: use {', '.join(repr(s) for s in SENSORS)}")
    return name


def get_sensor(name: SensorName | Sensor) -> Sensor:
    """The registered sensor called ``name`` (a Sensor is returned as it is); ValueError otherwise."""
    if isinstance(name, Sensor):
        return name
    return SENSORS[check_sensor(name)]


__all__ = ["DEFAULT_SENSOR", "MAX_BIAS_NT", "MEASURE_BODY", "MEASURE_NED", "MEASURE_REFERENCED", "SENSORS",
           "Sensor", "SensorName", "body_from_ned", "check_sensor", "get_sensor", "hull_reading", "magnetic_frame",
           "magnetic_frame_kernel", "ned_from_body", "parse_bias", "target_frame"]
