"""MPSC: multiparameter simultaneous convergence (after Zhou et al.), map-free and oracle.

**The direction.** With G = ∂(X, Y, Z)/∂p the 3×2 plane gradient (nT/km), ΔB = B_t − B̂ the
signature difference and W = diag(1/D_i) the per-component normalization of paper eq. (6), the
MPSC step is the weighted least-squares solution

    Δp* = argmin ‖W (G Δp − ΔB)‖² = (Gᵀ W² G)⁻¹ Gᵀ W² ΔB,     φ* = atan2(Δp*_e, Δp*_n),

the displacement along which all field components converge on their target values at the same
normalized rate (:mod:`geomagnav.envs.guidance`).

**Map-free gradient (``mpsc``).** The vehicle knows neither its position nor its initial heading,
only its own moves: it dead-reckons p̂_j in its own frame (initial heading = 0) from its turns and
step lengths, and fits a local linear field to its recent measurements by exponentially weighted
least squares,

    B_k ≈ B̂ + G (p̂_k − p̂_j),   weights λ^(j−k), k in the last ``window`` steps,

giving G in the dead-reckoning frame (which is all the heading command needs) and a noise-averaged
field estimate B̂ at the current position. To keep the fit well conditioned it first flies an
L-shaped probe (``probe_legs`` steps north then east in its own frame) and afterwards weaves
±``zigzag_deg`` about φ*, so the positions never collapse onto a line. Until the positions span
``min_spread_km`` in both directions it keeps probing.

**Strapdown sensor (``MPSC(sensor="strapdown")``).** The body-frame reading turns with the vehicle
and the target's signature is NED, so the navigator first rotates both into the magnetic frame
(:func:`geomagnav.envs.sensor.magnetic_frame`): (H, 0, Z) here, (H_t, 0, Z_t) at the target, the
components no rotation about the vertical changes, and runs the same fit and MPSC step on them.
It needs no heading for that (it dead-reckons from its own turns, as under NED), and it cannot use
the declination: its own D is unknown without a map, so of the three components only H and Z locate
the target (docs/navigators.md measures what that costs).

**Heading reference (``heading-ref``).** With an error it steers in the target's frame, the component
across the target's horizontal field weighed by the reference's stated error
(:mod:`geomagnav.agents.classical.heading_error`).

**Oracle (``mpsc-oracle``).** The same controller with the true gradient at the true position and
the true heading: privileged, labelled so. Under ``strapdown`` it rotates the reading back into NED
with the true heading, so it steers on all three components under either sensor.

| parameter | default | meaning |
|---|---|---|
| window | 200 | measurements kept (the long fit's memory) |
| short_window, forgetting | 40, 0.93 | memory and λ per step of the default fit (~14 steps, ~55 km) |
| long_forgetting | 0.99 | λ of the whole window, used when the fit's RMS residual exceeds |
| | | ``noise_threshold_nT`` (40): a noisy sensor, judged from its own residuals, |
| | | needs ~100 steps of averaging |
| probe_legs | 3 | steps per leg of the initial L-shaped probe |
| zigzag_deg | 25 | weave amplitude about φ* |
| min_spread_km | 2.0 | smallest std of the fit positions, along both principal axes |
| step_km | 4.0 | step length; ``near_step_km`` (3.0) once ‖Δp*‖ < 8 km |
| denominator_floor_nT | 100 | floor on D_i = \\|B_t,i − B_0,i\\| (B_0 the first measurement) |
| heading_error_deg | None | the heading reference's stated 1σ offset (degrees); None: the bound env's |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, OracleNavigator, as_batch, heading_to_action, start_batch
from geomagnav.agents.classical.heading_error import ReferencedReading
from geomagnav.envs.core import NavCore
from geomagnav.envs.guidance import mpsc_displacement
from geomagnav.envs.guidance import wrap_angles as wrap
from geomagnav.envs.sensor import SensorName, get_sensor, magnetic_frame


@dataclass
class MPSCState:
    """Per-vehicle memory of :class:`MPSC` (N rows)."""

    pos: np.ndarray  # (N, 2) dead-reckoned position, km, own frame
    heading: np.ndarray  # (N,) own-frame heading, rad
    hist_pos: np.ndarray  # (N, W, 2) ring buffer of positions
    hist_b: np.ndarray  # (N, W, 3) ring buffer of measurements, nT
    count: np.ndarray  # (N,) measurements stored
    inv_d: np.ndarray  # (N, 3) 1 / D_i
    steps: np.ndarray  # (N,) decisions taken this episode

    @classmethod
    def empty(cls, n: int, window: int) -> MPSCState:
        return cls(np.zeros((n, 2)), np.zeros(n), np.zeros((n, window, 2)), np.zeros((n, window, 3)),
                   np.zeros(n, dtype=np.int64), np.ones((n, 3)), np.zeros(n, dtype=np.int64))


class MPSC(ReferencedReading, Navigator):
    """Map-free MPSC navigator (see the module docstring for the algorithm)."""

    name = "mpsc"

    def __init__(self, window: int = 200, short_window: int = 40, forgetting: float = 0.93,
                 long_forgetting: float = 0.99, noise_threshold_nT: float = 40.0, probe_legs: int = 3,
                 zigzag_deg: float = 25.0,
                 min_spread_km: float = 2.0, step_km: float = 4.0, near_step_km: float = 3.0,
                 denominator_floor_nT: float = 100.0, sensor: SensorName = "ned",
                 heading_error_deg: float | None = None) -> None:
        self.sensor = get_sensor(sensor).name
        if window < 4 or not 0 < forgetting <= 1 or not 0 < long_forgetting <= 1:
            raise ValueError("MPSC needs window >= 4 and forgetting factors in (0, 1]")
        self.window, self.short_window = window, min(short_window, window)
        self.forgetting, self.long_forgetting = forgetting, long_forgetting
        self.noise_threshold_nT, self.probe_legs = noise_threshold_nT, probe_legs
        self.zigzag = np.radians(zigzag_deg)
        self.min_spread_km, self.step_km, self.near_step_km = min_spread_km, step_km, near_step_km
        self.floor = denominator_floor_nT
        self.heading_error_deg = heading_error_deg

    def bind(self, core: NavCore) -> None:
        super().bind(core)
        self.take_reference(core, self.privileged)

    # ------------------------------------------------------------------ gradient and direction
    def _fit(self, s: MPSCState, rows: np.ndarray, forgetting: float, memory: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Weighted LS fit of B ≈ B̂ + G (p − p_now).

        Returns G (k, 3, 2), B̂ (k, 3), ok (k,) and the weighted RMS residual (k,) in nT.
        """
        w_len = self.window
        count = np.minimum(s.count[rows], min(w_len, memory))
        slot_age = (s.count[rows, None] - 1 - np.arange(w_len)[None]) % w_len  # age of each ring slot
        valid = slot_age < count[:, None]
        weights = np.where(valid, forgetting ** slot_age.astype(float), 0.0)
        dp = s.hist_pos[rows] - s.pos[rows, None, :]
        design = np.concatenate([np.ones((*dp.shape[:2], 1)), dp], axis=2)  # (k, W, 3)
        wd = design * weights[..., None]
        normal = np.einsum("kwi,kwj->kij", wd, design)
        rhs = np.einsum("kwi,kwc->kic", wd, s.hist_b[rows])
        # Conditioning: spread of the weighted positions along their weakest axis.
        wsum = weights.sum(axis=1)
        cov = normal[:, 1:, 1:] / wsum[:, None, None] - np.einsum(
            "ki,kj->kij", normal[:, 0, 1:], normal[:, 0, 1:]) / wsum[:, None, None] ** 2
        spread = np.sqrt(np.maximum(np.linalg.eigvalsh(cov)[:, 0], 0.0))
        ok = (count >= 4) & (spread >= self.min_spread_km)
        coef = np.zeros((len(rows), 3, 3))
        if ok.any():
            coef[ok] = np.linalg.solve(normal[ok] + 1e-9 * np.eye(3), rhs[ok])
        resid = s.hist_b[rows] - np.einsum("kwi,kic->kwc", design, coef)
        # Unbiased for 3 fitted coefficients per component (effective sample size from the weights).
        n_eff = wsum**2 / np.maximum((weights**2).sum(axis=1), 1e-12)
        rms = np.sqrt((weights[..., None] * resid**2).sum(axis=(1, 2)) / (3 * wsum)
                      * n_eff / np.maximum(n_eff - 3, 1.0))
        return np.transpose(coef[:, 1:, :], (0, 2, 1)), coef[:, 0, :], ok, rms

    def _direction(self, g: np.ndarray, db: np.ndarray, inv_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MPSC heading (rad) and ‖Δp*‖ (km) for each row."""
        k = len(g)
        heading, dist = np.zeros(k), np.full(k, np.inf)
        for i in range(k):
            dn, de = mpsc_displacement(np.ascontiguousarray(g[i]).reshape(6), db[i], inv_d[i])
            if np.isfinite(dn):
                heading[i], dist[i] = np.arctan2(de, dn), np.hypot(dn, de)
        return heading, dist

    # ------------------------------------------------------------------ predict
    def _reset_rows(self, s: MPSCState, obs: np.ndarray, rows: np.ndarray) -> None:
        s.pos[rows], s.heading[rows], s.count[rows], s.steps[rows] = 0.0, 0.0, 0, 0
        s.inv_d[rows] = 1.0 / np.maximum(np.abs(obs[rows, 3:] - obs[rows, :3]), self.floor)
        s.inv_d[rows] = self.weigh_across(obs[rows], s.inv_d[rows])

    def _record(self, s: MPSCState, obs: np.ndarray) -> None:
        slot = s.count % self.window
        idx = np.arange(len(obs))
        s.hist_pos[idx, slot], s.hist_b[idx, slot] = s.pos, obs[:, :3]
        s.count += 1

    def _steer(self, s: MPSCState, heading: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Command own-frame headings and step lengths; dead-reckon; return actions."""
        turn = wrap(heading - s.heading)
        s.heading = wrap(s.heading + turn)
        s.pos += step[:, None] * np.column_stack([np.cos(s.heading), np.sin(s.heading)])
        s.steps += 1
        return heading_to_action(turn, step)

    def _probe_or_weave(self, s: MPSCState, probing: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Own-frame headings: the probe where ``probing`` (an L of north legs, then east legs,
        repeated while ill-conditioned), elsewhere ``phi`` with the ±zigzag weave."""
        probe = np.where((s.steps // self.probe_legs) % 2 == 0, 0.0, np.pi / 2)
        weave = np.where(s.steps % 2 == 0, self.zigzag, -self.zigzag)
        return np.where(probing, probe, phi + weave)

    def _start(self, observation: np.ndarray, state: Any, episode_start: np.ndarray | None
               ) -> tuple[np.ndarray, MPSCState]:
        if get_sensor(self.sensor).body_frame and not self.privileged:
            observation = magnetic_frame(as_batch(observation, None)[0])
        elif not self.privileged:
            observation = self.referenced_frame(observation)
        return start_batch(observation, state, episode_start, MPSCState,
                           lambda n: MPSCState.empty(n, self.window), self._reset_rows)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, MPSCState]:
        obs, s = self._start(observation, state, episode_start)
        self._record(s, obs)
        rows = np.arange(len(obs))
        g, b_hat, ok, rms = self._fit(s, rows, self.forgetting, self.short_window)
        # Noisy magnetometer (judged from its own residuals): average over a longer memory instead.
        noisy = rms > self.noise_threshold_nT
        if noisy.any():
            g_l, b_l, ok_l, _ = self._fit(s, rows[noisy], self.long_forgetting, self.window)
            g[noisy], b_hat[noisy], ok[noisy] = g_l, b_l, ok_l
        probing = ~ok | (s.steps < 2 * self.probe_legs)
        phi, dist = self._direction(g, obs[:, 3:] - np.where(ok[:, None], b_hat, obs[:, :3]), s.inv_d)
        heading = self._probe_or_weave(s, probing, phi)
        step = np.where(~probing & (dist < 2 * self.step_km), self.near_step_km, self.step_km)
        return self._steer(s, heading, step), s


class MPSCOracle(OracleNavigator, MPSC):
    """MPSC with the true gradient and the true heading (privileged: reads the bound core)."""

    name = "mpsc-oracle"

    def __init__(self, **kwargs: Any) -> None:
        MPSC.__init__(self, **kwargs)
        OracleNavigator.__init__(self)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, MPSCState]:
        core = self.bound_core()
        obs, s = self._start(self.ned_observation(as_batch(observation, None)[0]), state, episode_start)
        g = core.true_gradients()
        phi, dist = self._direction(g, obs[:, 3:] - obs[:, :3], s.inv_d)
        s.heading = core.heading.copy()  # the true heading, so turns are exact
        step = np.where(dist < 2 * self.step_km, self.near_step_km, self.step_km)
        return self._steer(s, phi, step), s
