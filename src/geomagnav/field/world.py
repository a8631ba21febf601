"""The world region sets (``data/world_regions.json``): where world navigators train, and where they
are judged.

All are 10°×10° boxes with |lat| ≤ 70°, each on the WGS 84 UTM zone of its centre (the paper's
box on EPSG:32333). ``train``: the paper's region and 30 boxes on a staggered lattice (latitude rows
every 15° from 65°S, four longitudes a row, alternate rows offset), every one at least 3° from each
held-out box. ``train_crust``: two boxes where the crust is strong (Bangui, ~230 nT RMS of WMMHR's
crustal field over the box; Kola, ~120 nT), which a world with the crust trains on besides ``train``
(:func:`training_regions`): on the core field alone they are two more boxes of a smooth field. ``held_out``:
14 named boxes, both hemispheres and every latitude band (polar fringe, mid, low, equatorial), two of them
where the crust is strongest outside ``train_crust`` (Kursk, ~400 nT; Yukon, ~170 nT; the others 29–159),
that no training, model selection or tuning ever touches; only evaluation reads them (``geomagnav
reproduce``'s world protocol). ``python -m analysis.crust_scan`` ranks boxes by their crust.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources

from geomagnav.field.region import Region

SETS = ("train", "train_crust", "held_out")


@cache
def world_regions(which: str) -> tuple[tuple[str, Region], ...]:
    """The named regions of one set (one of :data:`SETS`), in file order."""
    if which not in SETS:
        raise ValueError(f"unknown world region set {which!r}; choose from {', '.join(SETS)}")
    rows = json.loads(resources.files("geomagnav.data").joinpath("world_regions.json").read_text())[which]
    return tuple((row["name"], Region(*row["lat"], *row["lon"])) for row in rows)


def training_regions(crust: bool) -> tuple[tuple[str, Region], ...]:
    """Where ``geomagnav train --world`` trains: ``train``, and with a field that has the crust ``train_crust``
    too (a crustal world is judged where the crust is strong, so it trains there as well)."""
    return world_regions("train") + (world_regions("train_crust") if crust else ())
