"""ppigrf (our field source) against an independent synthesis of the same IGRF-14 coefficients."""

from __future__ import annotations

import os
from datetime import date

import numpy as np
import ppigrf
import pytest
from chaosmagpy import coordinate_utils, data_utils, model_utils

from geomagnav.field.igrf import FieldElements, check_date, igrf_ned


def test_ppigrf_matches_chaosmagpy_synthesis_within_0p1_nT() -> None:
    """chaosmagpy's own SH synthesis and geodetic rotation, at 50 points of and around the region."""
    times, coeffs, _ = data_utils.load_shcfile(os.path.join(os.path.dirname(ppigrf.__file__), "IGRF14.shc"))
    epoch_2025 = 9132.0  # 2025-01-01 in days since 2000-01-01 (chaosmagpy's mjd2000)
    g = coeffs[:, int(np.flatnonzero(times == epoch_2025)[0])]
    rng = np.random.default_rng(7)
    lat, lon = rng.uniform(-25, 5, 50), rng.uniform(0, 30, 50)
    height = np.zeros(50)
    radius, theta = coordinate_utils.gg_to_geo(height, 90.0 - lat)
    b_r, b_t, b_p = model_utils.synth_values(g, radius, theta, lon)
    _, _, x_gd, z_gd = coordinate_utils.geo_to_gg(radius, theta, b_r, b_t)
    ours = igrf_ned(lat, lon, 0.0, date(2025, 1, 1))
    np.testing.assert_allclose(ours[:, 0], x_gd, atol=0.1)
    np.testing.assert_allclose(ours[:, 1], b_p, atol=0.1)
    np.testing.assert_allclose(ours[:, 2], z_gd, atol=0.1)  # both downward


def test_ned_components_have_the_expected_signs_in_the_region() -> None:
    # Southern hemisphere near the geomagnetic equator: field points north and up (Z < 0).
    x, y, z = igrf_ned(np.array([-10.0]), np.array([15.0]), 0.0, date(2025, 1, 1))[0]
    assert 18_000 < x < 26_000 and z < -15_000 and abs(y) < 3_000


def test_derived_elements_by_hand() -> None:
    e = FieldElements.from_xyz(np.array([3.0, 4.0, -12.0]))
    # libm's hypot and NumPy's sqrt: within a float64 unit of the exact 5 and 13 (a wrong formula is ~1 off)
    assert (e.H, e.F) == pytest.approx((5.0, 13.0), rel=1e-12, abs=0)
    assert e.D == pytest.approx(np.degrees(np.arctan2(4, 3)))  # approx's default 1e-6: the same arctan2
    assert e.I == pytest.approx(-np.degrees(np.arctan2(12, 5)))


@pytest.mark.parametrize("when", [date(1899, 12, 31), date(2030, 1, 2), date(2100, 1, 1)])
def test_dates_outside_igrf14_are_refused(when: date) -> None:
    with pytest.raises(ValueError, match="outside IGRF-14"):
        check_date(when)
