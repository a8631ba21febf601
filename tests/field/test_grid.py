"""FieldGrid against direct ppigrf calls, its cache, and its errors."""

from __future__ import annotations

import hashlib
import json
from datetime import date
from pathlib import Path

import numpy as np
import pytest

from geomagnav.field import FieldGrid, GridBoundsError, GridSpec, Region, igrf_ned


def _random_points(grid: FieldGrid, k: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lat, lon = rng.uniform(-15, -5, k), rng.uniform(10, 20, k)
    n, e = grid.region.to_plane(lat, lon)
    return lat, lon, n, e


def test_values_match_ppigrf_within_0p05_nT(grid: FieldGrid) -> None:
    lat, lon, n, e = _random_points(grid, 1500, seed=1)
    reference = igrf_ned(lat, lon, 0.0, grid.spec.when)
    assert np.max(np.abs(grid.values(n, e) - reference)) <= 0.05
    assert np.allclose([grid.value(n[i], e[i]) for i in range(20)], reference[:20], atol=0.05, rtol=0)


def test_gradient_matches_central_differences_of_ppigrf_within_0p01_nT_per_km(grid: FieldGrid) -> None:
    _, _, n, e = _random_points(grid, 1000, seed=2)
    h = 0.5  # km; the difference quotient's own error is ~h²/6·f''' ≈ 1e-6 nT/km

    def field(dn: float, de: float) -> np.ndarray:
        lat, lon = grid.region.to_latlon(n + dn, e + de)
        return igrf_ned(lat, lon, 0.0, grid.spec.when)

    central = np.stack([(field(h, 0) - field(-h, 0)) / (2 * h), (field(0, h) - field(0, -h)) / (2 * h)], axis=-1)
    got = grid.gradients(n, e)
    assert got.shape == (1000, 3, 2)
    assert np.max(np.abs(got - central)) <= 0.01
    assert np.allclose(grid.gradient(n[0], e[0]), central[0], atol=0.01)
    # The region's field: X grows ~7.6 nT/km northward, the strongest of the six terms.
    assert 5 < np.mean(got[:, 0, 0]) < 10


def test_lat_lon_channels_match_the_projection(grid: FieldGrid) -> None:
    lat, lon, n, e = _random_points(grid, 500, seed=3)
    latlon = grid.sample(n, e, slice(9, 11))
    assert np.max(np.abs(latlon - np.column_stack([lat, lon]))) < 1e-6  # degrees, ~0.1 m


def test_lookup_outside_the_grid_raises(grid: FieldGrid) -> None:
    with pytest.raises(GridBoundsError, match="outside the field grid"):
        grid.value(grid.n1 + 1.0, grid.e0 + 10)
    with pytest.raises(GridBoundsError):
        grid.values(np.array([grid.n0 + 10, np.nan]), np.array([grid.e0 + 10, grid.e0 + 10]))


def test_elements_at_a_city(grid: FieldGrid) -> None:
    el = grid.elements_at(-8.8383, 13.2344)  # Luanda
    ref = igrf_ned(np.array([-8.8383]), np.array([13.2344]), 0.0, date(2025, 1, 1))[0]
    assert np.allclose([el.X, el.Y, el.Z], ref, atol=0.05)
    assert el.F == pytest.approx(np.linalg.norm(ref), abs=0.05)
    with pytest.raises(ValueError, match="latitude"):
        grid.elements_at(-91.0, 13.0)


SMALL = GridSpec(region=Region(-10.0, -9.0, 14.0, 15.0), spacing_km=2.0, margin_km=4.0)


def test_cache_is_written_atomically_and_reused(tmp_path: Path) -> None:
    built = FieldGrid.load(SMALL, tmp_path)
    files = list(tmp_path.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npz"  # no temporary left behind
    mtime = files[0].stat().st_mtime_ns
    again = FieldGrid.load(SMALL, tmp_path)
    assert files[0].stat().st_mtime_ns == mtime
    np.testing.assert_array_equal(again.nodes, built.nodes)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "flip"])
def test_corrupt_cache_is_rebuilt_not_trusted(tmp_path: Path, damage: str) -> None:
    good = FieldGrid.load(SMALL, tmp_path)
    path = next(tmp_path.iterdir())
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a grid")
    else:  # same size and valid zip structure is not enough: one flipped byte in the data
        data = bytearray(raw)
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    rebuilt = FieldGrid.load(SMALL, tmp_path)
    np.testing.assert_array_equal(rebuilt.nodes, good.nodes)


