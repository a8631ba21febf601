"""``kalman``: a classical map-free strapdown navigator that tracks H, Z and their gradient at the vehicle.

``fit`` fits one linear field to a window of past readings, so its gradient is the window's average,
centred tens of steps behind the vehicle: on a curved track toward the target, the gradient of where it
was. ``kalman`` tracks the field *at the vehicle* instead. Per component c ∈ {H, Z} of the magnetic frame
(:func:`geomagnav.envs.sensor.magnetic_frame`, where the unknown declination drops out) its state is
(c, ∂c/∂n̂, ∂c/∂ê) in its own dead-reckoning frame, predicted at every move by c ← c + ∇c · Δp̂ with a
random-walk gradient and updated with the reading; H and Z share one 3×3 covariance, as they are seen
along the same moves. It heads for where that linearization meets the target's signature,
d = G⁻¹ (B_t − B̂), drawn back along the estimate's major axis by up to a σ (``filter-oracle``'s aim:
it meets the target's line first), in 3 km steps.

On a noisy sensor (``fit``'s test: the short fit's RMS residual above 40 nT) it flies as ``fit``: with
100 nT of noise the filter steered no better than the fit (trials on the selection set, 54–60 % SR
against ``fit``'s 61.7 %), so the clean filter is what it adds. Its probe (an L of 3 + 3 steps, until the
fit exists), its dead reckoning and its noise test are ``fit``'s; told the move another navigator flew
(:meth:`Fit.taken`), it counts that one, so it can teach a student (``geomagnav train --teacher kalman``).

| parameter | value | meaning |
|---|---|---|
| ``SIGMA_NT`` | 1 | reading noise the filter assumes (a clean sensor) |
| ``Q_FIELD_NT`` | 1 | process noise of H and Z a step: the linearization's error over a move |
| ``Q_GRADIENT_NT_KM`` | 0.05 | process noise of their gradient a step (it changes along the track) |
| ``PRIOR_GRADIENT_NT_KM`` | 20 | prior σ of the gradient at the first reading |
| ``MARGIN_SIGMA`` | 1 | the aim drawn back along the estimate's major axis, in σ (``filter-oracle``'s margin) |

On the selection set (:mod:`geomagnav.paper.validation`, strapdown, noise-free) it makes 91.0 / 78.1 %
SR / SPL against ``fit``'s 84.6 / 75.0 and ``mpsc``'s 84.4 / 62.0. ``Q_GRADIENT_NT_KM`` was chosen there in
trials of the same filter (0.02 / 0.05 / 0.1 nT/km: 89.4 / 77.8, 91.0 / 78.3, 90.8 / 75.6 %); without the
aim's draw-back it made 31.9 / 28.2 %.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import as_batch, heading_to_action
from geomagnav.agents.classical.filter_oracle import aim_short
from geomagnav.agents.classical.fit import KIND, STEP_KM, Fit, FitState
from geomagnav.envs.sensor import magnetic_frame
from geomagnav.inputs import estimator as est

SIGMA_NT = 1.0
Q_FIELD_NT = 1.0
Q_GRADIENT_NT_KM = 0.05
PRIOR_GRADIENT_NT_KM = 20.0
PRIOR_FIELD_NT = 1e4
MARGIN_SIGMA = 1.0


@dataclass
class KalmanState(FitState):
    """``fit``'s memory plus the filter's: mean (N, 3, 2) — per column H, Z: the value and its gradient
    (n̂, ê) — covariance (N, 3, 3) shared by both, and the own position (N, 2) km of the last reading."""

    mean: np.ndarray = None  # type: ignore[assignment]
    cov: np.ndarray = None  # type: ignore[assignment]
    last_pos: np.ndarray = None  # type: ignore[assignment]


class Kalman(Fit):
    """``kalman``: heads for where its tracked H and Z meet the target's (see the module docstring)."""

    name = "kalman"

    def fresh_state(self, n: int) -> KalmanState:
        return KalmanState(KIND.start(n), np.zeros((n, 2)), np.zeros(n, int), np.zeros(n),
                           np.zeros((n, 3, 2)), np.zeros((n, 3, 3)), np.zeros((n, 2)))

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
        self._track(state, m[:, [0, 2]], s[:, est.S_N:est.S_N + 2].copy(), starts)
        g = np.swapaxes(state.mean[:, 1:], 1, 2)  # (N, 2 components, 2 directions)
        det = g[:, 0, 0] * g[:, 1, 1] - g[:, 0, 1] * g[:, 1, 0]
        ok = np.abs(det) > 1e-9
        g_inv = np.linalg.inv(np.where(ok[:, None, None], g, np.eye(2)))
        d = np.einsum("nij,nj->ni", g_inv, m[:, [3, 5]] - state.mean[:, 0])
        # d's covariance: the error of B̂ + G d, u = (1, d), through G⁻¹; the aim is drawn back along its
        # major axis by up to a σ (filter-oracle's aim_short), so the vehicle meets the target's line first
        u = np.concatenate([np.ones((n, 1)), d], axis=1)
        cov_d = np.einsum("ni,nij,nj->n", u, state.cov, u)[:, None, None] * np.einsum("nij,nkj->nik", g_inv, g_inv)
        aim = aim_short(d, cov_d, MARGIN_SIGMA, STEP_KM)
        turn = np.angle(np.exp(1j * (np.arctan2(aim[:, 1], aim[:, 0]) - s[:, est.S_HEADING])))
        steer = ready & ok & ~noisy
        action = np.where(steer[:, None], heading_to_action(turn, np.full(n, STEP_KM)), fit_action)
        state.action = action.astype(np.float64)
        return action, state

    @staticmethod
    def _track(state: KalmanState, reading: np.ndarray, pos: np.ndarray, starts: np.ndarray) -> None:
        """One predict-update step of every vehicle's filter on its (H, Z) ``reading`` at own position
        ``pos`` (a fresh filter where ``starts``)."""
        mean, cov = state.mean, state.cov
        dp = pos - state.last_pos
        # predict: value += gradient · Δp; P <- F P Fᵀ + Q with F = [[1, Δn, Δe], [0, 1, 0], [0, 0, 1]]
        mean[:, 0] += np.einsum("ni,nic->nc", dp, mean[:, 1:])
        f = np.broadcast_to(np.eye(3), cov.shape).copy()
        f[:, 0, 1:] = dp
        cov[:] = np.einsum("nij,njk,nlk->nil", f, cov, f)
        cov[:, 0, 0] += Q_FIELD_NT ** 2
        cov[:, 1, 1] += Q_GRADIENT_NT_KM ** 2
        cov[:, 2, 2] += Q_GRADIENT_NT_KM ** 2
        # a fresh filter: no value known yet, a wide gradient prior
        mean[starts] = 0.0
        mean[starts, 0] = reading[starts]
        cov[starts] = np.diag([PRIOR_FIELD_NT ** 2, PRIOR_GRADIENT_NT_KM ** 2, PRIOR_GRADIENT_NT_KM ** 2])
        # update with the reading (observation row [1, 0, 0] for both components)
        gain = cov[:, :, 0] / (cov[:, 0, 0] + SIGMA_NT ** 2)[:, None]
        mean += gain[:, :, None] * (reading - mean[:, 0])[:, None, :]
        cov -= gain[:, :, None] * cov[:, None, 0, :]
        state.last_pos = pos
