"""A pair of learned navigators, one for a clean sensor and one for a noisy one, chosen by the
navigator's own reading of its sensor noise.

A policy trained at 100 nT forgets part of what a noise-free one knows (docs/learned.md: no single policy
trained on a mixture of noise levels matches both specialists). The navigator can tell which sensor it has:
the long fit of its own field estimator (:mod:`geomagnav.inputs.estimator`) reports its RMS residual, which
is well under 1 nT on a clean sensor and near σ on a noisy one (from step 4 on,
:func:`geomagnav.inputs.estimator.residual_rms`; on 300 tasks of seed 1: ≤ 0.05 nT without noise against
32–191 nT at 100 nT at step 4, 0.25 against 68–139 nT at step 11; with 3 degrees of freedom a 100 nT sensor
reads under 10 nT with probability ~1e-3, with the 6 of a fit along a line ~1e-5).

Both members see every observation and keep their own memory. Until the decision the ``lead`` member steers
(``quiet`` by default); at step ``decide_at_step`` (4 in every shipped card) each vehicle latches onto
``noisy`` if its residual exceeds ``threshold_nT``, or onto ``quiet``. The threshold is where one member
starts to fly better than the other, not merely a line between a clean sensor and a 100 nT one, and each
pair's card names its own (docs/learned.md, noise between the two): 3 nT for the strapdown default, whose
``kalman`` student loses ground fast from there on while its noisy member holds (on the training regions
every clean-sensor vehicle still flying at step 4 reads under 1 nT, 99 % under 0.03 nT); 30 nT for the NED
world pair, whose noise-free student flies better than its noisy member up to 40 nT; 5 nT for the
paper-region pair; 10 nT (:data:`DEFAULT_THRESHOLD_NT`) where a card names none.

A vehicle whose track is still nearly straight has no sound fit in two dimensions: with ``line_fit`` it is
read at step 4 like the others, by the fit along each axis its positions spread along; without it (the
paper-region pair's rule, the one its figures are measured with) it waits until it has turned enough, which
keeps half the vehicles with the lead for longer in the world's training regions (docs/learned.md).

Whichever member steers, both are told the action taken (their own next inputs contain it), so the other
one's memory stays that of the vehicle it rides in; once a vehicle has chosen, only its member runs (one
policy a decision). With ``lead="noisy"`` a noisy sensor's vehicle is flown by the noisy member from its
first step, exactly as that member alone would fly it. Nothing but the navigator's own observations and
actions enters: no ``info``, position or map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch
from geomagnav.agents.learned import FeatureState, LearnedNavigator
from geomagnav.envs.sensor import SensorName, get_sensor
from geomagnav.inputs import estimator as est

QUIET, NOISY, UNDECIDED = 0, 1, -1
#: The earliest step a gate decides at: a residual needs four readings (two parameters a component along a line).
MIN_DECIDE_STEP = 4
DEFAULT_THRESHOLD_NT = 10.0
"""The gate's residual above which a vehicle's sensor is noisy, where a pair's card names none (nT)."""
LEADS = ("quiet", "noisy")
"""Which member steers a vehicle until it has chosen (``lead``)."""


@dataclass
class GatedState:
    """The members' memories, each vehicle's choice (UNDECIDED, QUIET or NOISY), its step count (counted
    until the decision) and, once every vehicle has chosen the same member, that member."""

    quiet: FeatureState
    noisy: FeatureState
    choice: np.ndarray
    steps: np.ndarray
    single: int = UNDECIDED


def pair_sensor(quiet: SensorName, noisy: SensorName) -> SensorName | None:
    """The sensor a pair of members reading ``quiet`` and ``noisy`` flies: the one whose observation feeds both
    (a ``ned`` member beside a ``heading-ref`` one: ``heading-ref``, whose first six columns are ``ned``'s);
    None if neither does."""
    return next((s for s in (noisy, quiet) if get_sensor(s).feeds(quiet) and get_sensor(s).feeds(noisy)), None)


