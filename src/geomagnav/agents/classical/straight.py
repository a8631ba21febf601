"""``straight-oracle``: turns toward the true target at every step (privileged; a reference only)."""

from __future__ import annotations

from typing import Any

import numpy as np

from geomagnav.agents.base import OracleNavigator, as_batch, heading_to_action
from geomagnav.envs.guidance import wrap_angles


class StraightOracle(OracleNavigator):
    """Flies the bearing to the true target with 4 km steps (3 km within 8 km): reads position and heading."""

    name = "straight-oracle"

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        core = self.bound_core()
        as_batch(observation, episode_start)
        d = core.target - core.pos
        turn = wrap_angles(np.arctan2(d[:, 1], d[:, 0]) - core.heading)
        step = np.where(np.hypot(d[:, 0], d[:, 1]) < 8.0, 3.0, 4.0)
        return heading_to_action(turn, step), None
