"""Policy inputs a learned navigator computes from its own observations and actions.

A navigator sees its observations and its own past actions. The paper's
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
by the input kinds of :mod:`geomagnav.inputs.kinds`, in training and at evaluation alike.

``estimator-features`` (:data:`N_ESTIMATOR_INPUTS` = 35) are these 14 followed by the 21 outputs of
the navigator's own field estimator (:mod:`geomagnav.inputs.estimator`: dead reckoning in its own
frame and a local linear fit of the field, as the map-free MPSC does), computed by the same
input kinds. ``estimator-uncertainty`` (:data:`N_UNCERTAINTY_INPUTS` = 49) adds the estimator's 14
uncertainty features: where an unweighted fit puts the target and the error ellipse of that estimate.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from geomagnav.inputs.estimator import MAX_TURN_RAD, N_EST_FEATURES, N_UNCERTAINTY_FEATURES, STEP_KM

N_FEATURES = 14
N_ESTIMATOR_INPUTS = N_FEATURES + N_EST_FEATURES
N_UNCERTAINTY_INPUTS = N_FEATURES + N_UNCERTAINTY_FEATURES


def navigator_features(obs: np.ndarray, previous_obs: np.ndarray, previous_action: np.ndarray,
                       fresh: np.ndarray) -> np.ndarray:
    """Features (N, 14) float32 from obs (N, 6), the previous obs and action, and episode starts."""
    out = np.empty((len(obs), N_FEATURES), dtype=np.float32)
    # one compiled loop: the NumPy version (where, clip, concatenate) cost ~7 µs of a ~35 µs decision
    navigator_features_kernel(np.asarray(obs, dtype=np.float64), np.asarray(previous_obs, dtype=np.float64),
                              np.asarray(previous_action, dtype=np.float64), np.asarray(fresh, dtype=np.bool_), out)
    return out


@numba.njit(cache=True)
def navigator_features_kernel(obs, previous_obs, previous_action, fresh, out):  # pragma: no cover - compiled
    """:func:`navigator_features` into ``out`` (N, 14) float32, for other compiled kernels too."""
    for k in range(obs.shape[0]):
        for c in range(6):
            out[k, c] = obs[k, c]
        for c in range(3):
            out[k, 6 + c] = obs[k, 3 + c] - obs[k, c]
            out[k, 9 + c] = 0.0 if fresh[k] else obs[k, c] - previous_obs[k, c]
        for c in range(2):
            out[k, 12 + c] = 0.0 if fresh[k] else min(max(previous_action[k, c], -1.0), 1.0)


def check_estimator_kinematics(config: Any) -> None:
    """The estimator dead-reckons with the default kinematics; refuse an env that flies others."""
    if config is None:
        return
    if (tuple(config.step_km) != STEP_KM or abs(config.max_turn_rad - MAX_TURN_RAD) > 1e-12
            or config.turn_mode != "relative"):
        raise ValueError("estimator-features dead-reckon the default kinematics (relative turns of up to π, "
                         f"steps of {STEP_KM[0]:g}-{STEP_KM[1]:g} km); this env differs")
