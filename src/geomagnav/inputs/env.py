"""The batched env a policy trains on: the core's observations turned into one kind's inputs."""

from __future__ import annotations

from typing import Any

import numpy as np

from geomagnav.envs.protocol import BatchedEnv
from geomagnav.inputs.features import check_estimator_kinematics
from geomagnav.inputs.kinds import InputKind, InputState, input_kind


class InputEnv:
    """A :class:`BatchedEnv` whose observation is ``kind``'s inputs (:meth:`InputKind.step`) of the
    wrapped one's; ``info["final_obs"]`` likewise (the inputs at a finished episode's last step).
    Privileged kinds read the wrapped core's true heading."""

    def __init__(self, env: BatchedEnv, kind: InputKind | str) -> None:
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

    def _heading(self) -> np.ndarray | None:
        return self.env.heading if self.kind.privileged else None  # type: ignore[attr-defined]

    def reset(self, seed: int | None = None) -> np.ndarray:
        obs = self.env.reset(seed=seed)
        self._memory = self.kind.start(self.num_envs)
        fresh = np.ones(self.num_envs, dtype=bool)
        return self.kind.step(self._memory, obs, self._memory.previous_action, fresh, heading=self._heading())

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        # Every vehicle first takes in its last observation of the step (for an ended episode that is
        # its final one, which the trainer bootstraps from); the restarted ones then begin afresh.
        final = self.kind.step(self._memory, info["final_obs"], actions, np.zeros(self.num_envs, dtype=bool),
                               heading=self._heading())
        info = {**info, "final_obs": final}
        if not done.any():
            return final, reward, terminated, truncated, info
        inputs = final.copy()
        inputs[done] = self.kind.step(self._memory, obs, actions, done, active=done, heading=self._heading())[done]
        return inputs, reward, terminated, truncated, info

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
