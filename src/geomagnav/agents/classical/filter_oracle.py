"""``filter-oracle``: a least-squares filter of the target position with the true local gradient.

A privileged reference for the noisy half of Table 2: what a navigator that *knows* the local
gradient and its own position and heading can get out of noisy measurements, so that learned and
map-free navigators can be read against it (``mpsc-oracle`` uses the same truth but trusts every
single measurement, which under 100 nT noise points ~300 km off along the weak direction).

**The filter.** Near the vehicle at p the field is linear, B(T) ≈ B(p) + G(p)(T − p), and the
target signature B_t = B(T) is exact, so one measurement B_j = B(p_j) + ε_j gives a linear
constraint on the target position T (plane km):

    G_j T ≈ G_j p_j + (B_t − B_j),     ε_j ~ N(0, diag σ²).

The filter keeps the information form of the weighted least-squares solution over the past
constraints, with forgetting λ per step because each constraint is a linearization at a point that
is left behind (the gradient changes by ~30 % over the task lengths):

    Λ_j = λ Λ_{j−1} + G_jᵀ R⁻¹ G_j,   η_j = λ η_{j−1} + G_jᵀ R⁻¹ (G_j p_j + B_t − B_j),   T̂_j = Λ_j⁻¹ η_j,

R = diag(max(σ_i, 1 nT)²) from the core's noise model (privileged, like the rest). Λ⁻¹ is the
estimate's covariance: long along the weak direction. The vehicle does not head for T̂ itself but
for T̂ moved back toward it along that major axis by up to ``margin`` σ: it meets the line through
the target across the weak direction short of the target and then runs along it (the success test
fires as it passes), instead of overshooting an uncertain estimate and turning back. It flies the
shortest step: SPL counts kilometres, not steps, and 3 km steps give a third more measurements per
kilometre than 4 km ones.

| parameter | default | meaning |
|---|---|---|
| forgetting | 0.96 | λ with a noisy sensor (~25 steps of memory) |
| margin | 1.0 | pull-back of the aim point along the major axis, in σ |
| step_km | 3.0 | step length (the env's minimum) |

The defaults were first picked at 100 nT on the Table 2 tasks (seed 0: margin 0 gives 89.7 / 63.8 %
SR / SPL, 4 km steps 94.3 / 64.1 %, the defaults 92.3 / 69.7 %) and then checked on 300 tasks of seed 1:
λ 0.95 / 0.96 / 0.97 / 0.98 with margin 1: 91.3 / 67.6, 90.0 / 65.8, 91.0 / 65.5, 92.0 / 63.5; margin
0.5 / 1.5 with λ 0.96: 90.0 / 66.0, 90.7 / 65.5 — λ 0.95 is 1.8 points better there, within sampling
noise, and the defaults stayed. A reference, not a tuned result.

Without noise (σ = 0) only the latest constraint is used (λ = 0): then T̂ is the unweighted
least-squares MPSC displacement with the true gradient. Measured on the Table 2 task set
(`geomagnav evaluate --agent filter-oracle --tasks 300 --seed 0 --noise none|100`): see
``docs/navigators.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import OracleNavigator, heading_to_action, start_batch
from geomagnav.envs.core import NavCore
from geomagnav.envs.guidance import wrap_angles

SIGMA_FLOOR_NT = 1.0


@dataclass
class FilterState:
    """Per-vehicle memory of :class:`FilterOracle` (N rows)."""

    information: np.ndarray  # (N, 2, 2) Λ, km⁻² (in units of R)
    vector: np.ndarray  # (N, 2) η

    @classmethod
    def empty(cls, n: int) -> FilterState:
        return cls(np.zeros((n, 2, 2)), np.zeros((n, 2)))


def _aim_short(d: np.ndarray, cov: np.ndarray, margin: float, step_km: float) -> np.ndarray:
    """The displacement (N, 2) to steer by: the estimate ``d`` moved back toward the vehicle along the
    major axis of ``cov`` by up to ``margin`` σ, so the vehicle meets the target's line first."""
    var, axes = np.linalg.eigh(cov)  # ascending: the last axis is the major one
    u = axes[:, :, 1]
    along = np.einsum("ni,ni->n", u, d)
    back = np.sign(along) * np.minimum(np.abs(along), margin * np.sqrt(np.maximum(var[:, 1], 0.0)))
    aim = d - back[:, None] * u
    # on that line already: go along it toward the estimate
    return np.where((np.hypot(aim[:, 0], aim[:, 1]) < step_km)[:, None], d, aim)


def filter_step(s: FilterState, g: np.ndarray, r_inv: np.ndarray, lam: np.ndarray, pos: np.ndarray,
                db: np.ndarray, margin: float, step_km: float) -> np.ndarray:
    """Add one constraint per vehicle to ``s`` and return the displacement (N, 2) km to steer by.

    ``g`` (N, 3, 2) nT/km is the gradient at ``pos`` (N, 2) km, ``db`` = B_t − B (N, 3) nT, ``r_inv``
    (N, 3) the inverse noise variances, ``lam`` (N,) the forgetting. A vehicle without a full-rank
    information yet (a zero gradient) is told to go nowhere (zero displacement).
    """
    g_w = g * r_inv[:, :, None]
    y = np.einsum("nci,ni->nc", g, pos) + db
    s.information = lam[:, None, None] * s.information + np.einsum("nci,ncj->nij", g_w, g)
    s.vector = lam[:, None] * s.vector + np.einsum("nci,nc->ni", g_w, y)
    ready = np.linalg.det(s.information) > 0.0
    cov = np.linalg.inv(np.where(ready[:, None, None], s.information, np.eye(2)))
    d = np.where(ready[:, None], np.einsum("nij,nj->ni", cov, s.vector) - pos, 0.0)
    return _aim_short(d, cov, margin, step_km)


class FilterOracle(OracleNavigator):
    """Heads for a least-squares estimate of the target built from the true local gradient."""

    name = "filter-oracle"

    def __init__(self, forgetting: float = 0.96, margin: float = 1.0, step_km: float = 3.0) -> None:
        super().__init__()
        if not 0.0 <= forgetting < 1.0:
            raise ValueError(f"forgetting must be in [0, 1), got {forgetting}")
        self.forgetting, self.margin, self.step_km = forgetting, margin, step_km

    def gradient(self, core: NavCore) -> np.ndarray:
        """∂(X, Y, Z)/∂(n, e) (N, 3, 2) in nT/km that the filter uses: the true one at the vehicle
        (``experiments.weak_axis_check`` substitutes others)."""
        return core.grid.gradients(core.pos[:, 0], core.pos[:, 1])

    def _reset_rows(self, s: FilterState, obs: np.ndarray, rows: np.ndarray) -> None:
        s.information[rows], s.vector[rows] = 0.0, 0.0

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, FilterState]:
        core = self.bound_core()
        obs, s = start_batch(observation, state, episode_start, FilterState, FilterState.empty, self._reset_rows)
        sigma = np.asarray(core.config.noise.sigma_nT, float)[None, :] * core.noise_scale[:, None]
        lam = np.where(sigma.max(axis=1) > 0.0, self.forgetting, 0.0)
        r_inv = 1.0 / np.maximum(sigma, SIGMA_FLOOR_NT) ** 2  # (N, 3)
        aim = filter_step(s, self.gradient(core), r_inv, lam, core.pos, obs[:, 3:] - obs[:, :3], self.margin,
                          self.step_km)
        turn = wrap_angles(np.arctan2(aim[:, 1], aim[:, 0]) - core.heading)
        return heading_to_action(turn, np.full(len(obs), self.step_km)), s
