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
is left behind (the gradient changes by ~30 % over the task lengths). The linearization error of a
constraint made at distance r from the target grows as r²·|∇G|/2 (~50 nT at 100 km), so the
filter uses the **trapezoid** rule instead of the tangent: constraint j takes the mean gradient
Ḡ_j = ½(G_j + G_now) of its own point and the vehicle's current one, exact to second order as the
vehicle closes in. Ḡ_j changes every step, so the state is not Λ itself but the forgotten sums
(w, Σ w p_j, Σ w G_j, …; :class:`FilterState`) from which Λ and η are rebuilt at the current
gradient in O(1):

    Λ = Σ_j w_j Ḡ_jᵀ R⁻¹ Ḡ_j,   η = Σ_j w_j Ḡ_jᵀ R⁻¹ (Ḡ_j p_j + B_t − B_j),   T̂ = Λ⁻¹ η,   w_j = λ^age.

R = diag(max(σ_i, 1 nT)²) from the core's noise model (privileged, like the rest). Under the
``strapdown`` sensor the reading is rotated back into NED with the true heading first; R then takes
the body-axis σ for NED ones (exact for equal σ, as the paper's 100 nT; approximate for RM3100's). Λ⁻¹ is the
estimate's covariance: long along the weak direction. The vehicle does not head for T̂ itself but
for T̂ moved back toward it along that major axis by up to ``margin`` σ: it meets the line through
the target across the weak direction short of the target and then runs along it (the success test
fires as it passes), instead of overshooting an uncertain estimate and turning back. Once it is within a few σ of that
line it **weaves** across it (±20°, switching every 4 steps): the success band is a few kilometres wide
across the weak direction, and a vehicle running along the line a σ off it would never cross the band.
It flies the shortest step: SPL counts kilometres, not steps, and 3 km steps give a third more
measurements per kilometre than 4 km ones.

