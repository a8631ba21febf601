"""Vehicles of several regions stepped by one core: each on its own region's grid and plane."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.envs import NavConfig, NavCore
from geomagnav.field import FieldGrid, GridSpec, Region

# Two small regions far apart (both hemispheres), so that their grids build in a few seconds.
SMALL = (Region(-14.0, -12.0, 12.0, 14.0), Region(44.0, 46.0, 6.0, 8.0, crs="EPSG:32632"))


@pytest.fixture(scope="module")
def world() -> tuple[NavConfig, list[FieldGrid]]:
    config = NavConfig(regions=SMALL, task_km=(20.0, 80.0), max_steps=30)
    return config, [FieldGrid.load(spec) for spec in config.grid_specs()]


def test_each_vehicle_flies_on_its_own_regions_grid(world: tuple[NavConfig, list[FieldGrid]]) -> None:
    config, grids = world
    core = NavCore(64, config, grids)
    obs = core.reset(seed=3)
    regions = core.region_index.astype(int)
    assert set(regions) == {0, 1}  # both regions drawn
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, *_ = core.step(rng.uniform(-1, 1, (64, 2)))
        alive = core.region_index == regions  # (a restarted vehicle may have drawn another region)
        for r, grid in enumerate(grids):
            rows = alive & (regions == r)
            np.testing.assert_allclose(obs[rows, :3], grid.values(core.pos[rows, 0], core.pos[rows, 1]), atol=1e-2)
            np.testing.assert_allclose(core.true_gradients()[rows],
                                       grid.gradients(core.pos[rows, 0], core.pos[rows, 1]))
    # the field's sign tells the hemispheres apart: Z < 0 south of the magnetic equator, > 0 in the Alps
    now = core.region_index.astype(int)  # restarted vehicles may have drawn the other region
    assert np.all(obs[now == 0, 2] < 0) and np.all(obs[now == 1, 2] > 0)


def test_one_region_of_a_list_is_the_single_region_core(world: tuple[NavConfig, list[FieldGrid]]) -> None:
    _, grids = world
    single = NavConfig(grid=GridSpec(region=SMALL[1]), task_km=(20.0, 80.0), max_steps=30)
    listed = single.replace(regions=(SMALL[1],))
    a, b = NavCore(8, single, grids[1]), NavCore(8, listed, [grids[1]])
    np.testing.assert_array_equal(a.reset(seed=5), b.reset(seed=5))
    actions = np.random.default_rng(1).uniform(-1, 1, (40, 8, 2))
    for act in actions:
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])


def test_checkpoint_round_trip_keeps_every_regions_task_pool(world: tuple[NavConfig, list[FieldGrid]]) -> None:
    config, grids = world
    a = NavCore(16, config, grids)
    a.reset(seed=9)
    actions = np.random.default_rng(2).uniform(-1, 1, (60, 16, 2))
    for act in actions[:20]:
        a.step(act)
    b = NavCore(16, config, grids)
    b.set_state(a.get_state())
    for act in actions[20:]:
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    np.testing.assert_array_equal(a.region_index, b.region_index)


def test_grids_must_match_the_regions(world: tuple[NavConfig, list[FieldGrid]]) -> None:
    config, grids = world
    with pytest.raises(ValueError, match=r"do not match config\.regions"):
        NavCore(2, config, grids[::-1])
