"""The H/Z signature set: eq. (6) on H and Z by hand, and ghosts on fields built to have them or not."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.envs import NavConfig, Task
from geomagnav.envs.identifiability import GHOST_KM, ghosts, hz_signature_distance
from geomagnav.field import FieldGrid


def test_hz_signature_distance_by_hand() -> None:
    # D = (max(|30000 − 31000|, 100), max(|−20000 + 20050|, 100)) = (1000, 100)
    d = hz_signature_distance(np.array(30010.0), np.array(-20001.0), np.array([30000.0, -20000.0]),
                              np.array([31000.0, -20050.0]), NavConfig())
    assert float(d) == pytest.approx(np.hypot(10 / 1000, 1 / 100), rel=1e-12)


def _linear_grid(grid: FieldGrid, z_per_km: tuple[float, float]) -> FieldGrid:
    """The paper's grid (its plane and lat/lon) with X = 30000 + 5 n nT, Y = 0 and Z = −20000 + z · (n, e)."""
    nodes = grid.nodes.copy()
    n = grid.n0 + grid.h * np.arange(grid.shape[0])[:, None]
    e = grid.e0 + grid.h * np.arange(grid.shape[1])[None, :]
    nodes[..., 0] = 30000.0 + 5.0 * n
    nodes[..., 1] = 0.0
    nodes[..., 2] = -20000.0 + z_per_km[0] * n + z_per_km[1] * e
    return FieldGrid(grid.spec, grid.n0, grid.e0, nodes)


TASK = Task(start=(-8.0, 13.0), target=(-10.0, 15.0))  # ~310 km apart, inside the paper's region


def test_a_field_whose_h_and_z_change_along_one_axis_has_a_ghost_across_the_region(grid: FieldGrid) -> None:
    # H and Z both change only northward: every point due east or west of the target matches them
    g = ghosts(_linear_grid(grid, (3.0, 0.0)), [TASK], NavConfig(grid=grid.spec))
    assert g.ghost[0] and g.farthest_km[0] > 300.0  # the strip reaches the region's east or west edge


def test_a_field_whose_h_and_z_change_across_each_other_has_none(grid: FieldGrid) -> None:
    # H northward, Z eastward, |ΔH| ≈ |ΔZ| ≈ 1100 nT: the tolerance 0.008 · 1100 ≈ 9 nT is ~1.8 km each way
    g = ghosts(_linear_grid(grid, (0.0, 5.0)), [TASK], NavConfig(grid=grid.spec))
    assert not g.ghost[0] and g.farthest_km[0] < 3.0 < GHOST_KM
    assert g.area_km2[0] <= 4 * grid.h ** 2  # a handful of the 2 km nodes at most


def test_identifiable_tasks_trains_only_on_tasks_without_a_ghost(grid: FieldGrid) -> None:
    """The paper's region: three in four random tasks have a ghost; with ``identifiable_tasks`` the core
    draws none of them, and without it the stream of tasks is the one it always was."""
    from geomagnav.envs import NavCore
    from geomagnav.envs.identifiability import SignatureSets

    config = NavConfig(grid=grid.spec, sensor="strapdown")
    sets = SignatureSets(grid, config)
    plain, clear = NavCore(64, config, grid), NavCore(64, config.replace(identifiable_tasks=True), grid)
    plain.reset(seed=0)
    clear.reset(seed=0)
    assert sets.ghosts(plain.start, plain.target).ghost.mean() > 0.5
    assert not sets.ghosts(clear.start, clear.target).ghost.any()
    again = NavCore(64, config, grid)
    again.reset(seed=0)
    np.testing.assert_array_equal(again.target, plain.target)
    assert "identifiable_tasks" not in config.as_dict() and clear.config.as_dict()["identifiable_tasks"]


