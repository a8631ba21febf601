"""``map-oracle``: with the field map, the nearest place the success test calls arrived, on real fields."""

from __future__ import annotations

import numpy as np

from geomagnav.agents.classical.map_oracle import MapOracle
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.identifiability import signature_distance
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.experiments.metrics import is_false_success
from geomagnav.field import FieldGrid


def test_it_flies_nearly_straight_to_every_target_of_the_papers_region_whatever_the_noise(grid: FieldGrid) -> None:
    """The core field here has no XYZ ghost: the nearest arrived place is the target's own strip, so every
    episode ends in a declared success along a near-straight path; at 100 nT too, as it reads the map, not the
    sensor. The strip reaches farther than the metric's false-success distance on a few tasks (measured: 1 of
    40 here), where the success test itself is loose along the field's weak direction."""
    tasks = random_tasks(grid, 40, seed=5)
    for noise in ("none", "100"):
        run = run_tasks(MapOracle(), tasks, NavConfig(noise=parse_noise(noise)), grid, seed=5, progress=False)
        assert all(ep.success for ep in run.episodes)
        false = [is_false_success(ep.success, ep.final_error_km, ep.straight_km) for ep in run.episodes]
        assert sum(false) <= 2
        assert np.median([ep.path_km / ep.straight_km for ep in run.episodes]) < 1.02


def test_every_place_it_heads_for_passes_the_envs_success_test_and_the_nearest_is_the_targets(grid: FieldGrid) -> None:
    tasks = random_tasks(grid, 8, seed=2)
    config = NavConfig()
    core = NavCore(8, config, grid, autoreset=False)
    plane = grid.region.to_plane
    obs = core.reset(seed=2, starts=np.column_stack(plane(*np.array([t.start for t in tasks]).T)),
                     targets=np.column_stack(plane(*np.array([t.target for t in tasks]).T)))
    oracle = MapOracle()
    oracle.bind(core)
    for k in range(8):
        places = oracle.places(k, obs[k, 3:6])
        at_start = grid.values(core.start[k, None, 0], core.start[k, None, 1])[0]
        assert len(places) > 0
        assert (signature_distance(grid.values(places[:, 0], places[:, 1]), obs[k, 3:6], at_start, config)
                < config.zeta).all()
        d = np.hypot(*(places - core.start[k]).T)
        assert (np.diff(d) >= 0).all()  # nearest to the start first
        # the target's own neighbourhood: within the grid's spacing of the strip through it
        assert np.hypot(*(places - core.target[k]).T).min() < 2 * grid.h
