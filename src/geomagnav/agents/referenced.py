"""Navigators made for the hull's own reading, flown with a heading reference; and the choice between the two.

A ``heading-ref`` observation is the hull's reading resolved into NED with the heading φ̂ its reference gives,
plus φ̂ itself. Turned back by φ̂ it is the hull's reading exactly — the reference's error cancels, the reading
was resolved with that very heading — so a navigator made for ``strapdown`` (H, Z and the magnetic heading:
no declination, no error) flies with it unchanged (:class:`BodyFromReference`).

Which reading is worth more depends on the error. A NED navigator steers by the declination, which the error
shifts by ε, and the weak direction is resolved by nothing else in much of the world; a strapdown one never
reads the declination. Measured on the selection tasks (paper's region, seed 1, 100 tasks; the ``ned`` pair
against the strapdown pair through :class:`BodyFromReference`, SR %): noise-free 89 / 79 / 59 / 46 against
79 at 0.01 / 0.02 / 0.05 / 0.1°, at 100 nT 90 / 83 / 38 / 34 / 23 against 27–33 at 0.01 / 0.03 / 0.15 / 0.2 /
0.3°. So :class:`ReferencedChoice` flies the NED pair where the reference's stated error is under
:data:`HULL_WHEN_QUIET_DEG`, the strapdown pair from :data:`HULL_ALWAYS_DEG` on (away from the paper's region
:data:`HULL_ALWAYS_WORLD_DEG`, chosen alike on the world's selection set), and in between both, each
vehicle steered by the strapdown pair once that pair's noise gate calls its sensor quiet and by the NED
pair when it calls it noisy (and before it has called). The strapdown pair's gate reads the hull's reading,
which the reference's error does not enter: the NED reading's fit residual also holds the error's drift, and
at 0.3° a NED gate calls a clean sensor noisy. In that band a decision costs two pairs' until every
vehicle's gate has called (its fourth step), one pair's after when they all called alike. A single model
with no gate (``ppo``) flies the hull reading from :data:`HULL_WHEN_QUIET_DEG` on (the paper-region ``ppo``
against ``ppo-strapdown`` at 0.3°: 21 / 9 against 44 / 22 % noise-free, 3 / 0.7 against 22 / 10 at 100 nT).
The stated error is the sensor's datasheet value in the env's config, never the error drawn.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, check_same_sensor
from geomagnav.agents.gated import NOISY, QUIET, GatedState, NoiseGatedNavigator
from geomagnav.envs.core import NavCore
from geomagnav.envs.sensor import SensorName, get_sensor, hull_reading

#: Stated heading error (1σ, degrees) from which a vehicle its noise gate calls quiet flies the hull reading.
HULL_WHEN_QUIET_DEG = 0.02
#: Stated heading error from which every vehicle flies the hull reading (the NED pair is not run at all).
HULL_ALWAYS_DEG = 0.2
#: The same away from the paper's region, where the direct pair is the world pair ``ppo-lstm-heading-ref-world``.
#: On the world's selection set less the paper's region (``python -m analysis.heading_thresholds``: 7 regions ×
#: 60 tasks, seed 1; SR + SPL %, summed over noise none, 5, 30 and 100 nT) the hull reading alone makes 565.9,
#: the per-vehicle choice 576.8 at 0.05°, 562.1 at 0.06° and 551.7 at 0.07°: the world pair loses its lead at a
#: smaller error than the paper region's pair, and from 0.06° a 5 nT vehicle its gate calls noisy does better on
#: the hull's reading.
HULL_ALWAYS_WORLD_DEG = 0.06


class BodyFromReference(Navigator):
    """A navigator made for a sensor that the bound one recovers (``Sensor.recovers``), fed that sensor's
    observations: a ``strapdown`` navigator with a heading reference."""

    def __init__(self, inner: Navigator, sensor: SensorName = "heading-ref") -> None:
        if inner.privileged:
            raise ValueError(f"{inner.name} reads the truth of its own sensor's core; fly it with --sensor "
                             f"{inner.sensor}")
        if get_sensor(sensor).recovers != inner.sensor:
            raise ValueError(f"the {sensor} sensor does not give back the {inner.sensor} reading {inner.name} needs")
        self.inner, self.name, self.sensor = inner, inner.name, sensor

    def bind(self, core: NavCore) -> None:
        check_same_sensor(self, core.config.sensor)  # the inner navigator reads only its observations

    def taken(self, state: Any, action: np.ndarray) -> Any:
        return self.inner.taken(state, action)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.inner.predict(hull_reading(observation), state, episode_start, deterministic)


@dataclass
class ChoiceState:
    """The two navigators' memories (None: not run)."""

    ned: Any = None
    body: Any = None


