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
4. **Revisits** (``revisit_km`` > 0; off by default). The search remembers where it was stuck (the last
   :data:`MAX_TRAPS` places, dead-reckoned); a vehicle that comes back within ``revisit_km`` of one, more than
   :data:`REVISIT_GRACE` steps after its last fresh start, escapes again at once instead of circling there for
   ``patience`` steps first.

5. **Valley walks** (``walk_ratio`` > 0). Where the field changes along one direction only, the signature
   distance has a long valley (near the magnetic equator its floor runs east–west for hundreds of km), and a
   vehicle that reaches the floor away from the target cannot tell from the floor's shallow minima which way
   along it the target lies. At being stuck the search fits the reading's gradient to the last
   :data:`WALK_WINDOW` readings over their dead-reckoned places (least squares; the circling spreads them in
   two dimensions); where its weaker singular value is under ``walk_ratio`` of the stronger, the trap is a
   valley, and instead of a straight leg the vehicle walks along the weak direction (to the escape's side
   first), steered back onto the floor by the fit's across-valley offset, for ``walk_km``, then back through
   the trap for twice that. Where the smoothed ``m`` falls below :data:`WALK_FOUND` of the trap's (a deeper
   part of the valley) the walk ends and the wrapped navigator starts afresh there; it does so too where the
   walk runs out. A walk counts as an escape; at most :data:`MAX_WALKS` an episode.

The wrapper reads what its inner navigator reads, its own readings and moves, and the env's action
ranges (its config, not its truth): an oracle inside stays an oracle, a map-free navigator map-free.

| parameter | default | meaning |
|---|---|---|
| ``patience`` | 20 | steps circling without progress (~80 km flown) before an escape |
| ``improve`` | 0.05 | relative fall of the smoothed ``m`` that counts as progress |
| ``leg_km`` | 150 | length of an escape leg |
| ``max_escapes`` | 4 | escapes an episode |
| ``revisit_km`` | 0 | how near a remembered trap counts as a revisit (0: none) |
| ``walk_ratio`` | 0 | walk from a trap whose fit's weaker singular value is below this share of the other (0: never) |
| ``walk_km`` | 250 | how far a valley walk goes to its first side |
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
MAX_TRAPS = 8
"""Places of being stuck a vehicle remembers for its revisits (the latest, once there are more)."""
REVISIT_GRACE = 10
"""Steps after a fresh start before a revisit counts: the fresh navigator may cross its trap on its way out."""
WALK_KM = 250.0
"""How far a valley walk goes to its first side (km) unless told; then back through the trap twice as far."""
WALK_WINDOW = 25
"""Readings the valley test fits the gradient to (the last ones, at their dead-reckoned places)."""
WALK_MIN_READINGS = 12
"""Fewer readings than this since the episode began make no fit: the vehicle escapes on a leg."""
WALK_FOUND = 0.3
"""A walk ends where the smoothed ``m`` has fallen this share below the trap's: a deeper part of the valley."""
WALK_GAIN_KM = 20.0
"""Across-valley offset (km, from the fit) at which a walk turns 45° back toward the floor."""
MAX_WALKS = 3
"""Valley walks an episode."""
SMOOTHING = 0.3
"""Weight of the newest ``m`` in its running mean: a 100 nT reading's noise must not pass for progress."""


# The columns of a vehicle's row of SearchState.memory: m in nT, positions in km on the vehicle's own dead-reckoned
# frame (its start at 0, its initial heading along the first axis); counts held as floats (exact to 2**53).
(M_TURN, M_STEP, M_HEADING, M_N, M_E, M_FIRST, M_SMOOTHED, M_LOWEST, M_SINCE, M_ANCHOR_N, M_ANCHOR_E, M_LEG_LEFT,
 M_LEG_HEADING, M_ESCAPES, M_ROUGH_SUM, M_ROUGH_COUNT, M_SEEN, M_SINCE_FRESH, M_TRAPS) = range(19)
M_TRAP_N = 19  # then the traps' (n, e), MAX_TRAPS of them
# then a valley walk: walking (0/1), its side (±1), the weak and strong directions (n, e), the across-valley
# offset's row (3 columns: the fit's ∂reading/∂strong over its squared singular value), the trap's m, km walked and
# to walk, whether it turned back, the walks made; then the readings' count and WALK_WINDOW rows of (n, e, reading)
M_WALKING, M_SIGN, M_WEAK_N, M_WEAK_E, M_STRONG_N, M_STRONG_E, M_ACROSS = range(M_TRAP_N + 2 * MAX_TRAPS,
                                                                                M_TRAP_N + 2 * MAX_TRAPS + 7)