def test_a_region_whose_every_task_has_a_ghost_is_refused_not_looped_on(grid: FieldGrid,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """A uniform field: H and Z are the target's everywhere, so no task qualifies."""
    from geomagnav.envs import NavCore
    from geomagnav.envs import core as core_module

    monkeypatch.setattr(core_module, "MAX_TASK_REFILLS", 3)
    nodes = grid.nodes.copy()
    nodes[..., :9] = [30000.0, 0.0, -20000.0, 0, 0, 0, 0, 0, 0]  # X, Y, Z and their gradient
    uniform = FieldGrid(grid.spec, grid.n0, grid.e0, nodes)
    with pytest.raises(ValueError, match="too few tasks without a ghost in 3 draws of 64"):
        NavCore(4, NavConfig(grid=grid.spec, sensor="strapdown", identifiable_tasks=True), uniform).reset(seed=0)


def test_the_xyz_set_is_the_envs_own_arrival_test_and_y_tells_what_h_and_z_cannot(grid: FieldGrid) -> None:
    """H and Z change northward only, but Y changes eastward: the H/Z set is a strip across the region, the
    X/Y/Z set (eq. (6) on all three, the arrival test) the target's neighbourhood only. A node passes the XYZ
    set exactly where eq. (6) on its three values is under ζ."""
    from geomagnav.envs.identifiability import SignatureSets, signature_distance

    field = _linear_grid(grid, (3.0, 0.0))
    n = field.n0 + field.h * np.arange(field.shape[0])[:, None]
    e = field.e0 + field.h * np.arange(field.shape[1])[None, :]
    nodes = field.nodes.copy()
    nodes[..., 1] = 4.0 * e + 0.0 * n  # Y eastward, 4 nT/km; X and Z as before (H then also changes eastward a little)
    nodes[..., 0] = np.sqrt(np.maximum((30000.0 + 5.0 * n) ** 2 - nodes[..., 1] ** 2, 0.0))  # keep H northward only
    field = FieldGrid(field.spec, field.n0, field.e0, nodes)
    config = NavConfig(grid=grid.spec)
    hz, xyz = ghosts(field, [TASK], config), ghosts(field, [TASK], config, components="xyz")
    assert hz.ghost[0] and hz.farthest_km[0] > 300.0
    assert not xyz.ghost[0] and xyz.farthest_km[0] < GHOST_KM
    sets = SignatureSets(field, config, components="xyz")
    start, target = np.column_stack(field.region.to_plane(*np.array([TASK.start, TASK.target]).T))
    at = sets.signature(np.stack([start, target]))
    passes = signature_distance(sets.values, at[1], at[0], config) < config.zeta
    np.testing.assert_array_equal(sets.between(start, target), sets.points[passes])
    with pytest.raises(ValueError, match="components must be one of hz, xyz"):
        SignatureSets(field, config, components="xy")


def _two_basin_grid(grid: FieldGrid, target: np.ndarray, decoy: np.ndarray) -> FieldGrid:
    """The paper's grid with every component the target's plus 10 nT a km of f = min(‖p − target‖, ‖p − decoy‖ +
    20 km): the signature distance falls towards the target and, nearer the decoy, towards a minimum there."""
    nodes = grid.nodes.copy()
    n = grid.n0 + grid.h * np.arange(grid.shape[0])[:, None]
    e = grid.e0 + grid.h * np.arange(grid.shape[1])[None, :]
    f = np.minimum(np.hypot(n - target[0], e - target[1]), np.hypot(n - decoy[0], e - decoy[1]) + 20.0)
    for c, base in enumerate((30000.0, 1000.0, -20000.0)):
        nodes[..., c] = base + 10.0 * f
    return FieldGrid(grid.spec, grid.n0, grid.e0, nodes)


def test_the_downhill_from_the_start_rests_at_the_target_or_at_a_decoy(grid: FieldGrid) -> None:
    from geomagnav.envs.identifiability import DescentBasins

    target, decoy = (np.column_stack(grid.region.to_plane(*np.array([p]).T))[0] for p in ((-10.0, 15.0),
                                                                                          (-8.0, 13.0)))
    basins = DescentBasins(_two_basin_grid(grid, target, decoy), NavConfig(grid=grid.spec))
    near_target = target + 0.3 * (decoy - target)  # f: 0.3 d from the target, 0.7 d + 20 km from the decoy
    end_km, path_km = basins.descend(near_target, target)
    assert end_km < 2.0 * grid.h and path_km == pytest.approx(0.3 * np.hypot(*(decoy - target)), rel=0.05)
    end_km, _ = basins.descend(decoy + np.array([30.0, 0.0]), target)
    assert end_km == pytest.approx(np.hypot(*(decoy - target)), abs=2.0 * grid.h)  # rests at the decoy
    linear = DescentBasins(_linear_grid(grid, (0.0, 5.0)), NavConfig(grid=grid.spec))
    start = np.column_stack(grid.region.to_plane(*np.array([TASK.start]).T))[0]
    assert linear.descend(start, target)[0] < 2.0 * grid.h  # a field without minima leads every start home
