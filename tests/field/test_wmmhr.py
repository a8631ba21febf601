"""WMMHR2025 (issue 17): our synthesis against the ``wmmhr`` package's calculator, the grid built from it
against direct synthesis, and IGRF-14's grid untouched by the new choice."""

from __future__ import annotations

import warnings
from datetime import date, timedelta
from pathlib import Path

import numpy as np
import pytest

from geomagnav.field import FieldGrid, GridSpec, Region
from geomagnav.field.models import crust_ned, field_ned
from geomagnav.field.wmmhr import WMMHR_CORE_DEGREE, WMMHR_LAST, decimal_year, wmmhr_coefficients, wmmhr_ned


def _calculator(lat: np.ndarray, lon: np.ndarray, height: np.ndarray, when: date) -> np.ndarray:
    from wmmhr import wmmhr_calc

    calc = wmmhr_calc()
    calc.setup_time(when.year, when.month, when.day)
    calc.setup_env(lat, lon, height)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its notes on the blackout zone near the magnetic poles
        return np.column_stack(calc.forward_base())


def test_synthesis_matches_wmmhr_calc_within_0p1_nT_at_60_random_points_worldwide() -> None:
    """Six dates across the model's span (its first and last day among them), ten points each, latitude
    within ±89°, heights from −1 km (the calculator's lowest) to 1000 km (the grid's highest)."""
    rng = np.random.default_rng(17)
    first = wmmhr_coefficients().first_date
    dates = [first, WMMHR_LAST - timedelta(days=1), date(2025, 1, 1), date(2028, 2, 29),
             *(first + timedelta(days=int(d)) for d in rng.integers(0, (WMMHR_LAST - first).days, 2))]
    worst = 0.0
    for when in dates:
        lat, lon = rng.uniform(-89.0, 89.0, 10), rng.uniform(-180.0, 180.0, 10)
        height = rng.uniform(-1.0, 1000.0, 10)
        got = wmmhr_ned(lat, lon, height, when)
        worst = max(worst, float(np.max(np.abs(got - _calculator(lat, lon, height, when)))))
    assert worst <= 0.1  # measured: ~1e-10 nT, the same sum in another order
    assert decimal_year(date(2028, 2, 29)) == pytest.approx(2028 + 59 / 366)  # the package's leap-year count


def test_core_and_crust_add_up_and_the_crust_is_tens_of_nT_in_the_paper_region() -> None:
    rng = np.random.default_rng(3)
    lat, lon = rng.uniform(-15.0, -5.0, 200), rng.uniform(10.0, 20.0, 200)
    when = date(2025, 1, 1)
    total = wmmhr_ned(lat, lon, 0.0, when)
    core = wmmhr_ned(lat, lon, 0.0, when, n_max=WMMHR_CORE_DEGREE)
    crust = crust_ned("wmmhr", lat, lon, 0.0, when)
    assert crust is not None and crust_ned("igrf14", lat, lon, 0.0, when) is None
    np.testing.assert_allclose(core + crust, total, atol=1e-6)
    rms = np.sqrt(np.mean(crust ** 2, axis=0))
    assert np.all((10 < rms) & (rms < 100))  # measured 38, 37, 51 nT over the region
    # the core of WMMHR and IGRF-14 are two models of the same field: within ~100 nT here
    assert np.max(np.abs(core - field_ned("igrf14", lat, lon, 0.0, when))) < 150


@pytest.mark.parametrize("when", [date(2024, 11, 12), date(2030, 1, 1), date(2020, 6, 1)])
def test_dates_outside_wmmhr_are_refused(when: date) -> None:
    with pytest.raises(ValueError, match="outside WMMHR2025's span"):
        wmmhr_ned(0.0, 0.0, 0.0, when)
    with pytest.raises(ValueError, match="outside WMMHR2025's span"):
        GridSpec(field="wmmhr", when=when)


def test_an_unknown_field_model_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown field model 'foo'; choose from igrf14, wmmhr"):
        GridSpec(field="foo")  # type: ignore[arg-type]


#: A small region (the western Alps): its WMMHR grid builds in a fraction of a second.
ALPS = GridSpec(region=Region(44.0, 47.0, 5.0, 9.0), margin_km=10.0, field="wmmhr")


def test_the_grid_agrees_with_direct_synthesis(tmp_path: Path) -> None:
    """Nodes (spline through the 5 km synthesis grid) within 1e-4 nT of direct synthesis (measured
    ~2e-5); bilinear lookups within 0.05 nT (measured 0.017 nT in the paper's region, the crust's
    curvature against IGRF-14's 0.003); the gradient channels within 0.01 nT/km of central differences."""
    grid = FieldGrid.load(ALPS, tmp_path)
    rng = np.random.default_rng(5)
    i, j = rng.integers(0, grid.shape[0], 400), rng.integers(0, grid.shape[1], 400)
    node_ref = wmmhr_ned(grid.nodes[i, j, 9], grid.nodes[i, j, 10], 0.0, ALPS.when)
    assert np.max(np.abs(grid.nodes[i, j, :3] - node_ref)) <= 1e-4
    lat, lon = rng.uniform(44.0, 47.0, 1000), rng.uniform(5.0, 9.0, 1000)
    n, e = grid.region.to_plane(lat, lon)
    assert np.max(np.abs(grid.values(n, e) - wmmhr_ned(lat, lon, 0.0, ALPS.when))) <= 0.05
    h = 0.5

    def field(dn: float, de: float) -> np.ndarray:
        return wmmhr_ned(*grid.region.to_latlon(n[:200] + dn, e[:200] + de), 0.0, ALPS.when)

    central = np.stack([(field(h, 0) - field(-h, 0)) / (2 * h), (field(0, h) - field(0, -h)) / (2 * h)], axis=-1)
    assert np.max(np.abs(grid.gradients(n[:200], e[:200]) - central)) <= 0.01
    # the crust is in it: the WMMHR grid differs from IGRF-14's by tens of nT
    igrf = FieldGrid.load(GridSpec(region=ALPS.region, margin_km=10.0), tmp_path)
    assert np.sqrt(np.mean((igrf.nodes[..., :3] - grid.nodes[..., :3]) ** 2)) > 10


def test_equal_grids_share_a_cache_key_and_a_new_coefficient_release_gets_its_own(monkeypatch) -> None:
    """A key is a property of what the grid holds, never one literal hash: equal specs give equal keys, the
    field model and the release of the package that ships its coefficients each give another."""
    import geomagnav.field.grid as grid_module

    assert GridSpec(field="igrf14").key() == GridSpec().key()
    assert GridSpec(region=Region(44, 47, 5, 9), when=date(2020, 1, 1)).key() == \
        GridSpec(region=Region(44.0, 47.0, 5.0, 9.0), when=date(2020, 1, 1)).key()
    assert GridSpec(field="wmmhr").key() != GridSpec().key()
    igrf, wmmhr = GridSpec().key(), GridSpec(field="wmmhr").key()
    monkeypatch.setattr(grid_module, "_PPIGRF_VERSION", grid_module._PPIGRF_VERSION + ".next")
    assert GridSpec().key() != igrf
    assert GridSpec(field="wmmhr").key() == wmmhr  # another ppigrf changes no WMMHR grid
    monkeypatch.setattr(grid_module, "_WMMHR_VERSION", grid_module._WMMHR_VERSION + ".next")
    assert GridSpec(field="wmmhr").key() != wmmhr