class NoiseGatedNavigator(Navigator):
    """``quiet`` steers on a clean sensor, ``noisy`` on a noisy one (see the module docstring)."""

    def __init__(self, name: str, quiet: LearnedNavigator, noisy: LearnedNavigator,
                 threshold_nT: float = DEFAULT_THRESHOLD_NT,
                 decide_at_step: int = 4, lead: str = "quiet", line_fit: bool = True) -> None:
        for member in (quiet, noisy):
            if member.kind.long_fit is None:
                raise ValueError(f"a gated pair needs members with estimator inputs, not {member.inputs!r}")
        if not (math.isfinite(threshold_nT) and threshold_nT > 0):  # NaN would never gate, -5 always
            raise ValueError(f"threshold_nT must be a number of nT > 0, got {threshold_nT}")
        if decide_at_step < MIN_DECIDE_STEP:
            raise ValueError(f"decide_at_step must be at least {MIN_DECIDE_STEP}, got {decide_at_step}")
        if lead not in LEADS:
            raise ValueError(f"lead must be one of {', '.join(LEADS)}, got {lead!r}")
        sensor = pair_sensor(quiet.sensor, noisy.sensor)
        if sensor is None:
            raise ValueError(f"a gated pair needs members that one sensor feeds, not {quiet.sensor} and {noisy.sensor}")
        self.name, self.quiet, self.noisy, self.sensor = name, quiet, noisy, sensor
        self.threshold_nT, self.decide_at_step = float(threshold_nT), int(decide_at_step)
        self.lead, self.line_fit = lead, bool(line_fit)
        self.inputs = noisy.inputs

    @property
    def members(self) -> list[LearnedNavigator]:
        """quiet and noisy."""
        return [self.quiet, self.noisy]

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, GatedState]:
        if isinstance(state, GatedState) and state.single != UNDECIDED and (
                episode_start is None or not (episode_start.any() if isinstance(episode_start, np.ndarray)
                                              else np.any(episode_start))):
            # every vehicle has chosen the same member: it alone runs, as fast as a single model, and
            # its own action is the one taken (nothing to tell the other). The state is the caller's own,
            # passed back (a new GatedState a decision cost ~1 µs of the 30 µs budget).
            if state.single == NOISY:
                action, state.noisy = self.noisy.predict(observation, state.noisy, episode_start, deterministic)
            else:
                action, state.quiet = self.quiet.predict(observation, state.quiet, episode_start, deterministic)
            return action, state
        # the members read the whole observation: one may read a heading reference's heading (its 7th column)
        obs = np.asarray(observation, dtype=np.float64)
        _, starts = as_batch(obs, episode_start)
        n = len(starts)
        obs = obs.reshape(n, -1)
        if not isinstance(state, GatedState):
            state = GatedState(None, None, np.full(n, UNDECIDED), np.zeros(n, dtype=np.int64))
            starts[:] = True
        choice = np.where(starts, UNDECIDED, state.choice)
        steps = np.where(starts, 0, state.steps)
        # a vehicle's other member stops once it has chosen: one policy per decision
        undecided = choice == UNDECIDED
        a_quiet, s_quiet = _predict_rows(self.quiet, obs, state.quiet, starts, undecided | (choice == QUIET),
                                         deterministic)
        a_noisy, s_noisy = _predict_rows(self.noisy, obs, state.noisy, starts, undecided | (choice == NOISY),
                                         deterministic)
        deciding = undecided & (steps >= self.decide_at_step)
        if not self.line_fit:
            deciding &= _plane_fit_exists(self.noisy, s_noisy.inputs)
        if deciding.any():
            assert s_noisy.memory.estimator is not None
            noisy = est.residual_rms(s_noisy.memory.estimator, est.LONG_FIT) > self.threshold_nT
            choice = np.where(deciding, np.where(noisy, NOISY, QUIET), choice)
        lead = NOISY if self.lead == "noisy" else QUIET
        steers = np.where(choice == UNDECIDED, lead, choice)[:, None]
        action = np.where(steers == NOISY, a_noisy, a_quiet).astype(np.float32)
        taken = action.astype(np.float64)
        single = int(choice[0]) if (choice == choice[0]).all() else UNDECIDED
        return action, GatedState(_told(s_quiet, taken), _told(s_noisy, taken), choice, steps + 1, single)

    def taken(self, state: Any, action: np.ndarray) -> Any:
        """``state`` with ``action`` (N, 2) told to both members, as a move of the vehicle they ride in."""
        if not isinstance(state, GatedState):
            return state
        taken = np.asarray(action, dtype=np.float64).reshape(-1, 2)
        return replace(state, quiet=_told(state.quiet, taken), noisy=_told(state.noisy, taken))