M_TRAP_M, M_WALKED, M_WALK_LEN, M_REVERSED, M_WALKS, M_HISTORY_COUNT, M_HISTORY = range(M_ACROSS + 3, M_ACROSS + 10)
MEMORY_COLUMNS = M_HISTORY + 5 * WALK_WINDOW


@dataclass
class SearchState:
    """Per-vehicle memory of N rows, packed so that one compiled call takes it whole (each argument costs the
    call: ~1.1 µs for one vehicle against ~1.5 µs with the 19 arrays it was). ``memory`` (N,
    :data:`MEMORY_COLUMNS`) float64: the last action (turn, step), the dead-reckoned heading (rad) and position
    (km), ``m`` at the start, smoothed and its lowest since the wrapped navigator last started, the steps
    circling without progress and where they began, the escape leg's steps left (0: the wrapped navigator
    flies) and heading, the escapes made, the reading's squared second differences and their count, the
    readings this episode, the steps since the wrapped navigator last started, the traps remembered and
    their places (km), a valley walk's state and the last :data:`WALK_WINDOW` readings at their places;
    ``previous`` (N, 2, components), the last two readings."""

    n: int
    components: int
    inner: Any = None
    """The wrapped navigator's state."""
    memory: np.ndarray = field(init=False)
    previous: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.memory = np.zeros((self.n, MEMORY_COLUMNS))
        self.memory[:, M_FIRST], self.memory[:, M_LOWEST] = 1.0, np.inf
        self.previous = np.zeros((self.n, 2, self.components))

    @property
    def action(self) -> np.ndarray:
        """The action taken last (N, 2)."""
        return self.memory[:, M_TURN:M_STEP + 1]

    @action.setter
    def action(self, value: np.ndarray) -> None:
        self.memory[:, M_TURN:M_STEP + 1] = value


class StuckSearch(WrappingNavigator):
    """``inner`` with a stuck detector and an escape leg (see the module docstring)."""

    state_type = SearchState

    def __init__(self, inner: Navigator, patience: int = PATIENCE, improve: float = IMPROVE,
                 leg_km: float = LEG_KM, max_escapes: int = MAX_ESCAPES, revisit_km: float = 0.0,
                 walk_ratio: float = 0.0, walk_km: float = WALK_KM) -> None:
        if patience < 1 or not 0.0 < improve < 1.0 or leg_km <= 0.0 or max_escapes < 0 or not revisit_km >= 0.0:
            raise ValueError("search needs patience >= 1, 0 < improve < 1, leg_km > 0, max_escapes >= 0 and "
                             f"revisit_km >= 0, got {patience}, {improve}, {leg_km}, {max_escapes}, {revisit_km}")
        if not 0.0 <= walk_ratio < 1.0 or not walk_km > 0.0:
            raise ValueError(f"valley walks need 0 <= walk_ratio < 1 and walk_km > 0, got {walk_ratio}, {walk_km}")
        self.inner = inner
        self.name = f"{inner.name}+search"
        self.privileged = inner.privileged
        self.sensor = inner.sensor
        self.patience, self.improve, self.leg_km, self.max_escapes = int(patience), improve, leg_km, int(max_escapes)
        self.revisit_km, self.walk_ratio, self.walk_km = float(revisit_km), float(walk_ratio), float(walk_km)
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
        on_leg = _watch(state.memory, state.previous, obs, starts, self._params, _TURNS, fresh)
        # the observation as given: a heading reference's column 6 is the inner navigator's too
        action, state.inner = self.inner.predict(observation, state.inner, fresh, deterministic)
        if on_leg:
            action = np.array(action, dtype=np.float32)
            _steer(action, state.memory, self._params)
            state.inner = self.inner.taken(state.inner, action)
        state.action = action
        return action, state

    def _kernel_params(self) -> np.ndarray:
        """The kernels' parameters (``_STEP_MID`` …), in one array."""
        lo, hi = self._step_km
        return np.array([(lo + hi) / 2, (hi - lo) / 2, self._turn_max, float(self._absolute),
                         float(self._magnitudes), SMOOTHING, self.improve, CIRCLE_KM, float(self.patience),
                         float(self.max_escapes), QUIET_NT, END_GAME, float(max(1, int(np.ceil(self.leg_km / hi)))),
                         float(END_GAME_PATIENCE), self.revisit_km, self.walk_ratio, self.walk_km])


