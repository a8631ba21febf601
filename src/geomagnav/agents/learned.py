"""Learned navigators behind the one ``predict`` interface, and their model cards.

A model is two files side by side: ``NAME.safetensors`` (weights and normalization statistics,
loaded without unpickling) and ``NAME.json``, its card (algorithm, policy inputs, env config,
training run, measured SR/SPL and the command that measured them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, check_same_sensor
from geomagnav.envs.sensor import Sensor
from geomagnav.inputs.estimator import empty_state, estimator_step, heading_features
from geomagnav.inputs.features import N_ESTIMATOR_INPUTS, N_FEATURES, N_UNCERTAINTY_INPUTS, navigator_features

CARD_FORMAT = "geomagnav-model"
INPUTS = {"observation": 6, "navigator-features": N_FEATURES, "estimator-features": N_ESTIMATOR_INPUTS,
          "estimator-uncertainty": N_UNCERTAINTY_INPUTS,
          "estimator-uncertainty-heading-oracle": N_UNCERTAINTY_INPUTS + 2}
ESTIMATOR_INPUTS = ("estimator-features", "estimator-uncertainty",
                    "estimator-uncertainty-heading-oracle")  # inputs that run the field estimator
PRIVILEGED_INPUTS = ("estimator-uncertainty-heading-oracle",)
"""Inputs that read the truth: + the vehicle's true heading (a compass the literal NED reading lacks),
for analysis only; their navigators are named ``NAME-heading-oracle`` and must be bound to the core."""


def check_inputs_for_sensor(inputs: str, sensor: str) -> None:
    """ValueError (one line) for policy inputs that cannot read ``sensor``: the field estimator
    dead-reckons a fit of NED readings, which a strapdown magnetometer does not give."""
    if sensor != "ned" and inputs in ESTIMATOR_INPUTS:
        raise ValueError(f"policy inputs {inputs!r} run the field estimator, which fits NED readings; "
                         f"under the {sensor} sensor use --inputs observation or navigator-features")


@dataclass
class FeatureState:
    """Memory of a :class:`LearnedNavigator`: its last observation and action, the policy's state,
    with estimator inputs the estimator's state (:mod:`geomagnav.inputs.estimator`), and the policy's
    last inputs."""

    previous_obs: np.ndarray
    previous_action: np.ndarray
    policy_state: Any
    estimator: np.ndarray | None = None
    inputs: np.ndarray | None = None


class LearnedNavigator(Navigator):
    """A trained policy (anything with SB3's ``predict``) fed the inputs it was trained on."""

    def __init__(self, name: str, policy: Any, inputs: str = "navigator-features", sensor: Sensor = "ned") -> None:
        if inputs not in INPUTS:
            raise ValueError(f"unknown policy inputs {inputs!r}; expected one of {', '.join(INPUTS)}")
        check_inputs_for_sensor(inputs, sensor)
        self.name, self.policy, self.inputs, self.sensor = name, policy, inputs, sensor
        self.core: Any = None
        if inputs in PRIVILEGED_INPUTS:
            self.name = f"{name}-heading-oracle"

    def bind(self, core: Any) -> None:
        check_same_sensor(self, core.config.sensor)
        if self.inputs in PRIVILEGED_INPUTS:
            self.core = core

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, FeatureState]:
        obs, starts = as_batch(observation, episode_start)
        if not isinstance(state, FeatureState):
            state = FeatureState(obs.copy(), np.zeros((len(obs), 2)), None)
            starts[:] = True
        x = obs if self.inputs == "observation" else navigator_features(
            obs, state.previous_obs, state.previous_action, starts)
        estimator = None
        if self.inputs in ESTIMATOR_INPUTS:
            estimator = empty_state(len(obs)) if state.estimator is None else state.estimator.copy()
            est = estimator_step(estimator, obs, state.previous_action, starts,
                                 uncertainty=self.inputs != "estimator-features",
                                 initial_heading=self._true_heading())
            x = np.concatenate([x, est] + ([heading_features(estimator)] if self.core is not None else []), axis=1)
        x = x.astype(np.float32)
        action, policy_state = self.policy.predict(x, state.policy_state, starts, deterministic=deterministic)
        action = np.asarray(action, dtype=np.float32).reshape(len(obs), 2)
        return action, FeatureState(obs.copy(), action.astype(np.float64), policy_state, estimator, x)

    def _true_heading(self) -> np.ndarray | None:
        if self.inputs not in PRIVILEGED_INPUTS:
            return None
        if self.core is None:
            raise RuntimeError(f"{self.name} reads the true heading: bind it to the core first")
        return self.core.heading
