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


# ---------------------------------------------------------------------- any region (issue 16)
from pyproj.aoi import AreaOfInterest  # noqa: E402
from pyproj.database import query_utm_crs_info  # noqa: E402

from geomagnav.field.region import AROUND_MARGIN_KM, PAPER_CRS, utm_crs  # noqa: E402


@pytest.mark.parametrize(("lat", "lon", "code"), [
    (45.0, 7.0, "EPSG:32632"),     # Turin: zone 32 is 6°E–12°E, north
    (-33.0, 151.0, "EPSG:32756"),  # Sydney: zone 56 is 150°E–156°E, south
    (0.0, 0.5, "EPSG:32631"),      # the equator counts as north
    (-0.1, -0.5, "EPSG:32730"),    # zone 30 is 6°W–0°
    (60.0, 5.0, "EPSG:32631"),     # no Norway exception (zone 32V of the military grid)
    (-10.0, 179.9, "EPSG:32760"), (10.0, -179.9, "EPSG:32601"), (20.0, 180.0, "EPSG:32601"),
])
def test_utm_zone_of_a_point_hand_checked(lat: float, lon: float, code: str) -> None:
    assert utm_crs(lat, lon) == code
    # The same zone EPSG's own area of use gives (pyproj's database; two zones share a meridian).
    if lat != 0.0 and lon % 6.0 != 0.0:
        found = query_utm_crs_info(datum_name="WGS 84", area_of_interest=AreaOfInterest(lon, lat, lon, lat))
        assert [f"EPSG:{c.code}" for c in found] == [code]


def test_a_box_gets_the_utm_zone_of_its_centre_and_the_paper_box_keeps_its_plane() -> None:
    assert Region(40.0, 50.0, 2.0, 12.0).crs == "EPSG:32632"      # centre 45°N 7°E
    assert Region(-38.0, -28.0, 146.0, 156.0).crs == "EPSG:32756"  # centre 33°S 151°E
    assert Region(-15, -5, 10, 20) == Region() and Region().crs == PAPER_CRS == "EPSG:32333"
    assert Region(-15, -5, 10, 20, "EPSG:32733").crs == "EPSG:32733"  # a CRS given is kept
    # North first on the plane: Turin's UTM coordinates, by hand from the zone's central meridian 9°E.
    n, e = Region(40.0, 50.0, 2.0, 12.0).to_plane(45.0, 9.0)
    assert e == pytest.approx(500.0, abs=1e-6) and n == pytest.approx(0.9996 * 5000.0, abs=20.0)


