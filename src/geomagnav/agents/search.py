"""Any navigator with a stuck detector and an escape (``--agent NAME+search``).

On a field with a crust the distance between the reading and the target's signature has local minima
away from the target: a navigator that follows the field down into one circles there until its steps
run out (docs/results.md, the crust). :class:`StuckSearch` wraps any navigator and watches the one
thing a map-free vehicle can judge its progress by, that distance ``m`` (nT, between the reading and the
target's signature, smoothed over a few steps: X, Y, Z for a reading resolved into NED; H and Z, which no
heading error changes, for a body-frame reading or one with a heading reference):

1. **Stuck** is circling without progress: for ``patience`` steps the smoothed ``m`` has not fallen below
   ``1 - improve`` of its lowest value while the vehicle stayed within :data:`CIRCLE_KM` of where those
   steps began. The episode still runs, so the env's arrival test has not passed: that minimum is not
   the target's. Moving on without progress (across a ridge of ``m``) is not being stuck; nor is the end
   game (``m`` below :data:`END_GAME` of its value at the start), nor anything on a noisy sensor (the
   reading's own noise, from its second differences along the track, above :data:`QUIET_NT`), where a
   slow approach and an end game circling within the noise look the same.
2. **Escape.** The vehicle leaves on a straight leg of ``leg_km`` at the longest step, in a direction set
   by its own dead-reckoned track (the turns and steps it took; no heading needed): the ``k``-th escape
   heads :data:`ESCAPE_TURNS_DEG` ``[k]`` from the bearing from its start to where it is (across the
   approach to either side, then on past the trap, then back).
3. **Fresh start.** At the leg's end the wrapped navigator starts a new episode there (its memory of
   the trap dropped) and flies on; after ``max_escapes`` escapes it flies the rest of the episode.

The wrapper reads what its inner navigator reads, its own readings and moves, and the env's action
ranges (its config, not its truth): an oracle inside stays an oracle, a map-free navigator map-free.

| parameter | default | meaning |
|---|---|---|
| ``patience`` | 20 | steps circling without progress (~80 km flown) before an escape |
| ``improve`` | 0.05 | relative fall of the smoothed ``m`` that counts as progress |
| ``leg_km`` | 150 | length of an escape leg |
| ``max_escapes`` | 4 | escapes an episode |
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, check_same_sensor
from geomagnav.envs.core import NavCore
from geomagnav.envs.sensor import Sensor, get_sensor

PATIENCE = 20
IMPROVE = 0.05
LEG_KM = 150.0
MAX_ESCAPES = 4
ESCAPE_TURNS_DEG = (90.0, -90.0, 0.0, 180.0)
"""Escape headings relative to the bearing from the start to the trap, in the order they are tried."""
QUIET_NT = 30.0
"""The reading's noise (nT, in ``m``'s units: ~17 nT a component) above which it never escapes: on a noisy
sensor a navigator's slow approach and its end game, circling within the noise, look like being stuck."""
CIRCLE_KM = 25.0
"""Stuck means circling: the steps without progress count only while the vehicle stays this close to where
they began."""
END_GAME = 0.1
"""No escape once ``m`` has fallen below this share of its value at the start: that is the end game."""
SMOOTHING = 0.3
"""Weight of the newest ``m`` in its running mean: a 100 nT reading's noise must not pass for progress."""


