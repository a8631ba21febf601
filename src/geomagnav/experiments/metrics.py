"""Navigation metrics of paper section 4.4, computed the same way for every navigator.

All inputs are plane quantities (km, radians, clockwise-from-north headings). An episode is a
trajectory of T+1 points (start, then one point per step) with its target and outcome.

| metric | definition |
|---|---|
| SR | successes / K |
| SPL | (1/K) Σ S_i · L*_i / max(L_i, L*_i); L* straight distance, L path length |
| smoothness MSE / MAE | of the N−2 second differences Δ²θ_i = wrap(Δθ_{i+1} − Δθ_i) of the segment |
| | directions θ_i, Δθ_i = wrap(θ_{i+1} − θ_i); per episode, then averaged over episodes |
| heading MSE / MAE | of wrap(θ_i − bearing from segment i's start to the target); per episode, averaged |
| false-success rate | declared successes ending farther than max(10 km, 5 % of L*) from the target, / K |
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from geomagnav.envs.guidance import wrap_angles as wrap

FALSE_SUCCESS_MIN_KM = 10.0
FALSE_SUCCESS_FRACTION = 0.05


def segment_headings(traj: np.ndarray) -> np.ndarray:
    """Direction of each segment of a trajectory (T+1, 2) of (n, e) km: radians from north."""
    d = np.diff(np.asarray(traj, dtype=float), axis=0)
    return np.arctan2(d[:, 1], d[:, 0])


def smoothness_errors(traj: np.ndarray) -> np.ndarray:
    """Second differences of the segment directions (wrapped at each difference), radians."""
    theta = segment_headings(traj)
    return wrap(np.diff(wrap(np.diff(theta))))


def heading_errors(traj: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Each segment's direction minus the bearing to the target from the segment's start, wrapped."""
    traj = np.asarray(traj, dtype=float)
    to_target = np.asarray(target, dtype=float) - traj[:-1]
    bearing = np.arctan2(to_target[:, 1], to_target[:, 0])
    return wrap(segment_headings(traj) - bearing)


def is_false_success(success: bool, final_error_km: float, straight_km: float) -> bool:
    return bool(success) and final_error_km > max(FALSE_SUCCESS_MIN_KM, FALSE_SUCCESS_FRACTION * straight_km)


@dataclass(frozen=True)
class Episode:
    """One finished episode on the plane (km)."""

    trajectory: np.ndarray  # (T+1, 2) n, e
    target: np.ndarray  # (2,)
    success: bool

    @property
    def steps(self) -> int:
        return len(self.trajectory) - 1

    @property
    def path_km(self) -> float:
        return float(np.hypot(*np.diff(self.trajectory, axis=0).T).sum())

    @property
    def straight_km(self) -> float:
        return float(np.hypot(*(self.target - self.trajectory[0])))

    @property
    def flown_km(self) -> np.ndarray:
        """(T+1,) path flown up to each point of the trajectory."""
        return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.trajectory, axis=0).T))])

    @property
    def distance_km(self) -> np.ndarray:
        """(T+1,) true distance to the target at each point of the trajectory."""
        return np.hypot(*(self.trajectory - self.target).T)

    @property
    def final_error_km(self) -> float:
        return float(np.hypot(*(self.target - self.trajectory[-1])))

    @property
    def spl(self) -> float:
        """This episode's term of SPL: S · L* / max(L, L*)."""
        straight = self.straight_km
        return float(self.success) * straight / max(self.path_km, straight)


def _mean_of(values: Sequence[np.ndarray], fn: str) -> float:
    """Mean over episodes of each episode's MSE or MAE (episodes with no values are skipped)."""
    per_episode = [float(np.mean(v**2) if fn == "mse" else np.mean(np.abs(v))) for v in values if len(v)]
    return float(np.mean(per_episode)) if per_episode else math.nan


def summarize(episodes: Sequence[Episode], decision_times_s: Sequence[float] = ()) -> dict[str, float]:
    """The metrics of the table above over a list of episodes."""
    if not episodes:
        raise ValueError("no episodes to summarize")
    k = len(episodes)
    success = np.array([e.success for e in episodes])
    straight = np.array([e.straight_km for e in episodes])
    path = np.array([e.path_km for e in episodes])
    final = np.array([e.final_error_km for e in episodes])
    spl_terms = np.array([e.spl for e in episodes])
    smooth = [smoothness_errors(e.trajectory) for e in episodes]
    heading = [heading_errors(e.trajectory, e.target) for e in episodes]
    false = [is_false_success(s, f, d) for s, f, d in zip(success, final, straight, strict=True)]
    return {
        "n_tasks": k,
        "sr": float(success.mean()),
        "spl": float(spl_terms.sum() / k),
        "false_success_rate": float(np.sum(false) / k),
        "smoothness_mse": _mean_of(smooth, "mse"),
        "smoothness_mae": _mean_of(smooth, "mae"),
        "heading_mse": _mean_of(heading, "mse"),
        "heading_mae": _mean_of(heading, "mae"),
        "final_error_km_median": float(np.median(final)),
        "path_km_mean": float(path.mean()),
        "steps_mean": float(np.mean([e.steps for e in episodes])),
        "decision_time_s_median": float(np.median(decision_times_s)) if len(decision_times_s) else math.nan,
    }