def _rewrite_meta(path: Path, change: dict[str, object], recompute: bool) -> None:
    """Edit a cache file's metadata, its nodes intact; with ``recompute`` its checksum too, as a
    deliberate edit (or a writer that hashed the wrong georeference) would."""
    with np.load(path, allow_pickle=False) as data:
        meta, nodes = json.loads(str(data["meta"])), data["nodes"]
    meta.update(change)
    if recompute:
        meta["sha256"] = FieldGrid._checksum(meta, nodes)
    with path.open("wb") as fh:
        np.savez(fh, nodes=nodes, meta=np.array(json.dumps(meta)))


def _tamper(meta: dict, what: str) -> dict[str, object]:
    """The metadata change named ``what``: origin moved 50 km, another spacing, spec or shape."""
    spec = dict(meta["spec"])
    if what == "spec":
        spec["date"] = "2020-01-01"
    return {"n0": {"n0": meta["n0"] + 50.0}, "e0": {"e0": meta["e0"] - 50.0},
            "spacing": {"spacing_km": 1.0}, "spec": {"spec": spec},
            "shape": {"shape": [meta["shape"][1], meta["shape"][0], meta["shape"][2]]}}[what]


@pytest.mark.parametrize("recompute", [False, True], ids=["stale checksum", "recomputed checksum"])
@pytest.mark.parametrize("what", ["n0", "e0", "spacing", "spec", "shape"])
def test_a_cache_whose_georeference_or_spec_was_changed_is_rebuilt(tmp_path: Path, what: str,
                                                                    recompute: bool) -> None:
    """Nodes intact, metadata not: trusted, a moved n0 of 50 km gave X 31206.8 instead of 30897.7 nT."""
    good = FieldGrid.load(SMALL, tmp_path)
    path = next(tmp_path.iterdir())
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    assert meta["spec"] == SMALL.describe() and meta["shape"] == [*good.shape, 11]
    _rewrite_meta(path, _tamper(meta, what), recompute)
    n, e = good.region.to_plane(-9.5, 14.5)
    rebuilt = FieldGrid.load(SMALL, tmp_path)
    assert (rebuilt.n0, rebuilt.e0, rebuilt.h, rebuilt.shape) == (good.n0, good.e0, good.h, good.shape)
    np.testing.assert_array_equal(rebuilt.value(n, e), good.value(n, e))
    assert FieldGrid._read_cache(path, SMALL) is not None  # the rebuild replaced the file with a good one


def test_a_truncated_cache_is_rebuilt_with_the_right_values(tmp_path: Path) -> None:
    good = FieldGrid.load(SMALL, tmp_path)
    path = next(tmp_path.iterdir())
    path.write_bytes(path.read_bytes()[:-100])
    n, e = good.region.to_plane(-9.3, 14.2)
    np.testing.assert_array_equal(FieldGrid.load(SMALL, tmp_path).value(n, e), good.value(n, e))
    assert FieldGrid._read_cache(path, SMALL) is not None


def test_an_intact_cache_is_read_not_rebuilt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    good = FieldGrid.load(SMALL, tmp_path)
    monkeypatch.setattr(FieldGrid, "build", classmethod(lambda cls, spec: pytest.fail("rebuilt an intact cache")))
    again = FieldGrid.load(SMALL, tmp_path)
    assert (again.n0, again.e0, again.h) == (good.n0, good.e0, good.h)
    np.testing.assert_array_equal(again.nodes, good.nodes)


def test_a_cache_in_the_old_layout_is_rebuilt(tmp_path: Path) -> None:
    """A file that checksums its nodes only (no spec, no georeference) is not trusted."""
    good = FieldGrid.load(SMALL, tmp_path)
    path = next(tmp_path.iterdir())
    meta = {"key": SMALL.key(), "n0": good.n0 + 50.0, "e0": good.e0,
            "sha256": hashlib.sha256(good.nodes.tobytes()).hexdigest()}
    with path.open("wb") as fh:
        np.savez(fh, nodes=good.nodes, meta=np.array(json.dumps(meta)))
    assert FieldGrid.load(SMALL, tmp_path).n0 == good.n0