_TURNS = np.radians(np.asarray(ESCAPE_TURNS_DEG))
(_STEP_MID, _STEP_HALF, _TURN_MAX, _ABSOLUTE, _MAGNITUDES, _SMOOTHING, _IMPROVE, _CIRCLE, _PATIENCE, _MAX_ESCAPES,
 _QUIET, _END_GAME, _LEG_STEPS, _END_GAME_PATIENCE, _REVISIT, _WALK_RATIO, _WALK_KM) = range(17)


# One compiled pass over the vehicles before the wrapped navigator decides and one after: the bookkeeping of a
# single vehicle in NumPy operations cost ~45 µs a decision, more than the navigator it wraps.
@numba.njit(cache=True)
def _watch(memory, previous, obs, starts, params, turns, fresh):  # pragma: no cover - compiled
    """Dead-reckon the last action, update ``m``, its noise and the progress test of every row of ``memory``
    (:class:`SearchState`), start the escape leg of the rows that are stuck and mark in ``fresh`` those whose
    wrapped navigator starts an episode now; the number of rows on a leg."""
    on_leg = 0
    components = previous.shape[2]
    reading = np.empty(components)
    for k in range(obs.shape[0]):
        v = memory[k]
        if starts[k]:
            v[M_HEADING], v[M_N], v[M_E], v[M_SEEN], v[M_ROUGH_SUM], v[M_ROUGH_COUNT] = 0, 0, 0, 0, 0, 0
            v[M_TRAPS], v[M_WALKING], v[M_WALKS], v[M_HISTORY_COUNT] = 0, 0, 0, 0
        else:
            turn = v[M_TURN] * params[_TURN_MAX]
            v[M_HEADING] = turn if params[_ABSOLUTE] else v[M_HEADING] + turn
            step = params[_STEP_MID] + v[M_STEP] * params[_STEP_HALF]
            v[M_N] += step * np.cos(v[M_HEADING])
            v[M_E] += step * np.sin(v[M_HEADING])
        if params[_MAGNITUDES]:
            reading[0], reading[1] = np.hypot(obs[k, 0], obs[k, 1]), obs[k, 2]
            m = np.hypot(reading[0] - np.hypot(obs[k, 3], obs[k, 4]), reading[1] - obs[k, 5])
        else:
            reading[:] = obs[k, :3]
            m = np.sqrt((obs[k, 0] - obs[k, 3]) ** 2 + (obs[k, 1] - obs[k, 4]) ** 2 + (obs[k, 2] - obs[k, 5]) ** 2)
        if v[M_SEEN] >= 2:  # the reading's noise from its second differences: 6σ² a component for white noise
            for c in range(components):
                v[M_ROUGH_SUM] += (reading[c] - 2.0 * previous[k, 1, c] + previous[k, 0, c]) ** 2
            v[M_ROUGH_COUNT] += 1.0
        previous[k, 0, :] = previous[k, 1, :]
        previous[k, 1, :] = reading
        v[M_SEEN] += 1
        row = M_HISTORY + 5 * (int(v[M_HISTORY_COUNT]) % WALK_WINDOW)
        v[row], v[row + 1], v[row + 2:row + 2 + components] = v[M_N], v[M_E], reading
        v[M_HISTORY_COUNT] += 1
        noise = np.sqrt(v[M_ROUGH_SUM] / max(v[M_ROUGH_COUNT], 1.0) / 6.0)
        fresh[k] = starts[k] or v[M_LEG_LEFT] == 1
        if v[M_LEG_LEFT] > 0:
            v[M_LEG_LEFT] -= 1
        v[M_SMOOTHED] = m if fresh[k] else (1.0 - params[_SMOOTHING]) * v[M_SMOOTHED] + params[_SMOOTHING] * m
        if v[M_WALKING] > 0 and _walk_ends(v, params[_STEP_MID] + params[_STEP_HALF]):
            fresh[k], v[M_SMOOTHED] = True, m
        v[M_SINCE_FRESH] = 0 if fresh[k] else v[M_SINCE_FRESH] + 1
        if fresh[k]:
            v[M_LOWEST], v[M_SINCE] = np.inf, 0
        if starts[k]:
            v[M_ESCAPES], v[M_FIRST] = 0, max(m, 1.0)
        flying = v[M_LEG_LEFT] == 0 and v[M_WALKING] == 0
        progress = v[M_SMOOTHED] < (1.0 - params[_IMPROVE]) * v[M_LOWEST]
        if flying and progress:
            v[M_LOWEST] = v[M_SMOOTHED]
        moved = np.hypot(v[M_N] - v[M_ANCHOR_N], v[M_E] - v[M_ANCHOR_E]) > params[_CIRCLE]
        if not flying or progress or moved:
            v[M_ANCHOR_N], v[M_ANCHOR_E], v[M_SINCE] = v[M_N], v[M_E], 0
        else:
            v[M_SINCE] += 1
        patience = params[_PATIENCE] if v[M_LOWEST] > params[_END_GAME] * v[M_FIRST] else params[_END_GAME_PATIENCE]
        may_escape = flying and v[M_ESCAPES] < params[_MAX_ESCAPES] and noise < params[_QUIET]
        stuck = may_escape and v[M_SINCE] >= patience
        if stuck:
            slot = M_TRAP_N + 2 * (int(v[M_TRAPS]) % MAX_TRAPS)
            v[slot], v[slot + 1] = v[M_N], v[M_E]
            v[M_TRAPS] += 1
        if stuck or (may_escape and _revisits(v, params[_REVISIT])):
            v[M_LEG_HEADING] = np.arctan2(v[M_E], v[M_N]) + turns[int(v[M_ESCAPES]) % turns.shape[0]]
            if not _walk_starts(v, params[_WALK_RATIO], params[_WALK_KM], components):
                v[M_LEG_LEFT] = params[_LEG_STEPS]
            v[M_ESCAPES] += 1
        elif v[M_WALKING] > 0:
            _walk_heading(v, obs[k], reading, params[_MAGNITUDES])
        if v[M_LEG_LEFT] > 0 or v[M_WALKING] > 0:
            on_leg += 1
    return on_leg