| parameter | default | meaning |
|---|---|---|
| forgetting | 0.98 | λ with a noisy sensor (~50 steps of memory) |
| margin | 1.0 | pull-back of the aim point along the major axis, in σ |
| step_km | 3.0 | step length (the env's minimum) |
| linearization | trapezoid | Ḡ_j = ½(G_j + G_now); ``tangent``: Ḡ_j = G_j |
| weave_deg | 20 | end-game weave amplitude (0: none; never without noise, where the estimate is exact) |
| weave_period | 4 | steps on each side of the weave |
| weave_within_sigma | 3 | the weave starts within this many σ (minor axis) of the target's line |

The weave, on seeds 0 / 1 / 2 at 100 nT (SR / SPL %): none 95.3 / 73.2, 91.0 / 72.5, 96.0 / 69.6; ±20°
97.0 / 76.5, 94.0 / 77.4, 98.0 / 73.3 (on seed 0 ±10° 75.3, ±30° 74.6;
period 3: 74.4 on seed 2 with 2.7 % false successes).

The trapezoid rule and λ 0.98 were chosen at 100 nT on 300 tasks each of seeds 0, 1 and 2 (SR / SPL %):
tangent λ 0.96 92.3 / 69.7, 90.0 / 65.8, 92.3 / 66.4; trapezoid λ 0.98 95.3 / 73.2, 91.0 / 72.5,
96.0 / 69.6 (λ 0.97: 91.7 / 70.8 on seed 1, 94.3 / 69.0 on seed 2; λ 0.99: 94.3 / 72.6 on seed 0, 91.0 /
71.9 on seed 1; λ 0.985: 73.5 / 68.9 % SPL on seeds 1 / 2; with λ 0.98, margin 0.5 69.1 % on seed 1,
1.5 70.5 % on seed 2, 2 72.3 % on seed 1 with 2.3 % false successes). The tangent filter's
own defaults were first picked at 100 nT on the Table 2 tasks (seed 0: margin 0 gives 89.7 / 63.8 %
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

from geomagnav.agents.base import OracleNavigator, as_batch, heading_to_action, start_batch
from geomagnav.envs.core import NavCore
from geomagnav.envs.guidance import wrap_angles
from geomagnav.envs.sensor import magnetic_frame

SIGMA_FLOOR_NT = 1.0


LINEARIZATIONS = ("trapezoid", "tangent")


@dataclass
class FilterState:
    """Per-vehicle memory of :class:`FilterOracle` (N rows): forgotten sums over the past constraints j,
    enough to rebuild the information form at any current gradient (``w`` the weights λ^age)."""

    w: np.ndarray  # (N,) Σ w
    p: np.ndarray  # (N, 2) Σ w p_j, km
    db: np.ndarray  # (N, 3) Σ w (B_t − B_j), nT
    g: np.ndarray  # (N, 3, 2) Σ w G_j
    gp: np.ndarray  # (N, 3) Σ w G_j p_j
    gg: np.ndarray  # (N, 2, 2) Σ w G_jᵀ R⁻¹ G_j
    ggp: np.ndarray  # (N, 2) Σ w G_jᵀ R⁻¹ G_j p_j
    gdb: np.ndarray  # (N, 2) Σ w G_jᵀ R⁻¹ (B_t − B_j)
    gy: np.ndarray  # (N, 2) Σ w G_jᵀ R⁻¹ (G_j p_j + B_t − B_j): the tangent rule's η, summed as such (bit for bit)
    gpo: np.ndarray  # (N, 3, 2, 2) Σ w G_j[c, i] p_j[k]
    steps: np.ndarray  # (N,) constraints added since the episode started

    @classmethod
    def empty(cls, n: int) -> FilterState:
        return cls(np.zeros(n), np.zeros((n, 2)), np.zeros((n, 3)), np.zeros((n, 3, 2)), np.zeros((n, 3)),
                   np.zeros((n, 2, 2)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 3, 2, 2)),
                   np.zeros(n, int))

    def reset(self, rows: np.ndarray) -> None:
        for a in vars(self).values():
            a[rows] = 0

    def add(self, g: np.ndarray, r_inv: np.ndarray, lam: np.ndarray, pos: np.ndarray, db: np.ndarray) -> None:
        """Forget by ``lam`` (N,) and add the constraint of gradient ``g`` (N, 3, 2) at ``pos`` (N, 2)."""
        g_w = g * r_inv[:, :, None]
        for a in (self.w, self.p, self.db, self.g, self.gp, self.gg, self.ggp, self.gdb, self.gy, self.gpo):
            a *= lam.reshape((-1,) + (1,) * (a.ndim - 1))
        self.steps += 1
        self.w += 1.0
        self.p += pos
        self.db += db
        self.g += g
        gp = np.einsum("nci,ni->nc", g, pos)
        self.gp += gp
        gg = np.einsum("nci,ncj->nij", g_w, g)
        self.gg += gg
        self.gy += np.einsum("nci,nc->ni", g_w, gp + db)
        self.ggp += np.einsum("nij,nj->ni", gg, pos)
        self.gdb += np.einsum("nci,nc->ni", g_w, db)
        self.gpo += g[:, :, :, None] * pos[:, None, None, :]

    def information(self, g_now: np.ndarray, r_inv: np.ndarray, linearization: str) -> tuple[np.ndarray, np.ndarray]:
        """Λ (N, 2, 2) and η (N, 2) of the constraints Ḡ_j T ≈ Ḡ_j p_j + (B_t − B_j): Ḡ_j = G_j
        (``tangent``) or ½(G_j + G_now) (``trapezoid``, G_now (N, 3, 2) the current gradient)."""
        if linearization == "tangent":
            return self.gg, self.gy
        a = g_now * r_inv[:, :, None]  # R⁻¹ G_now
        cross = np.einsum("nci,ncj->nij", self.g, a)  # Σ w G_jᵀ R⁻¹ G_now
        now = np.einsum("nci,ncj->nij", a, g_now)  # G_nowᵀ R⁻¹ G_now
        info = 0.25 * (self.gg + cross + cross.transpose(0, 2, 1) + self.w[:, None, None] * now)
        vec = (0.25 * (self.ggp + np.einsum("nci,nc->ni", a, self.gp))
               + 0.25 * (np.einsum("nck,ncik->ni", a, self.gpo) + np.einsum("nij,nj->ni", now, self.p))
               + 0.5 * (self.gdb + np.einsum("nci,nc->ni", a, self.db)))
        return info, vec


def aim_short(d: np.ndarray, cov: np.ndarray, margin: float, step_km: float) -> np.ndarray:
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
                db: np.ndarray, margin: float, step_km: float, linearization: str = "trapezoid") -> np.ndarray:
    """Add one constraint per vehicle to ``s`` and return the displacement (N, 2) km to steer by.

    ``g`` (N, 3, 2) nT/km is the gradient at ``pos`` (N, 2) km, ``db`` = B_t − B (N, 3) nT, ``r_inv``
    (N, 3) the inverse noise variances, ``lam`` (N,) the forgetting. A vehicle without a full-rank
    information yet (a zero gradient) is told to go nowhere (zero displacement).
    """
    s.add(g, r_inv, lam, pos, db)
    d, cov = estimate(s, g, r_inv, pos, linearization)
    return aim_short(d, cov, margin, step_km)


