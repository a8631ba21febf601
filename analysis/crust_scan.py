"""Where the crust is strong: 10° boxes ranked by the RMS of WMMHR's crustal field over them.

``python -m analysis.crust_scan [--step 5] [--lat=-60,50] [--top 20] [--spacing 0.25]``: every box of 10° × 10°
whose south-west corner lies on a ``step``° lattice within ``lat``, the RMS (nT) of the crustal field's
X, Y, Z (WMMHR's degrees 16–133 at the surface, 2025-01-01) on a ``spacing``° grid over it, the strongest
first, each marked where it lies within 3° of a world box (``geomagnav.field.world``: held-out, training or
crustal training): how the strong-anomaly regions of the world sets were found (the Kursk anomaly, 45–55° N
30–40° E, ~400 nT, and Yukon, 60–70° N 140–130° W, ~170 nT, held out; Bangui's, 0–10° N 15–25° E, ~230 nT,
and Kola, ~120 nT, ``train_crust``; the other held-out regions 29–159 nT).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from datetime import date

import numpy as np

from geomagnav.field import Region
from geomagnav.field.models import crust_ned
from geomagnav.field.world import world_regions

MARGIN_DEG = 3.0
"""How near a world box a candidate may come before it is marked as touching it (the world sets' own gap)."""


@dataclass(frozen=True)
class Box:
    """A 10° × 10° box and the RMS (nT) of the crustal X, Y, Z over it."""

    lat: float
    lon: float
    rms_nT: float
    near: str
    """``held_out``, ``train``, ``train_crust`` or empty: the world set it lies within :data:`MARGIN_DEG` of."""


def crust_rms(lat: float, lon: float, spacing: float = 0.25) -> float:
    """RMS (nT) of WMMHR's crustal X, Y, Z over the 10° box with south-west corner (lat, lon)."""
    la, lo = np.meshgrid(np.arange(lat, lat + 10.0 + 1e-9, spacing), np.arange(lon, lon + 10.0 + 1e-9, spacing),
                         indexing="ij")
    crust = crust_ned("wmmhr", la.ravel(), lo.ravel(), 0.0, date(2025, 1, 1))
    return float(np.sqrt((crust ** 2).sum(axis=1).mean()))


def near_world(lat: float, lon: float) -> str:
    """The world set whose boxes the 10° box at (lat, lon) comes within :data:`MARGIN_DEG` of (held-out first)."""
    for which in ("held_out", "train", "train_crust"):
        for _, r in world_regions(which):
            if _overlaps(Region(lat, lat + 10.0, lon, lon + 10.0), r, MARGIN_DEG):
                return which
    return ""


def _overlaps(a: Region, b: Region, margin: float) -> bool:
    return (a.lat_min < b.lat_max + margin and a.lat_max > b.lat_min - margin
            and a.lon_min < b.lon_max + margin and a.lon_max > b.lon_min - margin)


def scan(step: float = 5.0, lats: tuple[float, float] = (-60.0, 50.0), spacing: float = 0.25) -> list[Box]:
    """Every box of the lattice, strongest crust first."""
    boxes = [Box(la, lo, crust_rms(la, lo, spacing), near_world(la, lo))
             for la in np.arange(lats[0], lats[1] + 1e-9, step) for lo in np.arange(-180.0, 170.0 + 1e-9, step)]
    return sorted(boxes, key=lambda b: -b.rms_nT)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=5.0, help="lattice of the boxes' corners, degrees (default 5)")
    parser.add_argument("--lat", default="-60,50", help="range of the corners' latitudes (default -60,50)")
    parser.add_argument("--top", type=int, default=20, help="boxes listed (default 20)")
    parser.add_argument("--spacing", type=float, default=0.25, help="grid over a box, degrees (default 0.25)")
    args = parser.parse_args(argv)
    lo, hi = (float(x) for x in args.lat.split(","))
    print("| box (lat, lon) | crust RMS nT | near a world set |\n|---|---|---|")
    for b in scan(args.step, (lo, hi), args.spacing)[: args.top]:
        print(f"| {b.lat:g}..{b.lat + 10:g}° N, {b.lon:g}..{b.lon + 10:g}° E | {b.rms_nT:.0f} | {b.near or '—'} |")


if __name__ == "__main__":
    main()
