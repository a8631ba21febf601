"""Policy inputs a learned navigator computes from its own observations and actions.

A navigator sees its observations and its own past actions (SPEC section 5). The paper's
observation is [X_j, Y_j, Z_j, X_t, Y_t, Z_t]; after normalization by the running statistics of a
whole region (σ ~ 2,000 nT), the change of the field over one 4 km step (~30 nT in X, ~3 nT in Y)
is a few thousandths — too small for a network to use, yet it is the only clue to the vehicle's
own heading in the paper's literal reading (NED measurement, relative turns). So the navigator
also feeds itself, computed from what it has seen and done:

| features | meaning | unit |
|---|---|---|
| 0–5 | the env's observation | nT |
| 6–8 | B_t − B_j: what is left to converge | nT |
| 9–11 | B_j − B_{j−1}: the field change of the last move (zero at a start) | nT |
| 12–13 | the previous action, clipped to [-1, 1] (zero at a start) | — |

The env's observation stays the paper's six numbers; the features are added on the policy side,
by :class:`FeatureEnv` in training and by the navigator itself at evaluation.

``estimator-features`` (:data:`N_ESTIMATOR_INPUTS` = 35) are these 14 followed by the 21 outputs of
the navigator's own field estimator (:mod:`geomagnav.inputs.estimator`: dead reckoning in its own
frame and a local linear fit of the field, as the map-free MPSC does), computed by
:class:`EstimatorFeatureEnv` in training and by the navigator at evaluation. ``estimator-uncertainty``
(:data:`N_UNCERTAINTY_INPUTS` = 49) adds the estimator's 14 uncertainty features: where an unweighted
fit puts the target and the error ellipse of that estimate.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from geomagnav.envs.protocol import BatchedEnv
from geomagnav.inputs.estimator import (
    MAX_TURN_RAD,
    N_EST_FEATURES,
    N_UNCERTAINTY_FEATURES,
    STEP_KM,
    empty_state,
    estimator_step,
    heading_features,
)

N_FEATURES = 14
N_ESTIMATOR_INPUTS = N_FEATURES + N_EST_FEATURES
N_UNCERTAINTY_INPUTS = N_FEATURES + N_UNCERTAINTY_FEATURES


def navigator_features(obs: np.ndarray, previous_obs: np.ndarray, previous_action: np.ndarray,
                       fresh: np.ndarray) -> np.ndarray:
    """Features (N, 14) float32 from obs (N, 6), the previous obs and action, and episode starts."""
    out = np.empty((len(obs), N_FEATURES), dtype=np.float32)
    # one compiled loop: the NumPy version (where, clip, concatenate) cost ~7 µs of a ~35 µs decision
    _navigator_features(np.asarray(obs, dtype=np.float64), np.asarray(previous_obs, dtype=np.float64),
                        np.asarray(previous_action, dtype=np.float64), np.asarray(fresh, dtype=np.bool_), out)
    return out


@numba.njit(cache=True)
def _navigator_features(obs, previous_obs, previous_action, fresh, out):  # pragma: no cover - compiled
    for k in range(obs.shape[0]):
        for c in range(6):
            out[k, c] = obs[k, c]
        for c in range(3):
            out[k, 6 + c] = obs[k, 3 + c] - obs[k, c]
            out[k, 9 + c] = 0.0 if fresh[k] else obs[k, c] - previous_obs[k, c]
        for c in range(2):
            out[k, 12 + c] = 0.0 if fresh[k] else min(max(previous_action[k, c], -1.0), 1.0)


class FeatureEnv:
    """A :class:`BatchedEnv` whose observation is :func:`navigator_features` of the wrapped one."""

    def __init__(self, env: BatchedEnv) -> None:
        self.env = env
        self.num_envs = env.num_envs
        self.obs_dim = N_FEATURES
        self.act_dim = env.act_dim
        self._obs = np.zeros((env.num_envs, env.obs_dim))
        self._action = np.zeros((env.num_envs, env.act_dim))

    def reset(self, seed: int | None = None) -> np.ndarray:
        self._obs = np.asarray(self.env.reset(seed=seed), dtype=np.float64)
        fresh = np.ones(self.num_envs, dtype=bool)
        return navigator_features(self._obs, self._obs, self._action, fresh)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        taken = np.asarray(actions, dtype=np.float64)
        not_fresh = np.zeros(self.num_envs, dtype=bool)
        info = dict(info)
        info["final_obs"] = navigator_features(info["final_obs"], self._obs, taken, not_fresh)
        done = terminated | truncated
        features = navigator_features(obs, self._obs, taken, done)
        self._obs, self._action = np.asarray(obs, dtype=np.float64), taken
        return features, reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        return {"env": self.env.get_state(), "obs": self._obs.copy(), "action": self._action.copy()}

    def set_state(self, saved: dict[str, Any]) -> None:
        self.env.set_state(saved["env"])
        self._obs, self._action = np.array(saved["obs"], dtype=np.float64), np.array(saved["action"], dtype=np.float64)

    def __getattr__(self, name: str) -> Any:  # the wrapped env's other attributes (core state, config)
        return getattr(self.env, name)


def check_estimator_kinematics(config: Any) -> None:
    """The estimator dead-reckons with the default kinematics; refuse an env that flies others."""
    if config is None:
        return
    if (tuple(config.step_km) != STEP_KM or abs(config.max_turn_rad - MAX_TURN_RAD) > 1e-12
            or config.turn_mode != "relative"):
        raise ValueError("estimator-features dead-reckon the default kinematics (relative turns of up to π, "
                         f"steps of {STEP_KM[0]:g}-{STEP_KM[1]:g} km); this env differs")


class EstimatorFeatureEnv(FeatureEnv):
    """A :class:`BatchedEnv` whose observation is the 14 navigator features and the estimator's 21
    (with ``uncertainty``: 35; with ``heading_oracle`` 2 more: cos, sin of the vehicle's true heading,
    read from the core — privileged, for the ``-heading-oracle`` inputs only)."""

    def __init__(self, env: BatchedEnv, uncertainty: bool = False, heading_oracle: bool = False) -> None:
        check_estimator_kinematics(getattr(env, "config", None))
        super().__init__(env)
        self.uncertainty, self.heading_oracle = uncertainty, heading_oracle
        self.obs_dim = (N_UNCERTAINTY_INPUTS if uncertainty else N_ESTIMATOR_INPUTS) + 2 * heading_oracle
        self._est = empty_state(env.num_envs)

    def _estimate(self, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray, active: np.ndarray | None = None,
                  out: np.ndarray | None = None) -> np.ndarray:
        est = estimator_step(self._est, obs, action, fresh, active=active, out=out, uncertainty=self.uncertainty,
                             initial_heading=self.env.heading if self.heading_oracle else None)  # the core's truth
        return np.concatenate([est, heading_features(self._est)], axis=1) if self.heading_oracle else est

    def reset(self, seed: int | None = None) -> np.ndarray:
        self._obs = np.asarray(self.env.reset(seed=seed), dtype=np.float64)
        self._action = np.zeros((self.num_envs, self.act_dim))
        self._est = empty_state(self.num_envs)
        fresh = np.ones(self.num_envs, dtype=bool)
        est = self._estimate(self._obs, self._action, fresh)
        return np.concatenate([navigator_features(self._obs, self._obs, self._action, fresh), est],
                              axis=1).astype(np.float32)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        taken = np.asarray(actions, dtype=np.float64)
        obs64 = np.asarray(obs, dtype=np.float64)
        final = np.asarray(info["final_obs"], dtype=np.float64)
        n = self.num_envs
        not_fresh, done = np.zeros(n, dtype=bool), terminated | truncated
        est_final = self._estimate(final, taken, not_fresh)
        info = dict(info)
        info["final_obs"] = np.concatenate([navigator_features(final, self._obs, taken, not_fresh), est_final],
                                           axis=1).astype(np.float32)
        est = est_final.copy()
        if done.any():  # the restarted vehicles begin a new estimate at their new first observation
            width = est.shape[1] - 2 * self.heading_oracle
            restarted = np.ascontiguousarray(est[:, :width])
            est = self._estimate(obs64, taken, done, active=done, out=restarted)
        features = np.concatenate([navigator_features(obs64, self._obs, taken, done), est], axis=1)
        self._obs, self._action = obs64, taken
        return features.astype(np.float32), reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        return {**super().get_state(), "estimator": self._est.copy()}

    def set_state(self, saved: dict[str, Any]) -> None:
        super().set_state(saved)
        self._est = np.array(saved["estimator"], dtype=np.float64)
