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
   the target's. Moving on without progress (across a ridge of ``m``) is not being stuck, nor is anything
   on a noisy sensor (the reading's own noise, from its second differences along the track, above
   :data:`QUIET_NT`), where a slow approach and an end game circling within the noise look the same. In the
   end game (``m`` below :data:`END_GAME` of its value at the start) it waits :data:`END_GAME_PATIENCE`
   steps instead: circling that long so close to the signature without arriving is a place that nearly
   matches it away from the target (the crust's near-matches, or H and Z's ghosts).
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

import numba
import numpy as np

from geomagnav.agents.base import Navigator, WrappingNavigator, as_batch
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
"""Below this share of its value at the start ``m`` is in the end game, where a navigator may circle a while."""
END_GAME_PATIENCE = 40
"""Steps circling without progress in the end game before an escape (~160 km flown)."""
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


class StuckSearch(WrappingNavigator):
    """``inner`` with a stuck detector and an escape leg (see the module docstring)."""

    state_type = SearchState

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
        self._params = self._kernel_params()

    def bind(self, core: NavCore) -> None:
        self._magnitudes = _compares_magnitudes(core.sensor)
        cfg = core.config
        self._turn_max, self._step_km = cfg.max_turn_rad, (float(cfg.step_km[0]), float(cfg.step_km[1]))
        self._absolute = cfg.turn_mode == "absolute"
        self._params = self._kernel_params()
        super().bind(core)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, SearchState]:
        obs, starts = as_batch(observation, episode_start)
        if not isinstance(state, SearchState) or state.n != len(obs):
            state = SearchState(len(obs), 2 if self._magnitudes else 3)
            starts[:] = True
        fresh = np.empty(len(obs), dtype=np.bool_)
        on_leg = _watch(state.action, state.heading, state.position, state.first, state.smoothed, state.lowest,
                        state.since, state.anchor, state.leg_left, state.leg_heading, state.escapes, state.previous,
                        state.roughness, state.seen, obs, starts, self._params, _TURNS, fresh)
        # the observation as given: a heading reference's column 6 is the inner navigator's too
        action, state.inner = self.inner.predict(observation, state.inner, fresh, deterministic)
        if on_leg:
            action = np.array(action, dtype=np.float32)
            _steer(action, state.leg_left, state.leg_heading, state.heading, self._params)
            state.inner = self.inner.taken(state.inner, action)
        state.action = np.array(action, dtype=np.float64)
        return action, state

    def _kernel_params(self) -> np.ndarray:
        """The kernels' parameters (``_STEP_MID`` …), in one array."""
        lo, hi = self._step_km
        return np.array([(lo + hi) / 2, (hi - lo) / 2, self._turn_max, float(self._absolute),
                         float(self._magnitudes), SMOOTHING, self.improve, CIRCLE_KM, float(self.patience),
                         float(self.max_escapes), QUIET_NT, END_GAME, float(max(1, int(np.ceil(self.leg_km / hi)))),
                         float(END_GAME_PATIENCE)])


_TURNS = np.radians(np.asarray(ESCAPE_TURNS_DEG))
(_STEP_MID, _STEP_HALF, _TURN_MAX, _ABSOLUTE, _MAGNITUDES, _SMOOTHING, _IMPROVE, _CIRCLE, _PATIENCE, _MAX_ESCAPES,
 _QUIET, _END_GAME, _LEG_STEPS, _END_GAME_PATIENCE) = range(14)


