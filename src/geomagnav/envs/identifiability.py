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

With the paper's NED reading a navigator senses all three components, and the same construction on X, Y
and Z (``components="xyz"``: eq. (6) itself, the env's own arrival test) gives the task's **XYZ signature set**:
where it reaches farther than :data:`GHOST_KM`, the env itself would call a place far from the target arrived
(a false success), and no map-free NED navigator can tell it from the target by the field
(``analysis/identifiability.py --sensor ned`` counts them).

Uniqueness is not enough for a vehicle that only senses its field where it is. Along which paths can it tell
that it gets closer? The signature distance of eq. (6) against the target's, followed downhill from the start
(:class:`DescentBasins`: steepest descent over the grid's nodes), either ends at the target or in a local minimum
elsewhere. Where it ends elsewhere (a **deceptive** task) the field itself leads every navigator that follows it
away, privileged gradient-followers included, and only a search that leaves the field's downhill finds the target.

Whether a model of the field can lead a vehicle near its target from afar, :mod:`geomagnav.envs.displacement`
measures: how far the crust moves the target's signature from where the core field alone reads it.

This reads the field map: it describes tasks (``geomagnav navigate --sensor strapdown`` reports it,
``analysis/identifiability.py`` measures it over task sets, ``NavConfig.identifiable_tasks``
trains on the tasks without a ghost), never a navigator's input.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from geomagnav.envs.config import NavConfig
from geomagnav.envs.sensor import get_sensor
from geomagnav.envs.tasks import Task
from geomagnav.field.grid import GRADIENT, LATLON, VALUES, FieldGrid

#: A point of the signature set this far from the target (km) is a ghost: beyond the success test's
#: own reach (max(10 km, 5 %) of a 100–500 km task, docs/environment.md) and the grid's 2 km.
GHOST_KM = 25.0


def hz_signature_distance(h: np.ndarray, z: np.ndarray, target: np.ndarray, start: np.ndarray,
                          config: NavConfig) -> np.ndarray:
    """Eq. (6) on H and Z only: ‖((H_t − H) / D_H, (Z_t − Z) / D_Z)‖ for fields ``h``, ``z`` (any shape,
    nT) against ``target`` = (H_t, Z_t) with D_i = max(|target_i − start_i|, floor) (nT)."""
    return signature_distance(np.stack([np.asarray(h, float), np.asarray(z, float)], axis=-1), target, start, config)


COMPONENTS = ("hz", "xyz")
"""What a signature set compares: H and Z (a strapdown magnetometer's invariants) or X, Y, Z (the NED reading)."""


def components_of(sensor: str) -> str:
    """The signature a navigator with ``sensor`` can compare (one of :data:`COMPONENTS`): H and Z from a
    body-frame reading, X, Y and Z from a reading resolved into NED."""
    return "hz" if get_sensor(sensor).body_frame else "xyz"


def compared(x: np.ndarray, y: np.ndarray, z: np.ndarray, components: str) -> np.ndarray:
    """The components a signature compares (one of :data:`COMPONENTS`), stacked on a last axis: (H, Z) or
    (X, Y, Z) nT from X, Y, Z of any one shape; ValueError for another ``components``."""
    if components not in COMPONENTS:
        raise ValueError(f"components must be one of {', '.join(COMPONENTS)}, got {components!r}")
    return np.stack([np.hypot(x, y), z] if components == "hz" else [x, y, z], axis=-1)


def task_ends(grid: FieldGrid, tasks: Sequence[Task]) -> tuple[np.ndarray, np.ndarray]:
    """The starts and targets (K, 2) plane km of ``tasks`` on ``grid``'s plane."""
    starts, targets = (np.column_stack(grid.region.to_plane(*np.array([getattr(t, e) for t in tasks]).T))
                       for e in ("start", "target"))
    return starts, targets


def signature_distance(values: np.ndarray, target: np.ndarray, start: np.ndarray, config: NavConfig) -> np.ndarray:
    """Eq. (6) over the last axis: ‖(B_t − B) / D‖ for fields ``values`` (…, C) nT against ``target`` (C,) nT, with
    D_i = max(|target_i − start_i|, floor) (nT)."""
    target = np.asarray(target, float)
    d = np.maximum(np.abs(target - np.asarray(start, float)), config.denominator_floor_nT)
    return np.sqrt((((target - values) / d) ** 2).sum(axis=-1))


@dataclass(frozen=True)
class Ghosts:
    """The signature set of each task of a list: the farthest point of it from the target (km; 0
    when only the target's own neighbourhood passes) and its area (km²)."""

    farthest_km: np.ndarray
    area_km2: np.ndarray

    @property
    def ghost(self) -> np.ndarray:
        """Tasks whose signature set reaches farther than :data:`GHOST_KM`."""
        return self.farthest_km > GHOST_KM


class SignatureSets:
    """The field on ``grid``'s nodes inside its region — H and Z, or X, Y and Z (``components``, one of
    :data:`COMPONENTS`) — ready to give any task's signature set.

    The nodes are a 2 km sample of a set that can be a strip thinner than that (a fraction of a km across
    its strong direction for a short task), so the set they give is a lower bound of the true one. With
    ``upper`` a node counts when each of its components could reach the target's within its cell (its value
    off by at most its gradient times the cell's half-diagonal): an upper bound, since they may be met
    at different points of the cell."""

    def __init__(self, grid: FieldGrid, config: NavConfig, upper: bool = False, components: str = "hz") -> None:
        nodes = grid.nodes
        inside = grid.region.contains(nodes[..., LATLON.start], nodes[..., LATLON.start + 1])
        rows, cols = np.nonzero(inside)
        x, y, z = (nodes[rows, cols, c] for c in range(VALUES.start, VALUES.stop))
        self.values = compared(x, y, z, components)  # (K, C) nT
        self.grid, self.config, self.components = grid, config, components
        self.points = np.column_stack([grid.n0 + grid.h * rows, grid.e0 + grid.h * cols])  # (K, 2) plane km
        self.slack = np.zeros_like(self.values)
        if upper:
            h = np.hypot(x, y)
            gx, gy, gz = (nodes[rows, cols, c:c + 2] for c in range(GRADIENT.start, GRADIENT.stop, 2))
            reach = grid.h / np.sqrt(2.0)
            per_km = ([(x[:, None] * gx + y[:, None] * gy) / h[:, None], gz] if components == "hz" else [gx, gy, gz])
            self.slack = np.column_stack([np.hypot(*g.T) for g in per_km]) * reach

    def signature(self, points: np.ndarray) -> np.ndarray:
        """The compared components (N, C) nT at plane points (N, 2) km."""
        v = self.grid.values(points[:, 0], points[:, 1])
        return compared(v[:, 0], v[:, 1], v[:, 2], self.components)

    def between(self, start: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The nodes (M, 2) plane km of the signature set of the task from ``start`` to ``target`` (plane km)."""
        at_start, at_target = self.signature(np.stack([start, target]))
        nearest = self.values + np.clip(at_target - self.values, -self.slack, self.slack)  # the nearest reachable
        passes = signature_distance(nearest, at_target, at_start, self.config) < self.config.zeta
        return self.points[passes]

    def of(self, task: Task) -> np.ndarray:
        """The nodes (M, 2) plane km of ``task``'s signature set."""
        starts, targets = task_ends(self.grid, [task])
        return self.between(starts[0], targets[0])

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


def ghosts(grid: FieldGrid, tasks: Sequence[Task], config: NavConfig, upper: bool = False,
           components: str = "hz") -> Ghosts:
    """The signature sets of ``tasks`` on ``grid`` (see the module docstring; ``upper``, ``components``:
    :class:`SignatureSets`)."""
    return SignatureSets(grid, config, upper, components).ghosts(*task_ends(grid, tasks))


@dataclass(frozen=True)
class Descents:
    """Where the signature distance, followed downhill from each task's start, comes to rest: how far (km)
    from the target, and the length (km) of the path."""

    end_km: np.ndarray
    path_km: np.ndarray

    @property
    def deceptive(self) -> np.ndarray:
        """Tasks whose downhill comes to rest farther than :data:`GHOST_KM` from the target."""
        return self.end_km > GHOST_KM


class DescentBasins:
    """The field on ``grid``'s nodes (H and Z, or X, Y and Z: ``components``), ready to follow any task's
    signature distance (eq. (6), :func:`signature_distance`) downhill from its start: node by node to the lowest
    of the 8 neighbours inside the region, until none is lower. A local minimum narrower than the 2 km nodes is
    not seen, so a path may end a little farther on than a vehicle would stop; a ridge narrower than them is
    crossed likewise."""

    def __init__(self, grid: FieldGrid, config: NavConfig, components: str = "xyz") -> None:
        nodes = grid.nodes
        x, y, z = (nodes[..., c] for c in range(VALUES.start, VALUES.stop))
        self.values = compared(x, y, z, components)  # (R, C, k) nT
        self.inside = grid.region.contains(nodes[..., LATLON.start], nodes[..., LATLON.start + 1])
        self.grid, self.config, self.components = grid, config, components

    def _node(self, point: np.ndarray) -> tuple[int, int]:
        """The node nearest a plane point (km), clipped to the grid."""
        g = self.grid
        r = int(np.clip(np.rint((point[0] - g.n0) / g.h), 0, self.inside.shape[0] - 1))
        c = int(np.clip(np.rint((point[1] - g.e0) / g.h), 0, self.inside.shape[1] - 1))
        return r, c

    def descend(self, start: np.ndarray, target: np.ndarray) -> tuple[float, float]:
        """(distance km from ``target`` where the downhill from ``start`` comes to rest, path length km), plane km."""
        g = self.grid
        r, c = self._node(start)
        at_start, at_target = self.values[r, c], self.values[self._node(target)]
        m = np.where(self.inside, signature_distance(self.values, at_target, at_start, self.config), np.inf)
        path = _descend_kernel(m, r, c)
        end = np.array([g.n0 + g.h * path[0], g.e0 + g.h * path[1]])
        return float(np.hypot(*(end - target))), float(path[2] * g.h)

    def descents(self, starts: np.ndarray, targets: np.ndarray) -> Descents:
        """The downhill of the tasks from ``starts`` to ``targets`` (K, 2) plane km."""
        out = np.array([self.descend(s, t) for s, t in zip(starts, targets, strict=True)]).reshape(-1, 2)
        return Descents(out[:, 0], out[:, 1])


@numba.njit(cache=True)
def _descend_kernel(m, r, c):  # pragma: no cover - compiled
    """Steepest descent over ``m`` (R, C) from node (r, c): (row, col, path length in node spacings) where no
    neighbour is lower. Compiled: a path is hundreds of steps of a 3 × 3 comparison, ~10 µs each in NumPy."""
    rows, cols = m.shape
    length = 0.0
    while True:
        best, br, bc = m[r, c], r, c
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and m[rr, cc] < best:
                    best, br, bc = m[rr, cc], rr, cc
        if br == r and bc == c:
            return np.array([float(r), float(c), length])
        length += np.sqrt(float((br - r) ** 2 + (bc - c) ** 2))
        r, c = br, bc


def descents(grid: FieldGrid, tasks: Sequence[Task], config: NavConfig, components: str = "xyz") -> Descents:
    """The downhill of ``tasks``' signature distance on ``grid`` (:class:`DescentBasins`)."""
    return DescentBasins(grid, config, components).descents(*task_ends(grid, tasks))
