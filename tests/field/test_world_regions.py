"""The world region sets: training regions spread over the globe, held-out regions apart from them."""

from __future__ import annotations

import pytest

from geomagnav.field import Region
from geomagnav.field.world import training_regions, world_regions


def _overlap(a: Region, b: Region) -> bool:
    return a.lat_min < b.lat_max and b.lat_min < a.lat_max and a.lon_min < b.lon_max and b.lon_min < a.lon_max


def test_held_out_regions_touch_no_training_region() -> None:
    train, held = training_regions(crust=True), world_regions("held_out")
    assert len(world_regions("train")) == 31 and len(train) == 33 and len(held) == 14
    assert train[0][1] == Region()  # the paper's region trains, on its own plane
    for _, h in held:
        grown = Region(max(h.lat_min - 3, -70), min(h.lat_max + 3, 70), h.lon_min - 3, h.lon_max + 3)
        assert not any(_overlap(grown, t) for _, t in train)  # at least 3° from every training box


def test_held_out_regions_span_both_hemispheres_and_every_latitude_band() -> None:
    """Bands of 20° (0-20, 20-40, 40-60, 60-70 on both sides), each crossed by at least one box but the
    south's 60-70°, which is ocean and Antarctica's coast: Kerguelen (52-62°S) reaches into it."""
    regions = [r for _, r in world_regions("held_out")]
    bands = [(lo, lo + 20) for lo in (-60, -40, -20, 0, 20, 40)] + [(60, 70)]
    for lo, hi in bands:
        assert any(r.lat_min < hi and lo < r.lat_max for r in regions), (lo, hi)
    assert min(r.lat_min for r in regions) < -60 and all(-70 <= r.lat_min < r.lat_max <= 70 for r in regions)
    assert len({n for n, _ in world_regions("held_out")}) == 14


def test_an_unknown_set_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown world region set 'test'"):
        world_regions("test")