# One compiled pass over the vehicles before the wrapped navigator decides and one after: the bookkeeping of a
# single vehicle in NumPy operations cost ~45 µs a decision, more than the navigator it wraps.
@numba.njit(cache=True)
def _watch(action, heading, position, first, smoothed, lowest, since, anchor, leg_left, leg_heading, escapes,
           previous, roughness, seen, obs, starts, params, turns, fresh):  # pragma: no cover - compiled
    """Dead-reckon the last action, update ``m``, its noise and the progress test of every row, start the escape
    leg of the rows that are stuck and mark in ``fresh`` those whose wrapped navigator starts an episode now;
    the number of rows on a leg."""
    on_leg = 0
    components = previous.shape[2]
    reading = np.empty(components)
    for k in range(obs.shape[0]):
        if starts[k]:
            heading[k], position[k, 0], position[k, 1], seen[k], roughness[k, 0], roughness[k, 1] = 0, 0, 0, 0, 0, 0
        else:
            turn = action[k, 0] * params[_TURN_MAX]
            heading[k] = turn if params[_ABSOLUTE] else heading[k] + turn
            step = params[_STEP_MID] + action[k, 1] * params[_STEP_HALF]
            position[k, 0] += step * np.cos(heading[k])
            position[k, 1] += step * np.sin(heading[k])
        if params[_MAGNITUDES]:
            reading[0], reading[1] = np.hypot(obs[k, 0], obs[k, 1]), obs[k, 2]
            m = np.hypot(reading[0] - np.hypot(obs[k, 3], obs[k, 4]), reading[1] - obs[k, 5])
        else:
            reading[:] = obs[k, :3]
            m = np.sqrt((obs[k, 0] - obs[k, 3]) ** 2 + (obs[k, 1] - obs[k, 4]) ** 2 + (obs[k, 2] - obs[k, 5]) ** 2)
        if seen[k] >= 2:  # the reading's noise from its second differences: 6σ² a component for white noise
            for c in range(components):
                roughness[k, 0] += (reading[c] - 2.0 * previous[k, 1, c] + previous[k, 0, c]) ** 2
            roughness[k, 1] += 1.0
        previous[k, 0, :] = previous[k, 1, :]
        previous[k, 1, :] = reading
        seen[k] += 1
        noise = np.sqrt(roughness[k, 0] / max(roughness[k, 1], 1.0) / 6.0)
        fresh[k] = starts[k] or leg_left[k] == 1
        if leg_left[k] > 0:
            leg_left[k] -= 1
        smoothed[k] = m if fresh[k] else (1.0 - params[_SMOOTHING]) * smoothed[k] + params[_SMOOTHING] * m
        if fresh[k]:
            lowest[k], since[k] = np.inf, 0
        if starts[k]:
            escapes[k], first[k] = 0, max(m, 1.0)
        flying = leg_left[k] == 0
        progress = smoothed[k] < (1.0 - params[_IMPROVE]) * lowest[k]
        if flying and progress:
            lowest[k] = smoothed[k]
        moved = np.hypot(position[k, 0] - anchor[k, 0], position[k, 1] - anchor[k, 1]) > params[_CIRCLE]
        if not flying or progress or moved:
            anchor[k, 0], anchor[k, 1], since[k] = position[k, 0], position[k, 1], 0
        else:
            since[k] += 1
        patience = params[_PATIENCE] if lowest[k] > params[_END_GAME] * first[k] else params[_END_GAME_PATIENCE]
        if flying and since[k] >= patience and escapes[k] < params[_MAX_ESCAPES] and noise < params[_QUIET]:
            leg_heading[k] = np.arctan2(position[k, 1], position[k, 0]) + turns[escapes[k] % turns.shape[0]]
            leg_left[k] = int(params[_LEG_STEPS])
            escapes[k] += 1
        if leg_left[k] > 0:
            on_leg += 1
    return on_leg


@numba.njit(cache=True)
def _steer(action, leg_left, leg_heading, heading, params):  # pragma: no cover - compiled
    """The action of the rows on a leg: turn onto the leg's heading, the longest step."""
    for k in range(action.shape[0]):
        if leg_left[k] > 0:
            aim = leg_heading[k] if params[_ABSOLUTE] else leg_heading[k] - heading[k]
            turn = np.arctan2(np.sin(aim), np.cos(aim))
            action[k, 0] = min(1.0, max(-1.0, turn / params[_TURN_MAX]))
            action[k, 1] = 1.0


def _compares_magnitudes(sensor: Sensor) -> bool:
    """Whether ``m`` compares H and Z rather than X, Y and Z: for a body-frame reading, and for one with a
    heading reference, whose error leaves H·ε in X and Y at the target itself (~100 nT at 0.3°), inside the
    end game of a short task and so read as being stuck there (tried: on a 5 nT sensor it lost more targets
    than it won, docs/navigators.md)."""
    return sensor.body_frame or sensor.observes_heading
