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

That scale is one number per input, the 90th percentile over whole flights: at most steps rounding moves an
input far less (a target estimate's far end moves with the distance left, an ellipse with the fit's
degeneracy), so the penalty also flattens slopes rounding never reaches there, the end game's among them.
``flatness_along = "rounding"`` (``geomagnav train --flatness-along rounding``) takes instead each step's own move: the
round's inputs are computed a second time from readings multiplied by 1 ± 1e-7 (:func:`rounding_twin`, the
sensitivity test's perturbation, drawn afresh every step), and the penalty is the squared action change
along that move (:func:`penalty_along`): what the sensitivity test measures, where and in the direction it
occurs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from geomagnav.experiments.sensitivity import RELATIVE, Flight, flatness_flight, perturbed
from geomagnav.inputs.kinds import InputKind

STEP = 100.0
"""The finite difference, in rounding scales: the action change it makes is ~1e-2, far above float32's."""
SCALE_PERCENTILE = 90.0
FLIGHTS = (("none", 0), ("none", 1), ("100", 0), ("100", 1))
"""The flights (noise, seed) the scale is measured on (:func:`~geomagnav.experiments.sensitivity.flatness_flight`)."""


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
        flight = flatness_flight(sensor, None, noise, seed)
        clean, moved = kind_inputs(kind, flight.obs, flight), kind_inputs(kind, perturbed(flight.obs), flight)
        moves.append(np.abs(moved - clean)[flight.flying])
    return np.percentile(np.concatenate(moves), SCALE_PERCENTILE, axis=0)


def penalty(mean: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, mask: torch.Tensor, scale: torch.Tensor,
            generator: torch.Generator, tail: float = 1.0) -> torch.Tensor:
    """The mean over the unmasked steps of ‖mean(x + s·ξ) − mean(x)‖², ξ random signs, s the rounding scale in
    ``x``'s (normalized) units, from a finite difference at :data:`STEP`. ``x`` (T, B, D), ``mask`` (T, B); ``tail``:
    :func:`masked_mean_square`'s."""
    signs = torch.randint(0, 2, x.shape, generator=generator).to(x.dtype) * 2.0 - 1.0
    return penalty_along(mean, x, scale * signs, mask, tail)


def rounding_twin(seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """Readings (N, C) -> the readings multiplied by 1 ± :data:`~geomagnav.experiments.sensitivity.RELATIVE`,
    the sign drawn per component from a generator of ``seed`` (an :class:`~geomagnav.inputs.env.InputEnv`'s twin:
    the same seed, the same draws)."""
    rng = np.random.default_rng(seed)
    return lambda obs: perturbed(obs, RELATIVE, rng)


def change_along(mean: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, moves: torch.Tensor) -> torch.Tensor:
    """The change (T, B, 2) of ``mean``'s action when the inputs ``x`` (T, B, D, normalized) move by ``moves`` (in
    the same units), from a finite difference at :data:`STEP` times the move, divided back."""
    return (mean(x + STEP * moves) - mean(x)) / STEP


def masked_mean_square(change: torch.Tensor, mask: torch.Tensor, tail: float = 1.0) -> torch.Tensor:
    """The mean over the unmasked steps (``mask`` (T, B)) of the squared norm of ``change`` (T, B, 2), counting only
    the ``tail`` share of those steps whose change is largest (1: all of them; the others count as 0)."""
    square = change.square().sum(-1) * mask
    if tail < 1.0:
        # the cut is a rank among this batch's steps, not a fixed size: it follows the student as it flattens
        real = square[mask > 0].detach()
        cut = torch.quantile(real, 1.0 - tail) if real.numel() else square.new_zeros(())
        square = square * (square.detach() >= cut)
    return square.sum() / mask.sum()


def penalty_along(mean: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, moves: torch.Tensor,
                  mask: torch.Tensor, tail: float = 1.0) -> torch.Tensor:
    """The mean over the unmasked steps of ‖mean(x + m) − mean(x)‖², ``m`` each step's rounding move of the inputs
    (T, B, D) in ``x``'s (normalized) units (:func:`change_along`); ``tail``: :func:`masked_mean_square`'s."""
    return masked_mean_square(change_along(mean, x, moves), mask, tail)