@dataclass
class SearchState:
    """Per-vehicle memory (N rows); ``m`` in nT, positions in km on the vehicle's own dead-reckoned frame
    (its start at 0, its initial heading along the first axis)."""

    n: int
    components: int
    inner: Any = None
    """The wrapped navigator's state."""
    action: np.ndarray = field(init=False)
    """The action taken last (N, 2)."""
    heading: np.ndarray = field(init=False)
    """Dead-reckoned heading (rad, 0 at the start)."""
    position: np.ndarray = field(init=False)
    """Dead-reckoned position (N, 2)."""
    first: np.ndarray = field(init=False)
    """``m`` at the episode's start."""
    smoothed: np.ndarray = field(init=False)
    lowest: np.ndarray = field(init=False)
    """The lowest smoothed ``m`` since the wrapped navigator last started."""
    since: np.ndarray = field(init=False)
    """Steps circling without progress."""
    anchor: np.ndarray = field(init=False)
    """Where those steps began (N, 2)."""
    leg_left: np.ndarray = field(init=False)
    """Steps left on the escape leg (0: the wrapped navigator flies)."""
    leg_heading: np.ndarray = field(init=False)
    escapes: np.ndarray = field(init=False)
    previous: np.ndarray = field(init=False)
    """The last two readings (N, 2, components), for the noise estimate."""
    roughness: np.ndarray = field(init=False)
    """Sum of squared second differences and their count (N, 2)."""
    seen: np.ndarray = field(init=False)
    """Readings this episode."""

    def __post_init__(self) -> None:
        n = self.n
        self.action, self.position, self.anchor, self.roughness = (np.zeros((n, 2)) for _ in range(4))
        self.heading, self.smoothed, self.leg_heading = np.zeros(n), np.zeros(n), np.zeros(n)
        self.first, self.lowest = np.ones(n), np.full(n, np.inf)
        self.since, self.leg_left, self.escapes, self.seen = (np.zeros(n, np.int64) for _ in range(4))
        self.previous = np.zeros((n, 2, self.components))


