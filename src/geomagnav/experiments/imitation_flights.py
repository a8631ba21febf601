"""The flights of a DAgger round (:mod:`geomagnav.experiments.imitate`): the teachers whose actions are the
labels, the lead that flies each episode's first steps, one round's inputs and labels, and its cut into
episodes.

The teacher runs alongside whoever flies (itself in round 0, the student later, the lead at each
episode's start) on the same measurements; a teacher that dead-reckons its own moves is told the moves
flown.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from geomagnav.agents.base import Navigator
from geomagnav.agents.classical.filter_oracle import FilterOracle, MagneticFilterOracle
from geomagnav.agents.classical.fit import Fit
from geomagnav.agents.classical.kalman import Kalman
from geomagnav.agents.classical.map_oracle import MapOracle
from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.envs import NavConfig
from geomagnav.experiments.flatness import rounding_twin
from geomagnav.experiments.imitation_config import ImitationConfig
from geomagnav.experiments.train import EpisodeLog, training_env
from geomagnav.inputs.env import InputEnv

TEACHERS: dict[str, Callable[..., Navigator]] = {"filter-oracle": FilterOracle,
                                                 "magnetic-filter-oracle": MagneticFilterOracle,
                                                 # map-free: the filter's options are not its own
                                                 "fit": lambda **filter_options: Fit(),
                                                 "kalman": lambda **filter_options: Kalman(),
                                                 # knows the map, crust included: on a crustal field its label
                                                 # is the way to the target, where a local gradient's is not
                                                 "map-oracle": lambda **filter_options: MapOracle()}


class LabelledEpisode(NamedTuple):
    """One vehicle's episode of a round, as the student is fitted to it."""

    inputs: np.ndarray
    """(T, D) the student's inputs."""
    labels: np.ndarray
    """(T, 2) the teacher's (or the lead's) actions."""
    moves: np.ndarray | None = None
    """(T, D) how far a float32 unit of the readings moved each input (``flatness_along = "rounding"``; else None)."""


class Round(NamedTuple):
    """What one round collects, time-major: (T, N, ·) of ``num_envs`` vehicles."""

    inputs: np.ndarray
    labels: np.ndarray
    starts: np.ndarray
    """(T, N) episode starts."""
    moves: np.ndarray | None = None
    """(T, N, D) the inputs' rounding moves (:attr:`LabelledEpisode.moves`)."""


def collect(nav: NavConfig, inputs: str, icfg: ImitationConfig, seed: int, student: Any | None,
            log: EpisodeLog | None = None, t0: int = 0, env: InputEnv | None = None) -> Round:
    """One round: inputs (T, N, D), teacher actions (T, N, 2), episode starts (T, N) and, for a penalty along
    the rounding (``icfg.flatness_along``), the inputs' rounding moves (T, N, D): a twin of the inputs fed readings
    perturbed by a float32 unit (:func:`~geomagnav.experiments.flatness.rounding_twin`, drawn from ``seed``).

    The teacher flies when ``student`` is None; otherwise the student flies and the teacher only
    labels; with ``icfg.lead`` that model flies each episode until its pair's gate would hand over (the
    labels there its moves; :attr:`ImitationConfig.lead`). Finished episodes go to ``log`` (timesteps
    counted from ``t0``). ``env``: the round's env (``training_env(icfg.num_envs, nav, inputs)``) to
    reuse, reset by ``seed`` as a new one would be (the same round, tested); building it costs seconds
    for the world's regions.
    """
    env = env if env is not None else training_env(icfg.num_envs, nav, inputs)
    along = icfg.flatness > 0 and icfg.flatness_along == "rounding"
    env.twin = rounding_twin(seed) if along else None
    core = env.env  # the teacher reads the truth from the core beneath the student's inputs
    teacher = TEACHERS[icfg.teacher](margin=icfg.teacher_margin, forgetting=icfg.teacher_forgetting,
                                     linearization=icfg.teacher_linearization, weave_deg=icfg.teacher_weave_deg)
    teacher.bind(core)
    lead = lead_navigator(icfg.lead, nav) if icfg.lead else None
    x = env.reset(seed=seed)
    n = icfg.num_envs
    start = np.ones(n, bool)
    t_state: Any = None
    s_state: Any = None
    l_state: Any = None
    handed = np.zeros(n, bool)  # per vehicle: the lead has handed its episode over
    ret, length = np.zeros(n), np.zeros(n, np.int64)
    xs, ys, starts, moves = [], [], [], []
    for t in range(icfg.steps):
        label, t_state = teacher.predict(core.obs.copy(), t_state, start.copy())
        xs.append(np.asarray(x, np.float32))
        if along:
            moves.append(np.asarray(env.twin_inputs, np.float32) - xs[-1])
        ys.append(label)
        starts.append(start.copy())
        action = label
        if student is not None:
            action, s_state = student.predict(x, s_state, start.copy(), deterministic=True)
        if lead is not None:
            # the lead runs every step (its memory must be the vehicle's when an episode begins) and flies
            # until the pair's gate would hand over; the student learns those steps as the lead's moves
            led, l_state = lead.predict(core.obs.copy(), l_state, start.copy(), deterministic=True)
            handed = np.where(start, False, handed) | (length >= icfg.lead_steps)
            leading = ~handed[:, None]
            action, ys[-1] = np.where(leading, led, action), np.where(leading, led, label)
        if student is not None or lead is not None:
            t_state = teacher.taken(t_state, action)  # a teacher that dead-reckons counts the move flown
        x, reward, terminated, truncated, info = env.step(action)
        start = np.asarray(terminated | truncated, bool)
        ret += reward
        length += 1
        if log is not None:
            for i in np.flatnonzero(start):
                log.episode(t0 + (t + 1) * n, int(i), bool(info["success"][i]), float(ret[i]), int(length[i]))
        ret[start], length[start] = 0.0, 0
    env.twin = None
    return Round(np.stack(xs), np.stack(ys), np.stack(starts), np.stack(moves) if along else None)


def lead_navigator(model: str, nav: NavConfig) -> LearnedNavigator:
    """The learned navigator of ``model`` (a shipped name or a card's path) that flies episodes' first
    steps: one model with a field estimator (a pair's member) that reads ``nav``'s sensor."""
    lead = load_learned_navigator("ppo-lstm", model, sensor=nav.sensor)
    if not isinstance(lead, LearnedNavigator) or lead.kind.long_fit is None:
        raise ValueError(f"a lead is one learned model with estimator inputs (a noise-gated pair's member), "
                         f"not {model}")
    return lead


def episodes(x: np.ndarray, y: np.ndarray, starts: np.ndarray,
             moves: np.ndarray | None = None) -> list[LabelledEpisode]:
    """Cut a round (T, N, ·) into per-vehicle episodes (each begins at an episode start)."""
    out = []
    for i in range(x.shape[1]):
        cuts = [*np.flatnonzero(starts[:, i]), len(x)]
        out += [LabelledEpisode(x[a:b, i], y[a:b, i], None if moves is None else moves[a:b, i])
                for a, b in itertools.pairwise(cuts) if b > a]
    return out

