"""Sensors are asked, not named: outside the sensor modules no source file compares a sensor's name.

A navigator, input kind or command that needs to know what a magnetometer reads asks its :class:`Sensor`
(``get_sensor(name).body_frame``, ``.observes_heading``, ``.feeds(...)``), so that a new sensor is one module
and one registry line (geomagnav.envs.sensor).
"""

from __future__ import annotations

import re
from pathlib import Path

import geomagnav
from geomagnav.envs.sensor import SENSORS

PACKAGE = Path(geomagnav.__file__).parent
SENSOR_MODULES = PACKAGE / "envs" / "sensor"
_NAMES = "|".join(re.escape(name) for name in SENSORS)
#: ``x == "strapdown"``, ``"ned" != x``, ``sensor in ("ned", ...)``, ``sensor == 'heading-ref'``
COMPARISON = re.compile(rf"""(==|!=)\s*["']({_NAMES})["']|["']({_NAMES})["']\s*(==|!=)"""
                        rf"""|\bin\s*[(\[{{]\s*["']({_NAMES})["']""")


def _comparisons(text: str) -> list[str]:
    return [line.strip() for line in text.splitlines() if COMPARISON.search(line) and "sensor" in line]


def test_no_source_file_outside_the_sensor_modules_compares_sensor_names() -> None:
    found = {str(path.relative_to(PACKAGE)): hits for path in sorted(PACKAGE.rglob("*.py"))
             if SENSOR_MODULES not in path.parents and (hits := _comparisons(path.read_text()))}
    assert found == {}


def test_the_check_catches_a_comparison() -> None:
    assert _comparisons('    if self.sensor == "strapdown":')
    assert _comparisons("    if 'ned' != config.sensor:")
    assert _comparisons('    if sensor in ("ned", "heading-ref"):')
    assert not _comparisons("    if get_sensor(self.sensor).body_frame:")
    assert not _comparisons('    frame = env.get("measurement_frame", "ned")')  # not a sensor