@pytest.mark.parametrize("blocked", ["under a file", "a directory at the cache file"])
def test_a_cache_that_cannot_be_written_is_refused_before_the_build(tmp_path: Path, blocked: str,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """It used to build the grid (~10 s) and then fail with a traceback writing the cache."""
    from geomagnav.atomic import OutputPathError

    (tmp_path / "file").write_text("")
    cache = tmp_path / "file" / "cache" if blocked == "under a file" else tmp_path
    if blocked != "under a file":
        (tmp_path / f"fieldgrid-{SMALL.key()}.npz").mkdir()
    monkeypatch.setattr(FieldGrid, "build", classmethod(lambda cls, spec: pytest.fail("built the grid")))
    with pytest.raises(OutputPathError, match=r"GEOMAGNAV_CACHE_DIR"):
        FieldGrid.load(SMALL, cache)


def test_cache_of_another_spec_is_not_used(tmp_path: Path) -> None:
    a = FieldGrid.load(SMALL, tmp_path)
    other = GridSpec(region=SMALL.region, spacing_km=2.0, margin_km=4.0, when=date(2020, 1, 1))
    path = next(tmp_path.iterdir())
    path.rename(tmp_path / f"fieldgrid-{other.key()}.npz")  # a file under the wrong name
    b = FieldGrid.load(other, tmp_path)
    assert not np.allclose(a.nodes[..., 0], b.nodes[..., 0], atol=1.0)  # five years of secular variation


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"spacing_km": 0.0}, "positive"), ({"spacing_km": -1.0}, "positive"), ({"spacing_km": 3.0}, "at most 2"),
     ({"when": date(2031, 1, 1)}, "outside IGRF-14"), ({"margin_km": -1.0}, "non-negative")],
)
def test_bad_grid_specs_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GridSpec(**kwargs)


# ---------------------------------------------------------------------- any region (issue 16)
#: A northern-hemisphere region far from the paper's: the western Alps, on the UTM zone of its centre.
ALPS = GridSpec(region=Region(44.0, 47.0, 5.0, 9.0), margin_km=10.0)


def test_a_northern_region_agrees_with_ppigrf_within_the_bilinear_tolerance(tmp_path: Path) -> None:
    grid = FieldGrid.load(ALPS, tmp_path)
    assert grid.region.crs == "EPSG:32632"
    rng = np.random.default_rng(7)
    lat, lon = rng.uniform(44.0, 47.0, 1500), rng.uniform(5.0, 9.0, 1500)
    reference = igrf_ned(lat, lon, 0.0, ALPS.when)
    got = grid.values(*grid.region.to_plane(lat, lon))
    assert np.max(np.abs(got - reference)) <= 0.05  # nT, the documented bilinear tolerance at 2 km
    assert np.all(reference[:, 2] > 40_000) and np.all(reference[:, 0] > 0)  # Z > 0 (down) north of the dip equator
    # The nodes themselves, from the spline through the 10 km synthesis grid, are ppigrf to 1e-4 nT.
    i, j = rng.integers(0, grid.shape[0], 300), rng.integers(0, grid.shape[1], 300)
    node_ref = igrf_ned(grid.nodes[i, j, 9], grid.nodes[i, j, 10], 0.0, ALPS.when)
    assert np.max(np.abs(grid.nodes[i, j, :3] - node_ref)) <= 1e-4
    # The gradient channels against central differences of ppigrf on the plane.
    n, e = grid.region.to_plane(lat[:200], lon[:200])
    h = 0.5

    def field(dn: float, de: float) -> np.ndarray:
        return igrf_ned(*grid.region.to_latlon(n + dn, e + de), 0.0, ALPS.when)

    central = np.stack([(field(h, 0) - field(-h, 0)) / (2 * h), (field(0, h) - field(0, -h)) / (2 * h)], axis=-1)
    assert np.max(np.abs(grid.gradients(n, e) - central)) <= 0.01  # nT/km


def test_the_cache_key_changes_with_everything_that_changes_the_grid() -> None:
    base = GridSpec(region=Region(44.0, 47.0, 5.0, 9.0))
    variants = [GridSpec(region=Region(44.0, 47.0, 5.0, 9.0, "EPSG:32631")),
                GridSpec(region=base.region, when=date(2020, 1, 1)),
                GridSpec(region=base.region, height_km=1.0), GridSpec(region=base.region, spacing_km=1.0),
                GridSpec(region=base.region, margin_km=10.0), GridSpec(region=Region(44.0, 47.0, 5.0, 9.000001))]
    keys = {base.key(), *(v.key() for v in variants)}
    assert len(keys) == 1 + len(variants)
    assert GridSpec(region=Region(44, 47, 5, 9)).key() == base.key()