@pytest.mark.parametrize(("box", "crs", "message"), [
    ((65.0, 71.0, 0.0, 10.0), None, "outside ±70°"), ((-75.0, -65.0, 0.0, 10.0), None, "outside ±70°"),
    ((0.0, 10.0, 0.0, 20.5), None, "at most 20°"), ((0.0, 10.0, 5.0, 5.0), None, "empty"),
    ((0.0, 10.0, 0.0, 10.0), "EPSG:4326", "not a projected CRS"),
    ((30.0, 40.0, -100.0, -90.0), "EPSG:32633", "distorts the box"),  # a zone 100° away
    ((20.0, 30.0, 0.0, 10.0), "EPSG:3857", "distorts the box"),  # web Mercator: 1/cos 30° - 1 = 15 %
])
def test_boxes_and_planes_outside_the_limits_are_refused(box: tuple, crs: str | None, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Region(*box, crs)


def test_every_20_degree_box_fits_the_utm_zone_of_its_centre() -> None:
    # The worst case: centre on a zone edge at the equator, the far edge 13° from the central meridian.
    for lat in (-70.0, -10.0, 0.0, 50.0):
        Region(max(lat - 0.5, -70.0), min(lat + 0.5, 70.0), -4.0, 16.0)


def test_region_around_points_keeps_the_margin() -> None:
    import pyproj

    sydney, canberra = (-33.87, 151.21), (-35.28, 149.13)  # 247 km apart: the 200 km margin applies
    region = Region.around([sydney[0], canberra[0]], [sydney[1], canberra[1]])
    assert region.crs == utm_crs(*region.centre) == "EPSG:32756"
    geod = pyproj.Geod(ellps="WGS84")

    def km(a: tuple[float, float], b: tuple[float, float]) -> float:
        return geod.inv(a[1], a[0], b[1], b[0])[2] / 1e3

    # Each edge against the point nearest it: north and east Sydney, south and west Canberra.
    margins = [km(sydney, (region.lat_max, sydney[1])), km(sydney, (sydney[0], region.lon_max)),
               km(canberra, (region.lat_min, canberra[1])), km(canberra, (canberra[0], region.lon_min))]
    assert all(AROUND_MARGIN_KM <= m <= AROUND_MARGIN_KM + 12 for m in margins), margins
    # Points far apart get half their separation: Luanda to Menongue is 900 km.
    far = Region.around([-8.84, -14.66], [13.23, 17.69])
    assert km((-14.66, 17.69), (far.lat_min, 17.69)) >= 0.5 * km((-8.84, 13.23), (-14.66, 17.69))
    # Near 70° the box is clipped; a pair too far apart in longitude is refused.
    assert Region.around([69.5], [20.0]).lat_max == 70.0
    with pytest.raises(ValueError, match="at most 20°"):
        Region.around([0.0, 0.0], [0.0, 30.0])
    with pytest.raises(ValueError, match="outside ±70°"):
        Region.around([75.0], [0.0])


def test_a_box_across_the_antimeridian_is_refused_with_what_to_do_instead(capsys: pytest.CaptureFixture[str]) -> None:
    """170°E to 170°W is 20° wide but crosses ±180°: the refusal says that such boxes are not supported
    and which boxes on one side of it to give instead, each of them a region that works."""
    with pytest.raises(ValueError) as info:
        Region(-10.0, -5.0, 170.0, -170.0)
    message = str(info.value)
    assert "across the antimeridian (±180° longitude) is not supported" in message and "UTM zone" in message
    assert "with lon_min < lon_max within [-180, 180]" in message and "\n" not in message
    assert message.endswith("split this one into -10,-5,170,180 and -10,-5,-180,-170")
    assert Region(-10.0, -5.0, 170.0, 180.0).crs == "EPSG:32760"  # the boxes it names are regions
    assert Region(-10.0, -5.0, -180.0, -170.0).crs == "EPSG:32701"
    # 180°E is 180°W: a box from it to 170°W is one on the western side
    with pytest.raises(ValueError, match=r"not supported.*: this one is 0,10,-180,-170$"):
        Region(0.0, 10.0, 180.0, -170.0)
    # far too wide that way round: most likely inverted, still with the rule
    with pytest.raises(ValueError, match=r"empty or inverted region: lon_min 20 > lon_max 10; .*\(swap them\).*"
                                         "antimeridian"):
        Region(0.0, 10.0, 20.0, 10.0)
    # as --region gives it: one line, exit 2
    from geomagnav.cli import main

    assert main(["field", "--region", "-10,-5,170,-170"]) == 2
    err = capsys.readouterr().err
    assert "split this one into -10,-5,170,180 and -10,-5,-180,-170" in err and err.count("\n") == 1


def test_points_on_both_sides_of_the_antimeridian_are_refused_as_such() -> None:
    with pytest.raises(ValueError, match=r"both sides of the antimeridian \(±180° longitude\).*not supported.*"
                                         "give points on one side of it"):
        Region.around([0.0, 1.0], [179.0, -179.0])
    assert Region.around([0.0], [179.5]).lon_max == 180.0  # near it on one side: clipped, as at ±70°
    with pytest.raises(ValueError, match="at most 20°"):  # too far apart either way round
        Region.around([0.0, 0.0], [-100.0, 100.0])


def test_region_keys_tell_apart_boxes_that_differ_in_any_digit() -> None:
    assert Region(40.0, 41.0, 5.0, 6.0).key() != Region(40.0, 41.0, 5.0, 6.000000001).key()
    assert Region(40, 41, 5, 6).key() == Region(40.0, 41.0, 5.0, 6.0).key()
    assert Region(40.0, 41.0, 5.0, 6.0).key() != Region(40.0, 41.0, 5.0, 6.0, "EPSG:32632").key()


def test_region_label() -> None:
    assert Region().label() == "15°S–5°S, 10°E–20°E"
    assert Region(-2.0, 3.5, -8.0, 0.0).label() == "2°S–3.5°N, 8°W–0°"


def test_a_box_grows_by_the_margin_within_the_limits_of_a_region() -> None:
    assert Region(40.0, 50.0, 0.0, 10.0).widened(5.0) == Region(35.0, 55.0, -5.0, 15.0)
    assert Region(60.0, 70.0, -140.0, -130.0).widened(5.0) == Region(55.0, 70.0, -145.0, -125.0)  # the 70° cap
    wide = Region(10.0, 20.0, 100.0, 115.0).widened(5.0)  # 25° of longitude would be too wide: 20° about the centre
    assert (wide.lon_min, wide.lon_max) == pytest.approx((97.5, 117.5), abs=1e-12)


def test_a_widened_box_keeps_a_plane_it_is_given_and_otherwise_takes_its_own() -> None:
    home = Region()
    assert home.widened(5.0).crs != PAPER_CRS  # a new box, on its centre's WGS 84 zone
    assert home.widened(5.0, crs=home.crs).crs == PAPER_CRS
    with pytest.raises(ValueError, match="distorts the box"):
        Region(40.0, 50.0, 0.0, 10.0).widened(5.0, crs="EPSG:32633")  # 15° E's zone cannot hold 5° W
