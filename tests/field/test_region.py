from __future__ import annotations

import numpy as np
import pytest

from geomagnav.field import Region


def test_projection_round_trip_within_1_mm() -> None:
    region = Region()
    rng = np.random.default_rng(0)
    lat, lon = rng.uniform(-15, -5, 2000), rng.uniform(10, 20, 2000)
    n, e = region.to_plane(lat, lon)
    lat2, lon2 = region.to_latlon(n, e)
    n2, e2 = region.to_plane(lat2, lon2)
    assert np.max(np.hypot(n2 - n, e2 - e)) * 1e6 < 1.0  # km -> mm
    assert np.max(np.abs(lat2 - lat)) < 1e-8 and np.max(np.abs(lon2 - lon)) < 1e-8


def test_plane_is_utm_33s_in_km() -> None:
    # On the central meridian (15°E) easting is the 500 km false easting; north first.
    n, e = Region().to_plane(-10.0, 15.0)
    assert e == pytest.approx(500.0, abs=0.05)  # tens of metres: the WGS84 -> WGS 72 datum shift
    assert n == pytest.approx(10_000 - 1105.85, abs=1.0)  # southern false northing minus ~10° of arc


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"lat_min": -95.0}, "latitude"), ({"lon_max": 200.0}, "longitude"),
     ({"lat_min": -5.0, "lat_max": -15.0}, "inverted"), ({"lon_min": 12.0, "lon_max": 12.0}, "empty"),
     ({"crs": "EPSG:99999999"}, "unknown CRS"), ({"lat_min": float("nan")}, "finite")],
)
def test_bad_regions_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Region(**kwargs)