class StuckSearch(Navigator):
    """``inner`` with a stuck detector and an escape leg (see the module docstring)."""

    def __init__(self, inner: Navigator, patience: int = PATIENCE, improve: float = IMPROVE,
                 leg_km: float = LEG_KM, max_escapes: int = MAX_ESCAPES) -> None:
        if patience < 1 or not 0.0 < improve < 1.0 or leg_km <= 0.0 or max_escapes < 0:
            raise ValueError("search needs patience >= 1, 0 < improve < 1, leg_km > 0 and max_escapes >= 0, got "
                             f"{patience}, {improve}, {leg_km}, {max_escapes}")
        self.inner = inner
        self.name = f"{inner.name}+search"
        self.privileged = inner.privileged
        self.sensor = inner.sensor
        self.patience, self.improve, self.leg_km, self.max_escapes = int(patience), improve, leg_km, int(max_escapes)
        self._magnitudes = _compares_magnitudes(get_sensor(inner.sensor))
        self._turn_max, self._step_km, self._absolute = np.pi, (3.0, 5.0), False  # NavConfig's, until bound

    def bind(self, core: NavCore) -> None:
        check_same_sensor(self, core.config.sensor)
        self._magnitudes = _compares_magnitudes(core.sensor)
        cfg = core.config
        self._turn_max, self._step_km = cfg.max_turn_rad, (float(cfg.step_km[0]), float(cfg.step_km[1]))
        self._absolute = cfg.turn_mode == "absolute"
        self.inner.bind(core)

    def taken(self, state: Any, action: np.ndarray) -> Any:
        """Its dead reckoning counts ``action``, and so does the wrapped navigator."""
        if isinstance(state, SearchState):
            state.action = np.asarray(action, dtype=np.float64).copy()
            state.inner = self.inner.taken(state.inner, action)
        return state

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, SearchState]:
        obs, starts = as_batch(observation, episode_start)
        if not isinstance(state, SearchState) or state.n != len(obs):
            state = SearchState(len(obs), 2 if self._magnitudes else 3)
            starts[:] = True
        self._dead_reckon(state, starts)
        reading, target = self._components(obs)
        m = np.sqrt(((reading - target) ** 2).sum(axis=1))
        noise = self._noise(state, reading, starts)
        fresh = starts | (state.leg_left == 1)  # the inner navigator's episode starts here
        state.leg_left[state.leg_left > 0] -= 1
        state.smoothed = np.where(fresh, m, (1.0 - SMOOTHING) * state.smoothed + SMOOTHING * m)
        state.lowest[fresh], state.since[fresh] = np.inf, 0
        state.escapes[starts], state.first[starts] = 0, np.maximum(m[starts], 1.0)
        flying = state.leg_left == 0
        progress = state.smoothed < (1.0 - self.improve) * state.lowest
        state.lowest = np.where(flying & progress, state.smoothed, state.lowest)
        moved = np.hypot(*(state.position - state.anchor).T) > CIRCLE_KM
        restart = ~flying | progress | moved
        state.anchor[restart] = state.position[restart]
        state.since = np.where(restart, 0, state.since + 1)
        stuck = (flying & (state.since >= self.patience) & (state.escapes < self.max_escapes)
                 & (noise < QUIET_NT) & (state.lowest > END_GAME * state.first))
        if stuck.any():
            self._escape(state, np.flatnonzero(stuck))
        # the observation as given: a heading reference's column 6 is the inner navigator's too
        action, state.inner = self.inner.predict(observation, state.inner, fresh, deterministic)
        leg = state.leg_left > 0
        if leg.any():
            action = np.array(action, dtype=np.float32)
            action[leg] = self._leg_action(state, leg)
            state.inner = self.inner.taken(state.inner, action)
        state.action = np.array(action, dtype=np.float64)
        return action, state

    def _components(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reading and the target's signature (N, 2 or 3) nT in the components it can trust."""
        if self._magnitudes:
            return (np.column_stack([np.hypot(obs[:, 0], obs[:, 1]), obs[:, 2]]),
                    np.column_stack([np.hypot(obs[:, 3], obs[:, 4]), obs[:, 5]]))
        return obs[:, :3], obs[:, 3:6]

    def _noise(self, state: SearchState, reading: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """The reading's own noise (N,) nT, in ``m``'s units: from the mean square of the second differences of
        the readings along the track (6σ² a component for white noise), 0 until three readings exist."""
        state.seen[starts], state.roughness[starts] = 0, 0.0
        valid = state.seen >= 2
        second = reading - 2.0 * state.previous[:, 1] + state.previous[:, 0]
        state.roughness[valid, 0] += (second[valid] ** 2).sum(axis=1)
        state.roughness[valid, 1] += 1.0
        state.previous[:, 0] = state.previous[:, 1]
        state.previous[:, 1] = reading
        state.seen += 1
        return np.sqrt(state.roughness[:, 0] / np.maximum(state.roughness[:, 1], 1.0) / 6.0)

    def _dead_reckon(self, state: SearchState, starts: np.ndarray) -> None:
        """The last action taken moved the vehicle: its heading relative to the start, its position (km)."""
        lo, hi = self._step_km
        turn = state.action[:, 0] * self._turn_max
        heading = turn if self._absolute else state.heading + turn
        step = (lo + hi) / 2 + state.action[:, 1] * (hi - lo) / 2
        position = state.position + step[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        state.heading = np.where(starts, 0.0, heading)
        state.position = np.where(starts[:, None], 0.0, position)
        state.action[starts] = 0.0

    def _escape(self, state: SearchState, rows: np.ndarray) -> None:
        """Start the escape leg of ``rows``: its heading from the bearing start → here and the escape's number."""
        away = np.arctan2(state.position[rows, 1], state.position[rows, 0])
        turns = np.radians(np.asarray(ESCAPE_TURNS_DEG))[state.escapes[rows] % len(ESCAPE_TURNS_DEG)]
        state.leg_heading[rows] = away + turns
        state.leg_left[rows] = max(1, int(np.ceil(self.leg_km / self._step_km[1])))
        state.escapes[rows] += 1

    def _leg_action(self, state: SearchState, rows: np.ndarray) -> np.ndarray:
        """The action (k, 2) of the rows on a leg: turn onto the leg's heading, the longest step."""
        if self._absolute:
            turn = np.angle(np.exp(1j * state.leg_heading[rows]))
        else:
            turn = np.angle(np.exp(1j * (state.leg_heading[rows] - state.heading[rows])))
        return np.column_stack([np.clip(turn / self._turn_max, -1.0, 1.0), np.ones(int(rows.sum()))])



def _compares_magnitudes(sensor: Sensor) -> bool:
    """Whether ``m`` compares H and Z rather than X, Y and Z: for a body-frame reading, and for one with a
    heading reference, whose error leaves H·ε in X and Y at the target itself (~100 nT at 0.3°), inside the
    end game of a short task and so read as being stuck there (tried: on a 5 nT sensor it lost more targets
    than it won, docs/navigators.md)."""
    return sensor.body_frame or sensor.observes_heading
