"""Flat where the readings' rounding moves the inputs: the rounding scale of a policy's inputs, and the penalty
DAgger fits a student with (``geomagnav train --flatness W``).

A float32 unit of a reading (a relative 1e-7) moves some inputs a thousand times more than others: a window
fit's target estimate hundreds of km along a nearly degenerate gradient, its distance and error ellipse
(docs/reproducibility.md). A student fitted to the teacher's labels alone may lean on those inputs as steeply
as on any other, and its action then follows the readings' last bit. The penalty adds to the fit's mean squared
error ``W`` times the mean squared change of the student's action when every input moves by its own rounding
scale (:func:`rounding_scale`) with a random sign: the change a float32 unit of the readings would make,
squared. It is taken as a finite difference at :data:`STEP` times that scale, divided back, so that float32
arithmetic resolves it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from geomagnav.experiments.sensitivity import Flight, default_flight, perturbed
from geomagnav.inputs.kinds import InputKind

STEP = 100.0
"""The finite difference, in rounding scales: the action change it makes is ~1e-2, far above float32's."""
SCALE_PERCENTILE = 90.0
FLIGHTS = (("none", 0), ("none", 1), ("100", 0), ("100", 1))
"""The sensitivity flights (noise, seed) the scale is measured on: ``python -m geomagnav.experiments.sensitivity``'s."""


def kind_inputs(kind: InputKind, obs: np.ndarray, flight: Flight) -> np.ndarray:
    """The inputs (T, N, D) ``kind`` computes from the readings ``obs`` (T, N, 6) along ``flight``'s moves."""
    memory, xs = kind.start(obs.shape[1]), []
    for t in range(len(obs)):
        heading = obs[t][:, 6] if kind.reads_heading else None
        xs.append(kind.step(memory, obs[t], memory.previous_action, flight.starts[t], heading=heading).copy())
        memory.previous_action = np.asarray(flight.actions[t], dtype=np.float64).copy()
    return np.stack(xs)


def rounding_scale(kind: InputKind, sensor: str) -> np.ndarray:
    """Per input (D,), in its own units: the 90th percentile of how far it moves when every reading of the
    sensitivity flights (:data:`FLIGHTS`, the paper's region) moves by a relative 1e-7."""
    moves = []
    for noise, seed in FLIGHTS:
        flight = default_flight(sensor, None, noise, seed)
        clean, moved = kind_inputs(kind, flight.obs, flight), kind_inputs(kind, perturbed(flight.obs), flight)
        moves.append(np.abs(moved - clean)[flight.flying])
    return np.percentile(np.concatenate(moves), SCALE_PERCENTILE, axis=0)


def penalty(mean: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, mask: torch.Tensor, scale: torch.Tensor,
            generator: torch.Generator) -> torch.Tensor:
    """The mean over the unmasked steps of ‖mean(x + s·ξ) − mean(x)‖², ξ random signs, s the rounding scale in
    ``x``'s (normalized) units, from a finite difference at :data:`STEP`. ``x`` (T, B, D), ``mask`` (T, B)."""
    signs = torch.randint(0, 2, x.shape, generator=generator).to(x.dtype) * 2.0 - 1.0
    change = (mean(x + STEP * scale * signs) - mean(x)) / STEP
    return (change.square().sum(-1) * mask).sum() / mask.sum()
