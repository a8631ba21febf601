"""``map-oracle``: knows the field map and where it is, not where the target is (privileged; a reference).

It bounds what a map-free navigator can reach by the field alone. Given the target's signature
(X_t, Y_t, Z_t, observations 3–5) and the map of the field the env flies (its grid, the crust included
under ``--field wmmhr``), it finds every place of the region that the env's own success test would call
arrived — eq. (6) on X, Y and Z against the signature, with the env's ζ and denominators: each node whose
2 km cell could reach the signature (the task's cell-wise XYZ signature set,
:class:`geomagnav.envs.identifiability.SignatureSets`), moved by Gauss–Newton on the map to the point where
its field meets the signature, and kept if that point passes the test itself. It flies straight, from its
true position and heading, to the nearest of them, and after :data:`PASSES` steps near one that did not end
the episode (the test reads the field along a step as linear between its ends) to the next nearest from
where it is.

Where the nearest such place is the target's own neighbourhood it reaches the target along a nearly
straight path; where it is a ghost (a place that reads like the target, farther from it than the metrics'
false-success distance) it declares a false success there, as would any navigator that trusts the field.
So its success rate less its false successes is the share of tasks whose target the field makes reachable
first, and a task it flies but a map-free navigator fails is the navigator's failure, not the field's. It
reads the map, its position and its heading — never the target's position.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from geomagnav.agents.base import OracleNavigator, as_batch, heading_to_action
from geomagnav.envs.guidance import wrap_angles
from geomagnav.envs.identifiability import SignatureSets, signature_distance
from geomagnav.field.grid import FieldGrid

REFINE_ITERATIONS = 6
"""Gauss–Newton steps that move each node of the set to the point of its cell where the map's field meets the
signature (a node stands for its 2 km cell; the set may be far thinner than that)."""
NEAR_KM = 8.0
"""Within this distance (km) of a place the steps shorten to 3 km, as ``straight-oracle``'s do."""
PASSES = 4
"""Steps within :data:`NEAR_KM` of a place after which, the episode still going on, it goes on to the next."""


@dataclass
class MapOracleState:
    """Each vehicle's places still to visit ((M, 2) plane km, the next first) and its steps near the next."""

    goals: list[np.ndarray] = field(default_factory=list)
    near_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


class MapOracle(OracleNavigator):
    """``map-oracle``: flies to the nearest place the field map says is arrived (see the module docstring)."""

    name = "map-oracle"

    def __init__(self) -> None:
        super().__init__()
        self._sets: dict[int, SignatureSets] = {}

    def _signature_sets(self, grid: FieldGrid) -> SignatureSets:
        key = id(grid)
        if key not in self._sets:
            self._sets[key] = SignatureSets(grid, self.bound_core().config, upper=True, components="xyz")
        return self._sets[key]

    def places(self, vehicle: int, signature: np.ndarray) -> np.ndarray:
        """The points (M, 2) plane km where the map's field passes the env's success test for the target
        ``signature`` (3,) nT of ``vehicle``'s task, one per node of its cell-wise signature set, nearest to
        the vehicle's start first."""
        core = self.bound_core()
        grid = core.grids[int(core.region_index[vehicle])]
        sets = self._signature_sets(grid)
        start = core.start[vehicle]
        at_start = grid.values(start[None, 0], start[None, 1])[0]
        nearest = sets.values + np.clip(signature - sets.values, -sets.slack, sets.slack)
        passes = signature_distance(nearest, signature, at_start, sets.config) < sets.config.zeta
        points = _refined(grid, sets.points[passes], signature, at_start, core.config.denominator_floor_nT)
        points = points[grid.contains(points[:, 0], points[:, 1])]
        points = points[grid.region.contains(*grid.region.to_latlon(points[:, 0], points[:, 1]))]
        arrived = signature_distance(grid.values(points[:, 0], points[:, 1]), signature, at_start, sets.config)
        points = points[arrived < sets.config.zeta]
        return points[np.argsort(np.hypot(*(points - start).T), kind="stable")]

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, MapOracleState]:
        obs, starts = as_batch(observation, episode_start)
        core = self.bound_core()
        n = len(obs)
        if not isinstance(state, MapOracleState) or len(state.goals) != n:
            state, starts = MapOracleState([np.zeros((0, 2))] * n, np.zeros(n, dtype=int)), np.ones(n, dtype=bool)
        for k in np.flatnonzero(starts):
            state.goals[k], state.near_steps[k] = self.places(k, obs[k, 3:6]), 0
        goal = np.empty((n, 2))
        for k in range(n):
            goals = state.goals[k]
            if len(goals) > 1 and state.near_steps[k] >= PASSES:  # passed it without arriving: the next nearest
                rest = goals[1:]
                state.goals[k] = goals = rest[np.argsort(np.hypot(*(rest - core.pos[k]).T), kind="stable")]
                state.near_steps[k] = 0
            # no place on the grid (a signature the region does not hold): circle where it is
            goal[k] = goals[0] if len(goals) else core.pos[k]
        d = goal - core.pos
        near = np.hypot(d[:, 0], d[:, 1]) < NEAR_KM
        state.near_steps += near
        turn = wrap_angles(np.arctan2(d[:, 1], d[:, 0]) - core.heading)
        return heading_to_action(turn, np.where(near, 3.0, 4.0)), state


def _refined(grid: FieldGrid, points: np.ndarray, signature: np.ndarray, at_start: np.ndarray,
             floor_nt: float) -> np.ndarray:
    """``points`` (M, 2) plane km moved by Gauss–Newton on eq. (6)'s weighted residual toward where the map's
    field meets ``signature`` (nT), each step at most a cell's half-diagonal, :data:`REFINE_ITERATIONS` times."""
    w = 1.0 / np.maximum(np.abs(signature - at_start), floor_nt)
    reach = grid.h / np.sqrt(2.0)
    p = points.astype(np.float64).copy()
    for _ in range(REFINE_ITERATIONS):
        inside = grid.contains(p[:, 0], p[:, 1])
        if not inside.any():
            break
        q = p[inside]
        r = (signature - grid.values(q[:, 0], q[:, 1])) * w  # (K, 3)
        g = grid.gradients(q[:, 0], q[:, 1]) * w[None, :, None]  # (K, 3, 2)
        gtg = np.einsum("kci,kcj->kij", g, g) + 1e-9 * np.eye(2)  # a guard for a vanishing gradient
        step = np.linalg.solve(gtg, np.einsum("kci,kc->ki", g, r)[..., None])[..., 0]
        length = np.hypot(step[:, 0], step[:, 1])
        p[inside] = q + step * np.minimum(1.0, reach / np.maximum(length, 1e-12))[:, None]
    return p
