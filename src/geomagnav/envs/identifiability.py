"""The ghosts of a task's H/Z signature: where a strapdown navigator cannot tell its target by the field.

A strapdown magnetometer gives a map-free navigator two rotation-invariant numbers, H and Z; the
declination D, the third, it cannot sense without a heading reference (its dead-reckoned frame is
off from geographic by the declination difference between start and target, which moves with the
very position it is looking for). The env's arrival test reads X, Y and Z. Every point of the region
whose H and Z pass that test's own tolerance against the target's — eq. (6) on H and Z alone, the
same ζ and denominators (:class:`~geomagnav.envs.NavConfig`) — is a point where an H/Z navigator's
every reading says it has arrived: the task's **H/Z signature set**. Where that set reaches farther
than :data:`GHOST_KM` from the target, the task has a **ghost**: a place no map-free H/Z navigator can
tell from its target by the field, which it can only leave when the episode goes on without
success, not knowing where to look. On the grid's nodes (a lower bound of the set; :class:`SignatureSets`),
the region's box only (the navigable area).

This reads the field map: it describes tasks (``geomagnav navigate --sensor strapdown`` reports it,
``analysis/identifiability.py`` measures it over task sets, ``NavConfig.identifiable_tasks``
trains on the tasks without a ghost), never a navigator's input.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from geomagnav.envs.config import NavConfig
from geomagnav.envs.tasks import Task
from geomagnav.field.grid import GRADIENT, LATLON, VALUES, FieldGrid

#: A point of the signature set this far from the target (km) is a ghost: beyond the success test's
#: own reach (max(10 km, 5 %) of a 100–500 km task, docs/environment.md) and the grid's 2 km.
GHOST_KM = 25.0


def hz_signature_distance(h: np.ndarray, z: np.ndarray, target: np.ndarray, start: np.ndarray,
                          config: NavConfig) -> np.ndarray:
    """Eq. (6) on H and Z only: ‖((H_t − H) / D_H, (Z_t − Z) / D_Z)‖ for fields ``h``, ``z`` (any shape,
    nT) against ``target`` = (H_t, Z_t) with D_i = max(|target_i − start_i|, floor) (nT)."""
    d = np.maximum(np.abs(np.asarray(target, float) - np.asarray(start, float)), config.denominator_floor_nT)
    return np.hypot((target[0] - h) / d[0], (target[1] - z) / d[1])


@dataclass(frozen=True)
class Ghosts:
    """The H/Z signature set of each task of a list: the farthest point of it from the target (km; 0
    when only the target's own neighbourhood passes) and its area (km²)."""

    farthest_km: np.ndarray
    area_km2: np.ndarray

    @property
    def ghost(self) -> np.ndarray:
        """Tasks whose signature set reaches farther than :data:`GHOST_KM`."""
        return self.farthest_km > GHOST_KM


class SignatureSets:
    """H and Z on ``grid``'s nodes inside its region, ready to give any task's signature set.

    The nodes are a 2 km sample of a set that can be a strip thinner than that (a fraction of a km across
    its strong direction for a short task), so the set they give is a lower bound of the true one. With
    ``upper`` a node counts when each of its H and Z could reach the target's within its cell (its value
    off by at most its gradient times the cell's half-diagonal): an upper bound, since the two may be met
    at different points of the cell."""

    def __init__(self, grid: FieldGrid, config: NavConfig, upper: bool = False) -> None:
        nodes = grid.nodes
        inside = grid.region.contains(nodes[..., LATLON.start], nodes[..., LATLON.start + 1])
        rows, cols = np.nonzero(inside)
        x, y, z = (nodes[rows, cols, c] for c in range(VALUES.start, VALUES.stop))
        self.grid, self.config = grid, config
        self.points = np.column_stack([grid.n0 + grid.h * rows, grid.e0 + grid.h * cols])  # (K, 2) plane km
        self.h, self.z = np.hypot(x, y), z
        self.slack_h = self.slack_z = np.zeros(len(rows))
        if upper:
            gx, gy, gz = (nodes[rows, cols, c:c + 2] for c in range(GRADIENT.start, GRADIENT.stop, 2))
            reach = grid.h / np.sqrt(2.0)
            self.slack_h = np.hypot(*((x[:, None] * gx + y[:, None] * gy) / self.h[:, None]).T) * reach
            self.slack_z = np.hypot(*gz.T) * reach

    def hz(self, points: np.ndarray) -> np.ndarray:
        """(H, Z) nT at plane points (N, 2) km."""
        v = self.grid.values(points[:, 0], points[:, 1])
        return np.column_stack([np.hypot(v[:, 0], v[:, 1]), v[:, 2]])

    def between(self, start: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The nodes (M, 2) plane km of the signature set of the task from ``start`` to ``target`` (plane km)."""
        hz_start, hz_target = self.hz(np.stack([start, target]))
        h = self.h + np.clip(hz_target[0] - self.h, -self.slack_h, self.slack_h)  # the nearest reachable
        z = self.z + np.clip(hz_target[1] - self.z, -self.slack_z, self.slack_z)
        passes = hz_signature_distance(h, z, hz_target, hz_start, self.config) < self.config.zeta
        return self.points[passes]

    def of(self, task: Task) -> np.ndarray:
        """The nodes (M, 2) plane km of ``task``'s H/Z signature set."""
        start, target = np.column_stack(self.grid.region.to_plane(*np.array([task.start, task.target]).T))
        return self.between(start, target)

    def ghosts(self, starts: np.ndarray, targets: np.ndarray) -> Ghosts:
        """The signature sets of the tasks from ``starts`` to ``targets`` (K, 2) plane km."""
        farthest, area = np.zeros(len(starts)), np.zeros(len(starts))
        for i in range(len(starts)):
            points = self.between(starts[i], targets[i])
            farthest[i] = farthest_km(points, targets[i])
            area[i] = len(points) * self.grid.h ** 2
        return Ghosts(farthest, area)


def farthest_km(points: np.ndarray, target: np.ndarray) -> float:
    """How far (km) the signature set ``points`` (M, 2) plane km reaches from ``target``; 0 for none."""
    return float(np.hypot(*(points - target).T).max()) if len(points) else 0.0


def ghosts(grid: FieldGrid, tasks: Sequence[Task], config: NavConfig, upper: bool = False) -> Ghosts:
    """The signature sets of ``tasks`` on ``grid`` (see the module docstring; ``upper``: :class:`SignatureSets`)."""
    ends = [np.column_stack(grid.region.to_plane(*np.array([getattr(t, e) for t in tasks]).T))
            for e in ("start", "target")]
    return SignatureSets(grid, config, upper).ghosts(*ends)
