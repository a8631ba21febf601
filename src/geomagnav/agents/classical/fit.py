"""``fit``: a classical map-free navigator for the strapdown sensor that heads for its own fit's target.

No learning and no map: it runs the learned navigators' own field estimator
(:mod:`geomagnav.inputs.estimator`, through the ``strapdown-world`` inputs, in the magnetic frame where
the unknown declination drops out) and steers by it. It takes the gradient G of (H, 0, Z) in its own
frame from the long fit (λ 0.99) on a noisy sensor, from the short fit (λ 0.93) on a clean one (the
short fit's RMS residual under 40 nT), the field B̂ at its position from the short fit's mean carried
there by G, and heads for the least-squares target Δp = (GᵀG)⁻¹ Gᵀ (B_t − B̂) in 3 km steps; on a noisy
sensor it weaves ±20° every 4 steps (``filter-oracle``'s end game), so that its track keeps some width
for the fit. Until its fit exists (6 steps and a spread of 1 km across its positions) it flies an
L-shaped probe, 3 steps ahead and 3 to the right.

It dead-reckons its own moves, so whoever flies the vehicle must tell it the action taken
(:meth:`Fit.taken`) when that is not its own: DAgger does, so that a student can be taught by it
(``geomagnav train --teacher fit``), a teacher whose every move follows from what the student sees.

| parameter | value | meaning |
|---|---|---|
| ``NOISY_RMS_NT`` | 40 | short fit's RMS residual (nT) above which the sensor counts as noisy |
| ``WEAVE_RAD``, ``WEAVE_PERIOD`` | 20°, 4 | the weave on a noisy sensor |
| ``STEP_KM`` | 3 | step length (the env's shortest: the most measurements a km) |
| ``PROBE_LEGS`` | 3 | steps per leg of the initial probe |

On the selection set (:mod:`geomagnav.paper.validation`, strapdown) it makes 84.6 / 75.0 % SR / SPL
noise-free and 61.7 / 28.1 % at 100 nT (``python -m analysis.gradient_gap``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, OracleNavigator, as_batch, check_same_sensor, heading_to_action
from geomagnav.agents.classical.filter_oracle import magnetic_gradient
from geomagnav.envs.core import NavCore
from geomagnav.envs.sensor import get_sensor, magnetic_frame
from geomagnav.inputs import estimator as est
from geomagnav.inputs.kinds import INPUT_KINDS, InputState

KIND = INPUT_KINDS["strapdown-world"]
SHORT, LONG = est.SHORT_FIT, est.LONG_FIT
SHORT_FIT = KIND.long_fit - est.PER_FIT  # the short fit's first column in the inputs, the long fit's next
NOISY_RMS_NT = 40.0
WEAVE_RAD, WEAVE_PERIOD, STEP_KM, PROBE_LEGS = np.radians(20.0), 4, 3.0, 3


@dataclass
class FitState:
    """Per-vehicle memory of :class:`Fit` (N rows): its inputs' memory, the action the vehicle took last
    (what its dead reckoning counts next), decisions this episode and the own-frame heading it began with."""

    inputs: InputState
    action: np.ndarray
    steps: np.ndarray
    start_heading: np.ndarray


class Fit(Navigator):
    """``fit``: heads for its own field fit's least-squares target (see the module docstring)."""

    name = "fit"
    sensor = "strapdown"

    def __init__(self, sensor: str = "strapdown") -> None:
        if not get_sensor(sensor).body_frame:
            raise ValueError(f"{self.name} reads the strapdown sensor (its fit is in the magnetic frame), not {sensor}")

    def taken(self, state: Any, action: np.ndarray) -> Any:
        """Its dead reckoning counts ``action``, not its own last one."""
        if isinstance(state, FitState):
            state.action = np.asarray(action, dtype=np.float64).copy()
        return state

    def gradient(self, fitted: np.ndarray, own_heading: np.ndarray) -> np.ndarray:
        """The gradient (N, 3, 2) of (H, 0, Z) in the own frame that it steers by: its fit's."""
        return fitted

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, FitState]:
        obs, starts = as_batch(observation, episode_start)
        if not isinstance(state, FitState):
            state = self.fresh_state(len(obs))
            starts[:] = True
        action, _, _ = self.fit_move(obs, state, starts)
        return action, state

    def fresh_state(self, n: int) -> FitState:
        """The memory of ``n`` vehicles before their first reading."""
        return FitState(KIND.start(n), np.zeros((n, 2)), np.zeros(n, int), np.zeros(n))

    def fit_move(self, obs: np.ndarray, state: FitState, starts: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Its move (N, 2) for every vehicle, advancing ``state`` (inputs, steps, the action taken), and per
        vehicle whether its sensor reads noisy and whether its fit exists (else the move is the probe's)."""
        n = len(obs)
        state.steps[starts] = 0
        x = KIND.step(state.inputs, obs, state.action, starts)
        s = state.inputs.estimator
        assert s is not None
        heading = s[:, est.S_HEADING]
        state.start_heading[starts] = heading[starts]
        noisy = x[:, SHORT_FIT + 9] > NOISY_RMS_NT  # the short fit's RMS residual per component
        g_short, mean_pos, b_short = est.fit_gradient(s, SHORT)
        g_long, _, _ = est.fit_gradient(s, LONG)
        g = self.gradient(np.where(noisy[:, None, None], g_long, g_short), heading)
        b_hat = b_short + np.einsum("kci,ki->kc", g, s[:, est.S_N:est.S_N + 2] - mean_pos)
        db = magnetic_frame(obs)[:, 3:] - b_hat
        dp = est.solve2(np.einsum("kci,kcj->kij", g, g), np.einsum("kci,kc->ki", g, db)[..., None])[..., 0]
        weave = np.where((state.steps // WEAVE_PERIOD) % 2 == 0, WEAVE_RAD, -WEAVE_RAD)
        turn = np.arctan2(dp[:, 1], dp[:, 0]) - heading + np.where(noisy, weave, 0.0)
        probe = state.start_heading + np.where((state.steps // PROBE_LEGS) % 2 == 0, 0.0, np.pi / 2) - heading
        ready = (s[:, est.S_STEPS] >= 2 * PROBE_LEGS) & (x[:, KIND.long_fit + 8] >= est.MIN_SPREAD_KM)
        turn = np.angle(np.exp(1j * np.where(ready, turn, probe)))
        action = heading_to_action(turn, np.full(n, STEP_KM))
        state.action = action.astype(np.float64)
        state.steps += 1
        return action, noisy, ready


class FitOracle(OracleNavigator, Fit):
    """``fit-oracle``: :class:`Fit` with the true gradient of (H, 0, Z) at the vehicle, turned into its own
    frame (privileged: it reads the bound core), all else the same, so that the two differ by what knowing
    the gradient is worth (``analysis/gradient_gap.py``)."""

    name = "fit-oracle"

    def __init__(self, sensor: str = "strapdown", true_rows: tuple[int, ...] = (0, 2)) -> None:
        """``true_rows``: the rows of the gradient of (H, 0, Z) it takes from the truth (default H and Z; the
        others stay fitted), so that what each component's gradient is worth can be measured apart."""
        Fit.__init__(self, sensor)
        OracleNavigator.__init__(self)
        if not true_rows or not set(true_rows) <= {0, 2}:
            raise ValueError(f"true_rows are rows of (H, 0, Z): 0, 2 or both, got {true_rows}")
        self.true_rows = list(true_rows)

    def bind(self, core: NavCore) -> None:
        check_same_sensor(self, core.config.sensor)
        self.core = core

    def gradient(self, fitted: np.ndarray, own_heading: np.ndarray) -> np.ndarray:
        core = self.bound_core()
        g_mag = magnetic_gradient(core)
        r = core.heading - own_heading  # own frame -> plane: a rotation by the heading offset
        rot = np.stack([np.stack([np.cos(r), -np.sin(r)], -1), np.stack([np.sin(r), np.cos(r)], -1)], 1)
        g = fitted.copy()
        g[:, self.true_rows] = np.einsum("kci,kij->kcj", g_mag, rot)[:, self.true_rows]
        return g
