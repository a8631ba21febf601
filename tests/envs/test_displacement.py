"""The crust's signature displacement (geomagnav.envs.displacement) against hand-computed places."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.envs.displacement import (
    core_spec,
    displacement_classes,
    displacement_labels,
    signature_displacements,
    task_displacements,
)
from geomagnav.envs.tasks import random_tasks
from geomagnav.field import FieldGrid, GridSpec, Region
from geomagnav.field.world import world_regions

TARGETS = np.column_stack(Region().to_plane(np.array([-8.84, -12.5, -6.0]), np.array([13.23, 18.0, 11.5])))
"""Plane points (km) of the paper's region: Luanda and two more."""


@pytest.fixture(scope="module")
def core() -> FieldGrid:
    return FieldGrid.load(core_spec(GridSpec()))


def _offset(core: FieldGrid, offset_nt: np.ndarray) -> FieldGrid:
    """The core field with a uniform crust: every reading ``offset_nt`` (X, Y, Z) higher, the gradients the same."""
    nodes = core.nodes.copy()
    nodes[..., :3] += offset_nt
    return FieldGrid(core.spec, core.n0, core.e0, nodes)


def test_the_core_grid_is_igrf_on_the_widened_box_on_the_tasks_plane() -> None:
    spec = core_spec(GridSpec(field="wmmhr"))
    assert spec.field == "igrf14" and spec.region.crs == Region().crs
    assert (spec.region.lat_min, spec.region.lon_max) == (-20.0, 25.0)


def test_on_the_core_field_a_signature_sits_on_its_target(core: FieldGrid) -> None:
    """Two grids of one field on different boxes agree to their splines' error, far under the 10 m allowed."""
    grid = FieldGrid.load(GridSpec())
    assert np.all(signature_displacements(grid, TARGETS, core) < 0.01)


def test_a_uniform_crust_moves_the_signature_to_where_the_core_field_makes_up_for_it(core: FieldGrid) -> None:
    """A crust that adds c = ∇core(t) d everywhere (d a plane step, km): the core alone reads the target's
    signature where core(p) = core(t) + c, which is p = t + d to first order. The second order (~0.07 nT over
    these 6 km) over the weak eastward gradient (~0.6 nT/km here) moves p ~0.1 km: a 3 % tolerance."""
    step = np.array([5.0, -3.0])
    for target in TARGETS:
        crust = _offset(core, core.gradient(*target) @ step)
        moved = signature_displacements(crust, target[None], core)
        assert moved[0] == pytest.approx(np.hypot(*step), rel=0.03)


def test_a_signature_the_core_field_never_reads_nearby_is_not_found(core: FieldGrid) -> None:
    """A crust of 20,000 nT moves the place thousands of km, out of the core field's box: inf, not a distance."""
    assert np.all(np.isinf(signature_displacements(_offset(core, np.array([20000.0, 0.0, 0.0])), TARGETS, core)))


def test_a_core_grid_on_another_plane_is_refused(core: FieldGrid) -> None:
    other = FieldGrid.load(GridSpec(region=Region(-15.0, -5.0, 10.0, 20.0, crs="EPSG:32733")))
    with pytest.raises(ValueError, match="plane"):
        signature_displacements(other, TARGETS, core)


def test_yukons_crust_moves_its_signatures_tens_of_km() -> None:
    yukon = dict(world_regions("held_out"))["Yukon"]
    tasks = random_tasks(FieldGrid.load(GridSpec(region=yukon)), 5, seed=0)
    moved = task_displacements(FieldGrid.load(GridSpec(region=yukon, field="wmmhr")), tasks)
    assert np.all(moved > 0.1) and np.max(moved) > 20.0


def test_displacements_fall_in_their_classes_edges_upward() -> None:
    labels = displacement_labels()
    assert labels == ["under 25 km", "25–50 km", "50–100 km", "100–200 km", "over 200 km", "not found"]
    km = np.array([0.0, 24.9, 25.0, 99.0, 100.0, 250.0, np.inf])
    assert displacement_classes(km) == [labels[0], labels[0], labels[1], labels[2], labels[3], labels[4], labels[5]]