def estimate(s: FilterState, g: np.ndarray, r_inv: np.ndarray, pos: np.ndarray,
             linearization: str) -> tuple[np.ndarray, np.ndarray]:
    """The estimated displacement T̂ − p (N, 2) km and its covariance (N, 2, 2) km² at the current
    gradient ``g``; zero displacement (and unit covariance) for a vehicle without full-rank information."""
    info, vec = s.information(g, r_inv, linearization)
    ready = np.linalg.det(info) > 0.0
    cov = np.linalg.inv(np.where(ready[:, None, None], info, np.eye(2)))
    return np.where(ready[:, None], np.einsum("nij,nj->ni", cov, vec) - pos, 0.0), cov


def weave_offset(d: np.ndarray, cov: np.ndarray, steps: np.ndarray, weave_rad: float, period: int,
                 within_sigma: float) -> np.ndarray:
    """Heading offset (N,) rad of the end game: ±``weave_rad``, switching every ``period`` steps, once the
    vehicle is within ``within_sigma`` σ of the target's line across the weak direction (its offset
    along the estimate's minor axis), else 0. Running along that line a σ or so off it, the vehicle
    would never cross the narrow success band; weaving across it, it does."""
    var, axes = np.linalg.eigh(cov)  # ascending: the first axis is the minor one
    across = np.abs(np.einsum("ni,ni->n", axes[:, :, 0], d))
    near = across < within_sigma * np.sqrt(np.maximum(var[:, 0], 0.0))
    sign = np.where((steps // period) % 2 == 0, 1.0, -1.0)
    return np.where(near, sign * weave_rad, 0.0)


def magnetic_gradient(core: NavCore) -> np.ndarray:
    """The true ∂(H, 0, Z)/∂(n, e) (N, 3, 2) nT/km at the core's vehicles, ∇H = (X ∇X + Y ∇Y) / H."""
    g, b = core.true_gradients(), core.true_field()
    h = np.maximum(np.hypot(b[:, 0], b[:, 1]), 1.0)  # nT; H > 1,000 nT wherever |lat| <= 70°
    g_h = (b[:, 0, None] * g[:, 0] + b[:, 1, None] * g[:, 1]) / h[:, None]
    return np.stack([g_h, np.zeros_like(g_h), g[:, 2]], axis=1)


class FilterOracle(OracleNavigator):
    """Heads for a least-squares estimate of the target built from the true local gradient."""

    name = "filter-oracle"

    def __init__(self, forgetting: float = 0.98, margin: float = 1.0, step_km: float = 3.0,
                 linearization: str = "trapezoid", weave_deg: float = 20.0, weave_period: int = 4,
                 weave_within_sigma: float = 3.0) -> None:
        super().__init__()
        if not 0.0 <= forgetting < 1.0:
            raise ValueError(f"forgetting must be in [0, 1), got {forgetting}")
        if linearization not in LINEARIZATIONS:
            raise ValueError(f"linearization must be one of {', '.join(LINEARIZATIONS)}, got {linearization!r}")
        self.forgetting, self.margin, self.step_km = forgetting, margin, step_km
        self.linearization = linearization
        self.weave_rad, self.weave_period = np.radians(weave_deg), weave_period
        self.weave_within_sigma = weave_within_sigma

    def gradient(self, core: NavCore) -> np.ndarray:
        """∂(X, Y, Z)/∂(n, e) (N, 3, 2) in nT/km that the filter uses: the true one at the vehicle
        (``experiments.weak_axis_check`` substitutes others)."""
        return core.true_gradients()

    def _reset_rows(self, s: FilterState, obs: np.ndarray, rows: np.ndarray) -> None:
        s.reset(rows)

    def noise_weights(self, core: NavCore) -> tuple[np.ndarray, np.ndarray]:
        """The forgetting λ (N,) — 0 for a vehicle without noise: only its latest constraint counts — and
        the inverse noise variances R⁻¹ (N, 3) from the core's noise model (privileged)."""
        sigma = np.asarray(core.config.noise.sigma_nT, float)[None, :] * core.noise_scale[:, None]
        lam = np.where(sigma.max(axis=1) > 0.0, self.forgetting, 0.0)
        return lam, 1.0 / np.maximum(sigma, SIGMA_FLOOR_NT) ** 2

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, FilterState]:
        core = self.bound_core()
        obs, s = start_batch(self.ned_observation(as_batch(observation, None)[0]), state, episode_start,
                             FilterState, FilterState.empty, self._reset_rows)
        lam, r_inv = self.noise_weights(core)
        g = self.gradient(core)
        s.add(g, r_inv, lam, core.pos, obs[:, 3:] - obs[:, :3])
        d, cov = estimate(s, g, r_inv, core.pos, self.linearization)
        aim = aim_short(d, cov, self.margin, self.step_km)
        heading = np.arctan2(aim[:, 1], aim[:, 0])
        if self.weave_rad > 0.0:  # noise-free the estimate is exact: nothing to weave across
            offset = weave_offset(d, cov, s.steps, self.weave_rad, self.weave_period, self.weave_within_sigma)
            heading = heading + np.where(lam > 0.0, offset, 0.0)
        turn = wrap_angles(heading - core.heading)
        return heading_to_action(turn, np.full(len(obs), self.step_km)), s


class MagneticFilterOracle(FilterOracle):
    """``magnetic-filter-oracle``: the filter of ``filter-oracle`` on H = |B_horizontal| and Z alone, with their true
    gradients and the true heading — none of the declination's.

    That is what a map-free strapdown navigator can locate its target with (docs/navigators.md, under
    the strapdown sensor): a teacher whose moves such a student can follow, where ``filter-oracle``
    also steers by the declination's gradient, which the student cannot sense. The reading and the
    target become (H, 0, Z) and (H_t, 0, Z_t); ∇H = (X ∇X + Y ∇Y) / H from the true field at the vehicle.
    """

    name = "magnetic-filter-oracle"

    def gradient(self, core: NavCore) -> np.ndarray:
        return magnetic_gradient(core)

    def ned_observation(self, obs: np.ndarray) -> np.ndarray:
        return magnetic_frame(super().ned_observation(obs))  # (H, Z) are the same in NED and body axes