def _plane_fit_exists(member: LearnedNavigator, inputs: np.ndarray) -> np.ndarray:
    """Per vehicle whether ``member``'s long fit in two dimensions exists in its ``inputs`` (N, D): the cos,
    sin of the fit's Δp* bearing (estimator features 3, 4 of the fit) are both zero while it does not."""
    bearing = member.kind.long_fit + 3
    return (inputs[:, bearing] != 0) | (inputs[:, bearing + 1] != 0)


def _told(state: FeatureState, action: np.ndarray) -> FeatureState:
    """``state`` of a member whose vehicle took ``action`` (N, 2), whichever member chose it."""
    return replace(state, memory=replace(state.memory, previous_action=action))


def _predict_rows(member: LearnedNavigator, obs: np.ndarray, state: FeatureState | None, starts: np.ndarray,
                  rows: np.ndarray, deterministic: bool) -> tuple[np.ndarray, FeatureState]:
    """``member.predict`` on the vehicles ``rows`` only; the others keep their (unused) memory and get
    zero actions."""
    if state is None or rows.all():
        return member.predict(obs, state, starts, deterministic)
    action = np.zeros((len(obs), 2), dtype=np.float32)
    if not rows.any():
        return action, state  # nothing changes: the same (never mutated) memory
    idx = np.flatnonzero(rows)
    full = _map_rows(state, lambda a, axis: a.copy())
    sub_action, sub = member.predict(obs[idx], _map_rows(state, lambda a, axis: a.take(idx, axis)),
                                     starts[idx], deterministic)
    action[idx] = sub_action
    _scatter(full, sub, idx)
    return action, full


ROW_FIELDS = (("memory.previous_obs", 0), ("memory.previous_action", 0), ("memory.estimator", 0), ("inputs", 0),
              ("policy_state", 1))
"""The :class:`FeatureState` fields (``memory.X``: of its :class:`~geomagnav.inputs.kinds.InputState`) that
hold one row per vehicle, with the axis of the vehicles (the policy's LSTM state is (layers, N, hidden))."""


def _get(state: FeatureState, path: str) -> Any:
    for name in path.split("."):
        state = getattr(state, name)
    return state


def _map_rows(state: FeatureState, fn: Any) -> FeatureState:
    """A copy of ``state`` with ``fn(array, vehicle_axis)`` applied to every per-vehicle array."""
    changes: dict[str, Any] = {}
    for path, axis in ROW_FIELDS:
        value = _get(state, path)
        if isinstance(value, tuple):
            changes[path] = tuple(fn(v, axis) for v in value)
        elif value is not None:
            changes[path] = fn(value, axis)
    memory = {k.removeprefix("memory."): v for k, v in changes.items() if k.startswith("memory.")}
    top = {k: v for k, v in changes.items() if not k.startswith("memory.")}
    return replace(state, memory=replace(state.memory, **memory), **top)


def _scatter(full: FeatureState, sub: FeatureState, idx: np.ndarray) -> None:
    """Write the per-vehicle arrays of ``sub`` (the vehicles ``idx``) into those of ``full``."""
    for path, axis in ROW_FIELDS:
        target, source = _get(full, path), _get(sub, path)
        pairs = zip(target, source, strict=True) if isinstance(target, tuple) else [(target, source)]
        for t, s in pairs:
            if t is not None:
                if axis == 0:
                    t[idx] = s
                else:
                    t[:, idx] = s