@numba.njit(cache=True)
def _walk_starts(v, ratio, walk_km, components):  # pragma: no cover - compiled
    """Start a valley walk from memory row ``v`` if its trap is a valley (module docstring, step 5), heading to
    the side of the escape leg's heading; whether it did."""
    count = min(int(v[M_HISTORY_COUNT]), WALK_WINDOW)
    if ratio <= 0.0 or v[M_WALKS] >= MAX_WALKS or count < WALK_MIN_READINGS:
        return False
    # least squares of the readings on the places: with both centred, G = S_rp S_pp⁻¹ (components × 2)
    mean = np.zeros(5)
    for j in range(count):
        mean += v[M_HISTORY + 5 * j:M_HISTORY + 5 * j + 5]
    mean /= count
    spp = np.zeros((2, 2))
    srp = np.zeros((components, 2))
    for j in range(count):
        d = v[M_HISTORY + 5 * j:M_HISTORY + 5 * j + 5] - mean
        spp += np.outer(d[:2], d[:2])
        srp += np.outer(d[2:2 + components], d[:2])
    det = spp[0, 0] * spp[1, 1] - spp[0, 1] ** 2
    if not det > 1e-9 * (spp[0, 0] + spp[1, 1]) ** 2:
        return False  # the places lie on a line: no gradient across it
    inverse = np.array([[spp[1, 1], -spp[0, 1]], [-spp[0, 1], spp[0, 0]]]) / det
    g = srp @ inverse
    a = g.T @ g  # its eigenvalues are the squared singular values of g
    half_trace = 0.5 * (a[0, 0] + a[1, 1])
    spread = np.sqrt(max(half_trace ** 2 - (a[0, 0] * a[1, 1] - a[0, 1] ** 2), 0.0))
    strong, weak = half_trace + spread, half_trace - spread
    if not strong > 0.0 or np.sqrt(max(weak, 0.0) / strong) >= ratio:
        return False
    if abs(a[0, 1]) > 1e-12 * strong:
        sn, se = strong - a[1, 1], a[0, 1]
    else:
        sn, se = (1.0, 0.0) if a[0, 0] >= a[1, 1] else (0.0, 1.0)
    norm = np.hypot(sn, se)
    sn, se = sn / norm, se / norm
    across = g @ np.array([sn, se]) / strong
    side = 1.0 if np.cos(np.arctan2(sn, -se) - v[M_LEG_HEADING]) >= 0.0 else -1.0
    v[M_WALKING], v[M_SIGN], v[M_WEAK_N], v[M_WEAK_E], v[M_STRONG_N], v[M_STRONG_E] = 1, side, -se, sn, sn, se
    v[M_ACROSS:M_ACROSS + 3] = 0.0
    v[M_ACROSS:M_ACROSS + components] = across
    v[M_TRAP_M], v[M_WALKED], v[M_WALK_LEN], v[M_REVERSED] = v[M_LOWEST], 0.0, walk_km, 0
    v[M_WALKS] += 1
    v[M_LEG_HEADING] = np.arctan2(side * sn, -side * se)
    return True


