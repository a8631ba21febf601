"""A constant magnetometer bias (hard iron): magnetized parts of the vehicle that turn with it.

``NavConfig(bias_nT=(bx, by, bz))``, ``--bias NT`` or ``--bias BX,BY,BZ``: in the sensor's own axes (NED for
a sensor that reads NED directly; forward, right, down for a hull-fixed one, so that in NED it turns with the
heading), unknown to the navigator. Each episode draws its sign per axis (+ or − with probability 1/2 each,
from the disturbances' stream of :mod:`geomagnav.envs.external`, derived from the env's ``np_random``); the
magnitude of each axis is the configured one; it stays constant over the episode. All zero (the default):
nothing is drawn.
"""

from __future__ import annotations

import math

#: Largest bias magnitude accepted on an axis (nT), as for the noise σ: beyond it the bias buries the
#: Earth's field (under 70,000 nT) entirely.
MAX_BIAS_NT = 1e5


def parse_bias(spec: str | float | tuple[float, ...] | list[float] | None) -> tuple[float, float, float]:
    """The per-axis bias magnitudes (nT) of ``NT`` (all axes) or ``BX,BY,BZ`` (a string, a number or a
    sequence of three); each finite, >= 0 and <= :data:`MAX_BIAS_NT`. ValueError (one line) otherwise."""
    if spec is None:
        return (0.0, 0.0, 0.0)
    if isinstance(spec, str):
        parts = spec.split(",")
        try:
            values = [float(x) for x in parts]
        except ValueError:
            raise ValueError(f"bias expects NT or BX,BY,BZ (nT, each >= 0), got {spec!r}") from None
    elif isinstance(spec, int | float):
        values = [float(spec)]
    else:
        values = [float(x) for x in spec]
    if len(values) == 1:
        values *= 3
    if len(values) != 3:
        raise ValueError(f"bias expects one magnitude or three (BX,BY,BZ), got {len(values)}: {spec!r}")
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise ValueError(f"bias magnitudes must be finite numbers >= 0 nT (each episode draws the signs), "
                         f"got {spec!r}")
    if max(values) > MAX_BIAS_NT:
        raise ValueError(f"bias must be at most {MAX_BIAS_NT:g} nT (the field itself is under 70,000 nT), "
                         f"got {max(values):g}")
    return (values[0], values[1], values[2])
