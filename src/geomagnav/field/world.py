"""The world region sets (``data/world_regions.json``): where world navigators train, and where they
are judged.

Both are 10°×10° boxes with |lat| ≤ 70°, each on the WGS 84 UTM zone of its centre (the paper's
box on EPSG:32333). ``train``: the paper's region and 30 boxes on a staggered lattice (latitude rows
every 15° from 65°S, four longitudes a row, alternate rows offset), every one at least 3° from each
held-out box. ``held_out``: 12 named boxes, both hemispheres and every latitude band (polar fringe,
mid, low, equatorial), that no training, model selection or tuning ever touches; only evaluation
reads them (``geomagnav reproduce``'s world protocol).
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

from geomagnav.field.region import Region

SETS = ("train", "held_out")


@lru_cache(maxsize=2)
def world_regions(which: str) -> tuple[tuple[str, Region], ...]:
    """The named regions of one set (``train`` or ``held_out``), in file order."""
    if which not in SETS:
        raise ValueError(f"unknown world region set {which!r}; choose from {', '.join(SETS)}")
    rows = json.loads(resources.files("geomagnav.data").joinpath("world_regions.json").read_text())[which]
    return tuple((row["name"], Region(*row["lat"], *row["lon"])) for row in rows)