@numba.njit(cache=True, inline="always")
def _walk_ends(v, step_km):  # pragma: no cover - compiled
    """Count a step of the walk of memory row ``v``; it ends (True) where the smoothed ``m`` found a deeper part
    of the valley or the walk ran out, and turns back once first."""
    v[M_WALKED] += step_km
    if v[M_SMOOTHED] < (1.0 - WALK_FOUND) * v[M_TRAP_M]:
        v[M_WALKING] = 0
    elif v[M_WALKED] > v[M_WALK_LEN]:
        if v[M_REVERSED] == 0:
            v[M_REVERSED], v[M_SIGN], v[M_WALKED], v[M_WALK_LEN] = 1, -v[M_SIGN], 0.0, 2.0 * v[M_WALK_LEN]
        else:
            v[M_WALKING] = 0
    return v[M_WALKING] == 0


@numba.njit(cache=True, inline="always")
def _walk_heading(v, obs, reading, magnitudes):  # pragma: no cover - compiled
    """The heading of a walk's next step: along the valley to its side, turned onto the floor by the fit's
    across-valley offset to the target's signature."""
    if magnitudes:
        across = (v[M_ACROSS] * (np.hypot(obs[3], obs[4]) - reading[0]) + v[M_ACROSS + 1] * (obs[5] - reading[1]))
    else:
        across = (v[M_ACROSS] * (obs[3] - reading[0]) + v[M_ACROSS + 1] * (obs[4] - reading[1])
                  + v[M_ACROSS + 2] * (obs[5] - reading[2]))
    pull = min(1.0, max(-1.0, across / WALK_GAIN_KM))
    v[M_LEG_HEADING] = np.arctan2(v[M_SIGN] * v[M_WEAK_E] + pull * v[M_STRONG_E],
                                  v[M_SIGN] * v[M_WEAK_N] + pull * v[M_STRONG_N])


@numba.njit(cache=True, inline="always")
def _revisits(v, radius):  # pragma: no cover - compiled
    """Whether the vehicle of memory row ``v`` is back within ``radius`` km of a trap it remembers, past the grace
    after its last fresh start (``radius`` 0: never)."""
    if radius <= 0.0 or v[M_SINCE_FRESH] <= REVISIT_GRACE:
        return False
    for j in range(min(int(v[M_TRAPS]), MAX_TRAPS)):
        if np.hypot(v[M_N] - v[M_TRAP_N + 2 * j], v[M_E] - v[M_TRAP_N + 2 * j + 1]) < radius:
            return True
    return False


@numba.njit(cache=True)
def _steer(action, memory, params):  # pragma: no cover - compiled
    """The action of the rows on a leg: turn onto the leg's heading, the longest step."""
    for k in range(action.shape[0]):
        if memory[k, M_LEG_LEFT] > 0 or memory[k, M_WALKING] > 0:
            aim = memory[k, M_LEG_HEADING] if params[_ABSOLUTE] else memory[k, M_LEG_HEADING] - memory[k, M_HEADING]
            turn = np.arctan2(np.sin(aim), np.cos(aim))
            action[k, 0] = min(1.0, max(-1.0, turn / params[_TURN_MAX]))
            action[k, 1] = 1.0


def _compares_magnitudes(sensor: Sensor) -> bool:
    """Whether ``m`` compares H and Z rather than X, Y and Z: for a body-frame reading, and for one with a
    heading reference, whose error leaves H·ε in X and Y at the target itself (~100 nT at 0.3°), inside the
    end game of a short task and so read as being stuck there (tried: on a 5 nT sensor it lost more targets
    than it won, docs/navigators.md)."""
    return sensor.body_frame or sensor.observes_heading
