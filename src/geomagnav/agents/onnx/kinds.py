"""The input kinds of :mod:`geomagnav.inputs.kinds` as branchless torch steps, for the navigator's ONNX graph.

Each :class:`KindStep` composes its vector as :meth:`InputKind.step <geomagnav.inputs.kinds.InputKind.step>`
does (the numba kernels ``navigator_features_kernel``, ``_estimator_inputs_kernel``,
``_strapdown_world_kernel``, ``_strapdown_kalman_kernel``, which cannot be traced into a graph), in float64
from :mod:`.estimator` and :mod:`.tracker`: ``navigator-features`` is rounded to float32 where the kernels
hold it in float32, the rest is float64 until the policy rounds the whole vector to float32 as the Python
navigator does. The parity tests pin every kind here to its kernel along real episodes.

A kind's memory (:attr:`KindStep.memory_dim` float64 a vehicle) is its estimator's state (:mod:`.estimator`,
49) and, for ``strapdown-kalman``, the filter's after it (:mod:`.tracker`, 17); the last observation and
action, which every kind also remembers, are the navigator's (the observation in its state, the action an
input of the graph). The kinds that read a heading reference's heading (``estimator-uncertainty-heading``,
``ned-world-heading``) take it from the observation's seventh column (rad) as cos, sin: it starts the
estimator's dead reckoning, as ``estimator_step(initial_heading=...)`` does, and the dead-reckoned heading is
their last two inputs. The privileged ``*-heading-oracle`` kinds read the truth and are not here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from geomagnav.agents.onnx import estimator, tracker
from geomagnav.agents.onnx.ops import Tensor, clip, const, norm2, rotate, unit_angle
from geomagnav.inputs.kinds import InputKind, NedWorld

KINDS = ("observation", "navigator-features", "estimator-features", "estimator-uncertainty", "ned-world",
         "estimator-uncertainty-heading", "ned-world-heading", "strapdown-world", "strapdown-kalman")
"""The input kinds a graph can compute."""


def navigator_features(obs: Tensor, previous: Tensor, action: Tensor, fresh: Tensor) -> Tensor:
    """``navigator-features`` (N, 14), rounded to float32 as ``navigator_features_kernel`` stores them."""
    f = fresh[:, None]
    change = torch.where(f, const(0.0), obs[:, :3] - previous[:, :3])
    last = torch.where(f, const(0.0), clip(action, -1.0, 1.0))
    own = torch.cat([obs, obs[:, 3:6] - obs[:, :3], change, last], dim=1)
    return own.to(torch.float32).to(torch.float64)


def magnetic_frame(obs: Tensor) -> tuple[Tensor, tuple[Tensor, Tensor]]:
    """A strapdown observation (N, 6) in the magnetic frame, (H, 0, Z, H_t, 0, Z_t) nT, and cos, sin of
    μ + D_t = atan2(−B_right, B_forward) + atan2(Y_t, X_t), the kind's initial heading
    (:func:`geomagnav.envs.sensor.magnetic_frame`)."""
    zero = torch.zeros_like(obs[:, 0])
    frame = torch.stack([norm2(obs[:, 0], obs[:, 1]), zero, obs[:, 2], norm2(obs[:, 3], obs[:, 4]), zero, obs[:, 5]],
                        dim=1)
    cm, sm = unit_angle(obs[:, 0], -obs[:, 1])
    cd, sd = unit_angle(obs[:, 3], obs[:, 4])
    return frame, rotate(cm, sm, cd, sd)


@dataclass(frozen=True)
class Prepared:
    """A kind's work before its estimator: the readings (N, 6) nT in the fit's frame, its own features
    (``navigator-features`` on them), in the magnetic frame cos, sin of the initial heading μ₀ + D_t, and
    cos, sin of a heading reference's heading (observation 6) where the observation has it."""

    fit_obs: Tensor
    own: Tensor
    heading0: tuple[Tensor, Tensor] | None
    reference: tuple[Tensor, Tensor] | None