class ReferencedChoice(Navigator):
    """The NED pair, the strapdown pair through :class:`BodyFromReference`, or per vehicle either, by the
    heading reference's stated error (module docstring)."""

    def __init__(self, name: str, ned: Navigator, body: BodyFromReference,
                 hull_when_quiet_deg: float = HULL_WHEN_QUIET_DEG, hull_always_deg: float = HULL_ALWAYS_DEG) -> None:
        if not 0 <= hull_when_quiet_deg <= hull_always_deg:
            raise ValueError(f"need 0 <= hull_when_quiet_deg <= hull_always_deg, got {hull_when_quiet_deg}, "
                             f"{hull_always_deg}")
        if not isinstance(body.inner, NoiseGatedNavigator):  # no gate to split by: the hull reading from one threshold
            hull_always_deg = hull_when_quiet_deg
        self.name, self.ned, self.body, self.sensor = name, ned, body, body.sensor
        self.hull_when_quiet_deg, self.hull_always_deg = hull_when_quiet_deg, hull_always_deg
        self.mode = "ned"
        """``ned``, ``body`` or ``split`` (both, chosen per vehicle): set by :meth:`bind`."""

    def bind(self, core: NavCore) -> None:
        check_same_sensor(self, core.config.sensor)
        stated = core.config.heading_error_deg
        self.mode = ("ned" if stated < self.hull_when_quiet_deg else "body" if stated >= self.hull_always_deg
                     else "split")

    def taken(self, state: Any, action: np.ndarray) -> Any:
        if not isinstance(state, ChoiceState):
            return state
        return ChoiceState(None if state.ned is None else self.ned.taken(state.ned, action),
                           None if state.body is None else self.body.taken(state.body, action))

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, ChoiceState]:
        state = state if isinstance(state, ChoiceState) else ChoiceState()
        if self.mode == "ned":
            action, ned = self.ned.predict(observation, state.ned, episode_start, deterministic)
            return action, ChoiceState(ned=ned)
        if self.mode == "body":
            action, body = self.body.predict(observation, state.body, episode_start, deterministic)
            return action, ChoiceState(body=body)
        _, starts = as_batch(observation, episode_start)
        fresh = state.ned is None or state.body is None
        if fresh:
            starts[:] = True
        elif not starts.any():
            # a gate's call is final for the episode: once every vehicle's is made and the same, one pair flies
            # (the other's memory goes stale, unused until a vehicle starts a new episode and both run again)
            choice = state.body.choice
            if (choice == QUIET).all():
                action, body = self.body.predict(observation, state.body, starts, deterministic)
                return action, ChoiceState(state.ned, body)
            if (choice == NOISY).all():
                action, ned = self.ned.predict(observation, state.ned, starts, deterministic)
                return action, ChoiceState(ned, state.body)
        a_ned, ned = self.ned.predict(observation, None if fresh else state.ned, starts, deterministic)
        a_body, body = self.body.predict(observation, None if fresh else state.body, starts, deterministic)
        assert isinstance(body, GatedState)
        hull = body.choice == QUIET
        action = np.where(hull[:, None], a_body, a_ned).astype(np.float32)
        # a pair is told the move the vehicle made where the other chose it (its own it knows)
        return action, ChoiceState(self.ned.taken(ned, action) if hull.any() else ned,
                                   self.body.taken(body, action) if not hull.all() else body)
