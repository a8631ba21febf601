"""How far the crust moves a target's signature: the reach no smooth model of the field has.

A navigator far from its target can only head where its model of the field places the target's signature.
The best smooth model there is, the core field itself (IGRF-14, known exactly), places it where the core
alone reads the signature (X, Y, Z of the field the task is flown on: the core and, under ``--field wmmhr``,
the crust). On the core field that place is the target; under a crust it moves, by the crust's difference
between the target and there over the core's gradient. Per task, the **signature displacement** (km) is the
distance from the target to where IGRF-14 alone reads nearest its signature in least squares over X, Y, Z:
Gauss–Newton from the target, on the region's box widened by :data:`MARGIN_DEG` (on the region's plane) so
that a place displaced out of the box is still found.

What it bounds (docs/results.md, the crust's far field): a vehicle delivered within ~50–100 km of its target
finishes the task (the end game's reach), but a far field that follows a model of the field heads for where the
model reads the signature, and where the displacement exceeds that reach, not even the exact core field leads
near. Held out, the NED default's SR falls with it from 97 % (under 25 km) to 50 % (over 200 km).

This reads the field map: it describes tasks (``geomagnav navigate`` prints it on a crust, ``reproduce --world``
splits the crust's rows by it), never a navigator's input.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from geomagnav.envs.identifiability import task_ends
from geomagnav.envs.tasks import Task
from geomagnav.field.grid import VALUES, FieldGrid, GridSpec

MARGIN_DEG = 5.0
"""The core field's box: the task region widened by this much on every side."""
ITERATIONS = 30
"""Gauss–Newton steps from the target."""
SETTLED_KM = 0.1
"""The last Gauss–Newton step under which the place counts as found. Three components over two unknowns have a
least-squares place, not an exact one, so the test is a settled step, not a vanishing residual."""
BINS_KM = (25.0, 50.0, 100.0, 200.0)
"""Edges of the displacement classes the reports split tasks by (km)."""


def core_spec(spec: GridSpec) -> GridSpec:
    """The core field's grid for :func:`signature_displacements` of tasks flown on ``spec``: IGRF-14 at the same
    date and height, on the box widened by :data:`MARGIN_DEG` on the same plane."""
    return replace(spec, field="igrf14", region=spec.region.widened(MARGIN_DEG, crs=spec.region.crs))


def signature_displacements(grid: FieldGrid, targets: np.ndarray, core: FieldGrid | None = None) -> np.ndarray:
    """Per target (``targets`` (N, 2) plane km of ``grid``), how far (km) the place where the core field alone
    reads nearest the target's signature on ``grid`` lies from it (module docstring); ``core`` the core field's
    grid (default: :func:`core_spec`'s, loaded from the cache). inf where Gauss–Newton leaves the core grid or
    does not settle: farther than this measure reaches."""
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    core = core if core is not None else FieldGrid.load(core_spec(grid.spec))
    if core.region.crs != grid.region.crs:
        raise ValueError(f"the core field's plane {core.region.crs} is not the tasks' {grid.region.crs}")
    signature = grid.values(targets[:, 0], targets[:, 1])
    place, last_step = targets.copy(), np.full(len(targets), np.inf)
    alive = np.ones(len(targets), dtype=bool)
    for _ in range(ITERATIONS):
        alive &= core.contains(place[:, 0], place[:, 1])
        k = np.flatnonzero(alive)
        if k.size == 0:
            break
        at = core.sample(place[k, 0], place[k, 1])
        gradient = at[:, 3:9].reshape(-1, 3, 2)
        # the least-squares step (N, 2) = pinv(∂(X, Y, Z)/∂(n, e)) · residual; pinv stays finite where the
        # gradient is degenerate, and such a place does not settle
        step = np.einsum("kij,kj->ki", np.linalg.pinv(gradient), signature[k] - at[:, VALUES])
        place[k] += step
        last_step[k] = np.hypot(step[:, 0], step[:, 1])
    found = alive & core.contains(place[:, 0], place[:, 1]) & (last_step < SETTLED_KM)
    return np.where(found, np.hypot(*(place - targets).T), np.inf)


def task_displacements(grid: FieldGrid, tasks: Sequence[Task]) -> np.ndarray:
    """:func:`signature_displacements` of ``tasks``' targets on ``grid`` (km, inf: not found)."""
    return signature_displacements(grid, task_ends(grid, tasks)[1])


def displacement_classes(km: np.ndarray) -> list[str]:
    """The label of each displacement's class of :data:`BINS_KM` (``under 25 km`` … ``over 200 km``, ``not found``)."""
    labels = displacement_labels()
    return [labels[-1] if not np.isfinite(d) else labels[int(np.searchsorted(BINS_KM, d, side="right"))]
            for d in np.asarray(km, dtype=float)]


def displacement_labels() -> list[str]:
    """The classes of :func:`displacement_classes`, nearest first."""
    inner = [f"{lo:g}–{hi:g} km" for lo, hi in itertools.pairwise(BINS_KM)]
    return [f"under {BINS_KM[0]:g} km", *inner, f"over {BINS_KM[-1]:g} km", "not found"]
