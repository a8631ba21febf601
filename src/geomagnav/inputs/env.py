"""The batched env a policy trains on: the core's observations turned into one kind's inputs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from geomagnav.envs.protocol import BatchedEnv
from geomagnav.inputs.features import check_estimator_kinematics
from geomagnav.inputs.kinds import InputKind, InputState, input_kind


class InputEnv:
    """A :class:`BatchedEnv` whose observation is ``kind``'s inputs (:meth:`InputKind.step`) of the
    wrapped one's; ``info["final_obs"]`` likewise (the inputs at a finished episode's last step).
    Privileged kinds read the wrapped core's true heading.

    ``twin``: a second memory of the same kind is fed ``twin(reading)`` for every reading, with the same
    moves and episode starts; :attr:`twin_inputs` are its inputs where the observation is the first's (how
    far a change of the readings, such as one unit of rounding, moves the inputs). It is not part of
    :meth:`get_state`: a restored env starts it again at the next reset."""

    def __init__(self, env: BatchedEnv, kind: InputKind | str,
                 twin: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        sensor = getattr(getattr(env, "config", None), "sensor", None)
        name, options = (kind, None) if isinstance(kind, str) else (kind.name, kind.options)
        self.kind = input_kind(name, sensor, options)
        if self.kind.needs_estimator:
            check_estimator_kinematics(getattr(env, "config", None))
        self.env = env
        self.num_envs = env.num_envs
        self.obs_dim = self.kind.width
        self.act_dim = env.act_dim
        self._memory = self.kind.start(env.num_envs)
        self.twin = twin
        self._twin_memory = self.kind.start(env.num_envs)
        self.twin_inputs: np.ndarray | None = None
        """The twin's inputs at the last reset or step (None without a twin)."""

    def _heading(self) -> np.ndarray | None:
        return self.env.heading if self.kind.privileged else None  # type: ignore[attr-defined]

    def reset(self, seed: int | None = None) -> np.ndarray:
        obs = self.env.reset(seed=seed)
        self._memory = self.kind.start(self.num_envs)
        fresh = np.ones(self.num_envs, dtype=bool)
        if self.twin is not None:
            self._twin_memory = self.kind.start(self.num_envs)
            self.twin_inputs = self.kind.step(self._twin_memory, self.twin(obs), self._twin_memory.previous_action,
                                              fresh, heading=self._heading())
        return self.kind.step(self._memory, obs, self._memory.previous_action, fresh, heading=self._heading())

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        if self.twin is not None:
            self.twin_inputs = self._take(self._twin_memory, self.twin(info["final_obs"]), self.twin(obs), actions,
                                          done)[1]
        final, inputs = self._take(self._memory, info["final_obs"], obs, actions, done)
        return inputs, reward, terminated, truncated, {**info, "final_obs": final}

    def _take(self, memory: InputState, final_obs: np.ndarray, obs: np.ndarray, actions: np.ndarray,
              done: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``memory``'s inputs at the step's last readings ``final_obs`` and after it. Every vehicle first takes
        in its last reading of the step (for an ended episode its final one, which the trainer bootstraps
        from); the restarted ones then begin afresh on ``obs``."""
        final = self.kind.step(memory, final_obs, actions, np.zeros(self.num_envs, dtype=bool),
                               heading=self._heading())
        if not done.any():
            return final, final
        inputs = final.copy()
        inputs[done] = self.kind.step(memory, obs, actions, done, active=done, heading=self._heading())[done]
        return final, inputs

    def get_state(self) -> dict[str, Any]:
        m = self._memory
        return {"env": self.env.get_state(), "obs": m.previous_obs.copy(), "action": m.previous_action.copy(),
                **({} if m.estimator is None else {"estimator": m.estimator.copy()})}

    def set_state(self, saved: dict[str, Any]) -> None:
        self.env.set_state(saved["env"])
        estimator = saved.get("estimator")
        self._memory = InputState(np.array(saved["obs"], dtype=np.float64), np.array(saved["action"], dtype=np.float64),
                                  None if estimator is None else np.array(estimator, dtype=np.float64))

    def __getattr__(self, name: str) -> Any:  # the wrapped env's other attributes (core state, config)
        return getattr(self.env, name)
