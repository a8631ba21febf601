"""A strapdown navigator that calibrates its magnetometer's hard iron in flight (``--agent NAME+hard-iron``).

A hard-iron bias of a few hundred nT, constant in body axes, stops every navigator (docs/environment.md):
it is a constant error in B_t − B, and along a weak axis of the field that is hundreds of km. The
horizontal part of it is observable to a vehicle that turns (:mod:`geomagnav.inputs.calibration`), so
:class:`HardIronCalibrated` wraps any strapdown navigator:

1. **Compass swing.** The first ``swing_steps`` moves are its own: turns of ``swing_turn_deg`` at the
   shortest step (3 km), the reading seen at as many headings as moves, while the filter separates
   the bias from the field.
2. **Calibrated flight.** The wrapped navigator then starts its episode on the readings less the
   filter's horizontal bias estimate, which goes on improving with every reading; the target's
   signature is untouched. Its own memory never holds an uncalibrated reading.

The vertical bias is not observable at level flight and is left as it is (see
:mod:`geomagnav.inputs.calibration`). The wrapper reads what its inner navigator reads, its own
readings and moves, and nothing else: an oracle inside stays an oracle, a map-free navigator map-free.

| parameter | default | meaning |
|---|---|---|
| ``swing_steps`` | 3 | moves of the swing (3 turns of 120°: a triangle of 3 km sides, back at the start) |
| ``swing_turn_deg`` | 120 | turn of each swing move |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from geomagnav.agents.base import Navigator, WrappingNavigator, as_batch, heading_to_action
from geomagnav.envs.sensor import get_sensor
from geomagnav.inputs import calibration

SWING_STEPS = 3
SWING_TURN_DEG = 120.0
SWING_STEP_KM = 3.0


@dataclass
class CalibratedState:
    """Per-vehicle memory (N rows): the filter's state, the action taken last, moves this episode and
    the wrapped navigator's own state."""

    filter: np.ndarray
    action: np.ndarray
    steps: np.ndarray
    inner: Any


class HardIronCalibrated(WrappingNavigator):
    """``inner`` flown on in-flight calibrated strapdown readings (see the module docstring)."""

    state_type = CalibratedState

    sensor = "strapdown"

    def __init__(self, inner: Navigator, swing_steps: int = SWING_STEPS,
                 swing_turn_deg: float = SWING_TURN_DEG) -> None:
        if not get_sensor(inner.sensor).body_frame and not inner.privileged:  # an oracle takes its core's sensor
            raise ValueError(f"hard-iron calibration needs a strapdown navigator ({inner.name} reads {inner.sensor}): "
                             "a bias in the NED reading's own axes never turns and cannot be told from the field")
        if swing_steps < 0:
            raise ValueError(f"swing_steps must be >= 0, got {swing_steps}")
        self.inner = inner
        self.name = f"{inner.name}+hard-iron"
        self.privileged = inner.privileged
        self.swing_steps = int(swing_steps)
        self._swing = heading_to_action(np.radians(swing_turn_deg), np.array(SWING_STEP_KM))[0].astype(np.float64)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, CalibratedState]:
        obs, starts = as_batch(observation, episode_start)
        n = len(obs)
        if not isinstance(state, CalibratedState):
            state = CalibratedState(calibration.empty_state(n), np.zeros((n, 2)), np.zeros(n, np.int64), None)
            starts[:] = True
        handover = np.empty(n, dtype=np.bool_)
        swinging = _count_swing(state.steps, starts, self.swing_steps, handover)
        calibrated = np.empty_like(obs)
        # the kernel itself: its arrays are already what it takes (float64, bool), and the decision of a
        # single vehicle has 30 µs in all
        calibration.hard_iron_kernel(state.filter, obs, state.action, starts, calibration.PARAMS, calibrated)
        # the wrapped navigator's episode starts when the swing ends; it runs on every row so that one
        # batched call serves all (the rows still swinging restart it later)
        action, state.inner = self.inner.predict(calibrated, state.inner, handover, deterministic)
        if swinging:
            rows = (state.steps < self.swing_steps)[:, None]
            action = np.where(rows, self._swing, action).astype(np.float32)
            state.inner = self.inner.taken(state.inner, action)
        state.action = np.array(action, dtype=np.float64)
        state.steps += 1
        return action, state


@numba.njit(cache=True)
def _count_swing(steps, starts, swing_steps, handover):  # pragma: no cover - compiled
    """Restart the move count of the rows that ``starts``, mark in ``handover`` the rows whose swing ends
    now, and count the rows still swinging: one compiled call instead of five NumPy ones (~3 µs)."""
    swinging = 0
    for k in range(steps.shape[0]):
        if starts[k]:
            steps[k] = 0
        handover[k] = steps[k] == swing_steps
        if steps[k] < swing_steps:
            swinging += 1
    return swinging
