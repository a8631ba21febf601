"""Learned navigators behind the one ``predict`` interface, and their model cards.

A model is two files side by side: ``NAME.safetensors`` (weights and normalization statistics,
loaded without unpickling) and ``NAME.json``, its card (algorithm, policy inputs — a kind of
:mod:`geomagnav.inputs.kinds` —, env config, training run, measured SR/SPL and the command that
measured them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, check_same_sensor, observed_heading
from geomagnav.envs.sensor import SensorName, get_sensor
from geomagnav.inputs.kinds import InputOptions, InputState, input_kind

CARD_FORMAT = "geomagnav-model"


@dataclass
class FeatureState:
    """Memory of a :class:`LearnedNavigator`: its input kind's memory (last observation and action,
    the estimator's state), the policy's state and the policy's last inputs."""

    memory: InputState
    policy_state: Any
    inputs: np.ndarray | None = None


class LearnedNavigator(Navigator):
    """A trained policy (anything with SB3's ``predict``) fed the inputs it was trained on
    (:mod:`geomagnav.inputs.kinds`)."""

    def __init__(self, name: str, policy: Any, inputs: str | None = None, sensor: SensorName = "ned",
                 options: InputOptions | None = None) -> None:
        inputs = get_sensor(sensor).default_inputs if inputs is None else inputs
        self.kind = input_kind(inputs, sensor, options)
        self.name, self.policy, self.inputs, self.sensor = name, policy, inputs, sensor
        self.core: Any = None
        if self.kind.privileged:
            self.name = f"{name}-heading-oracle"

    def bind(self, core: Any) -> None:
        check_same_sensor(self, core.config.sensor)
        if self.kind.privileged:
            self.core = core

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, FeatureState]:
        obs, starts = as_batch(observation, episode_start)
        if isinstance(state, FeatureState):
            memory = state.memory.copy()  # the caller's state is never changed (the gated pair relies on it)
            policy_state = state.policy_state
        else:
            memory, policy_state = self.kind.start(len(obs)), None
            starts[:] = True
        heading = observed_heading(observation) if self.kind.reads_heading else self._true_heading()
        x = self.kind.step(memory, obs, memory.previous_action, starts, heading=heading)
        action, policy_state = self.policy.predict(x, policy_state, starts, deterministic=deterministic)
        action = np.asarray(action, dtype=np.float32).reshape(len(obs), 2)
        memory.previous_action = action.astype(np.float64)
        return action, FeatureState(memory, policy_state, x)

    def taken(self, state: Any, action: np.ndarray) -> Any:
        """``state`` with ``action`` (N, 2) as the move its dead reckoning and next inputs count."""
        if not isinstance(state, FeatureState):
            return state
        memory = state.memory.copy()
        memory.previous_action = np.asarray(action, dtype=np.float64).reshape(memory.previous_action.shape).copy()
        return FeatureState(memory, state.policy_state, state.inputs)

    def _true_heading(self) -> np.ndarray | None:
        if not self.kind.privileged:
            return None
        if self.core is None:
            raise RuntimeError(f"{self.name} reads the true heading: bind it to the core first")
        return self.core.heading
