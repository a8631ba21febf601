"""``kalman``: a classical map-free strapdown navigator that tracks H, Z and their gradient at the vehicle.

``fit`` fits one linear field to a window of past readings, so its gradient is the window's average,
centred tens of steps behind the vehicle: on a curved track toward the target, the gradient of where it
was. ``kalman`` tracks the field *at the vehicle* instead, with the Kalman filter of
:mod:`geomagnav.inputs.tracker` (its parameters there): per component of the magnetic frame, H and Z, the
value and its gradient in the own dead-reckoning frame. It heads for that filter's aim — where its
linearization meets the target's signature, drawn back along the estimate's major axis by up to a σ
(``filter-oracle``'s aim: it meets the target's line first; half a σ where ∇H and ∇Z cross at a clear
angle) — in 3 km steps.

On a noisy sensor (``fit``'s test: the short fit's RMS residual above 40 nT) it flies as ``fit``: with
100 nT of noise the filter steered no better than the fit (trials on the selection set, 54–60 % SR
against ``fit``'s 61.7 %), so the clean filter is what it adds. Its probe (an L of 3 + 3 steps, until the
fit exists), its dead reckoning and its noise test are ``fit``'s; told the move another navigator flew
(:meth:`Fit.taken`), it counts that one, so it can teach a student (``geomagnav train --teacher kalman``).

On the selection set (:mod:`geomagnav.paper.validation`, strapdown, noise-free) it makes 91.0 / 78.3 %
SR / SPL against ``fit``'s 84.6 / 75.0 and ``mpsc``'s 84.4 / 62.0. The filter's gradient noise
(``tracker.Q_GRADIENT_NT_KM``) was chosen there in trials of the same filter (0.02 / 0.05 / 0.1 nT/km:
89.4 / 77.8, 91.0 / 78.3, 90.8 / 75.6 %, the draw-back then a full σ everywhere); without the aim's
draw-back it made 31.9 / 28.2 %; its margins: :mod:`geomagnav.inputs.tracker`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import as_batch, heading_to_action
from geomagnav.agents.classical.fit import KIND, STEP_KM, Fit, FitState
from geomagnav.envs.sensor import magnetic_frame
from geomagnav.inputs import estimator as est
from geomagnav.inputs import tracker


@dataclass
class KalmanState(FitState):
    """``fit``'s memory plus the filter's (N, :data:`geomagnav.inputs.tracker.TRACK_DIM`)."""

    track: np.ndarray = None  # type: ignore[assignment]


class Kalman(Fit):
    """``kalman``: heads for where its tracked H and Z meet the target's (see the module docstring)."""

    name = "kalman"

    def fresh_state(self, n: int) -> KalmanState:
        return KalmanState(KIND.start(n), np.zeros((n, 2)), np.zeros(n, int), np.zeros(n), tracker.empty_track(n))

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, KalmanState]:
        obs, starts = as_batch(observation, episode_start)
        n = len(obs)
        if not isinstance(state, KalmanState):
            state = self.fresh_state(n)
            starts[:] = True
        fit_action, noisy, ready = self.fit_move(obs, state, starts)  # its dead reckoning, probe and noise test
        s = state.inputs.estimator
        assert s is not None
        m = magnetic_frame(obs)
        tracker.track(state.track, m[:, [0, 2]], s[:, est.S_N:est.S_N + 2], starts)
        aim, ok = tracker.aim(state.track, m[:, [3, 5]], step_km=STEP_KM, lookahead_km=tracker.LOOKAHEAD_KM)
        turn = np.angle(np.exp(1j * (np.arctan2(aim[:, 1], aim[:, 0]) - s[:, est.S_HEADING])))
        steer = ready & ok & ~noisy
        action = np.where(steer[:, None], heading_to_action(turn, np.full(n, STEP_KM)), fit_action)
        state.action = action.astype(np.float64)
        return action, state