@dataclass(frozen=True)
class KindStep:
    """One input kind's step (see the module docstring)."""

    name: str
    width: int
    params: estimator.EstimatorParams | None
    reads_heading: bool = False
    """Its last two inputs are the heading its reference's heading started (observation 6)."""
    world: bool = False
    """It drops the six absolute components (X, Y, Z and X_t, Y_t, Z_t) of ``navigator-features``."""

    @property
    def memory_dim(self) -> int:
        """Float64 columns a vehicle's memory takes."""
        if self.params is None:
            return 0
        return estimator.EST_DIM + (tracker.TRACK_DIM if self.name == "strapdown-kalman" else 0)

    @property
    def frame(self) -> str | None:
        """The frame the estimator fits in (``ned`` or ``magnetic``), None without an estimator."""
        if self.params is None:
            return None
        return "magnetic" if self.name.startswith("strapdown") else "ned"

    @property
    def uncertainty(self) -> bool:
        """Its estimator computes the uncertainty features."""
        return self.name != "estimator-features"

    def shares_estimator_with(self, other: KindStep) -> bool:
        """Whether the two kinds' estimators are one computation but for the residual floor (a pair's members
        then step them as one batch of 2N rows: half the graph's nodes for them, each ~1 µs a step)."""
        if self.params is None or other.params is None:
            return False
        return (self.frame == other.frame and self.uncertainty == other.uncertainty
                and replace(self.params, residual_floor_nt=0.0) == replace(other.params, residual_floor_nt=0.0))

    def prepare(self, obs: Tensor, previous: Tensor, action: Tensor, fresh: Tensor) -> Prepared:
        """What the kind computes before its estimator: the readings in its fit's frame, its own features.
        ``obs`` (N, 6), or (N, 7) with a heading reference's heading: then the reference's cos, sin come too
        (for a pair's member that reads it where the other steps the shared estimator)."""
        reference = (torch.cos(obs[:, 6]), torch.sin(obs[:, 6])) if obs.shape[1] > 6 else None
        obs = obs[:, :6]
        if self.frame == "magnetic":
            magnetic, heading0 = magnetic_frame(obs)
            previous_magnetic, _ = magnetic_frame(previous)
            return Prepared(magnetic, navigator_features(magnetic, previous_magnetic, action, fresh)[:, 6:], heading0,
                            reference)
        return Prepared(obs, navigator_features(obs, previous, action, fresh), None, reference)

    def step(self, memory: Tensor, obs: Tensor, previous: Tensor, action: Tensor, fresh: Tensor
             ) -> tuple[Tensor, Tensor]:
        """The next memory (N, memory_dim) and the inputs (N, width) float64 of vehicles that took ``action``
        (N, 2) from the observation ``previous`` (N, 6) and now observe ``obs`` (N, 6) nT, or (N, 7) with a
        heading reference's heading (rad)."""
        if self.name == "observation":
            return memory, obs[:, :6]
        prepared = self.prepare(obs, previous, action, fresh)
        if self.params is None:
            return memory, prepared.own
        est, fit = estimator.step(memory[:, :estimator.EST_DIM], prepared.fit_obs, action, fresh, self.params,
                                  self.uncertainty)
        return self.finish(memory, est, fit, prepared, fresh)

    def finish(self, memory: Tensor, est: Tensor, fit: Tensor, prepared: Prepared, fresh: Tensor
               ) -> tuple[Tensor, Tensor]:
        """The next memory and the inputs from the estimator's next state ``est`` and features ``fit``."""
        if prepared.heading0 is None:
            parts = [prepared.own, fit]
            if self.reads_heading:
                if prepared.reference is None:
                    raise ValueError(f"inputs {self.name!r} read a heading reference's heading: observations (N, 7)")
                est = estimator.initial_heading(est, fresh, prepared.reference)
                parts.append(est[:, estimator.P_COS:estimator.P_SIN + 1])
            x = torch.cat(parts, dim=1)
            return est, x[:, 6:] if self.world else x
        est = estimator.initial_heading(est, fresh, prepared.heading0)
        heading = est[:, estimator.P_COS:estimator.P_SIN + 1]
        parts = [prepared.own, fit, heading]
        if self.name == "strapdown-kalman":
            magnetic, pos = prepared.fit_obs, est[:, estimator.P_N:estimator.P_E + 1]
            track = tracker.step(memory[:, estimator.EST_DIM:], magnetic[:, [0, 2]], pos, fresh)
            assert self.params is not None
            parts.append(tracker.aim_features(track, magnetic[:, [3, 5]], heading, self.params.reach_km))
            est = torch.cat([est, track], dim=1)
        return est, torch.cat(parts, dim=1)


def kind_step(kind: InputKind) -> KindStep:
    """The torch step of the configured input kind ``kind``; ValueError (one line) for a kind no graph computes."""
    if kind.name not in KINDS:
        raise ValueError(f"inputs {kind.name!r} are not in the navigator's ONNX graph (it computes "
                         f"{', '.join(KINDS)})")
    params = estimator.EstimatorParams.of(kind.params) if kind.needs_estimator else None
    return KindStep(kind.name, kind.width, params, reads_heading=kind.reads_heading, world=isinstance(kind, NedWorld))
