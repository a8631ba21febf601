"""The one navigator interface: Stable-Baselines3's ``predict``.

Every navigator maps a batch of observations (N, 6) — the reading and the target's X, Y, Z in nT, as
the sensor gives them (:mod:`geomagnav.envs.sensor`; a sensor with a heading reference appends its heading
as column 6) — to actions (N, 2) in [-1, 1], carrying its memory in ``state``. ``episode_start`` (N,) bool
marks the vehicles whose episode begins with this observation (their memory is reset). A
navigator sees its observations and its own past actions only; the exceptions are named
``*-oracle`` and receive the truth through :meth:`Navigator.bind`, never through ``info``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from geomagnav.envs.core import NavCore
from geomagnav.envs.sensor import SensorName, body_from_ned, get_sensor, ned_from_body


class Navigator(ABC):
    """Base class of all navigators (learned and classical)."""

    name: str = "navigator"
    privileged: bool = False
    """True for ``*-oracle`` navigators, which read the truth of the core they are bound to."""
    sensor: SensorName = "ned"
    """The magnetometer whose readings this navigator interprets (:mod:`geomagnav.envs.sensor`):
    a constructor argument of the classical navigators, a learned model's card. It also flies with a
    sensor whose observation extends this one's (:meth:`~geomagnav.envs.sensor.Sensor.feeds`)."""

    @abstractmethod
    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions (N, 2) for observations (N, 6), and the state to pass back next call."""

    def bind(self, core: NavCore) -> None:
        """Give a privileged navigator the core whose truth it may read; others only check that they
        read the core's sensor (its config, not its truth)."""
        check_same_sensor(self, core.config.sensor)

    def taken(self, state: Any, action: np.ndarray) -> Any:
        """The state to pass back next call when the vehicle took ``action`` (N, 2) after this navigator's
        last decision, not its own (a DAgger teacher beside the student that flies). Navigators that
        count their own moves (dead reckoning) must count this one; the default keeps ``state``."""
        return state


class WrappingNavigator(Navigator):
    """Base of a navigator that flies another, ``inner``, and counts moves itself: its state (of
    :attr:`state_type`) holds the action taken last (``action``) and the inner navigator's state (``inner``)."""

    inner: Navigator
    state_type: type

    def bind(self, core: NavCore) -> None:
        check_same_sensor(self, core.config.sensor)
        self.inner.bind(core)

    def taken(self, state: Any, action: np.ndarray) -> Any:
        """It counts ``action`` as its own last move, and so does the wrapped navigator."""
        if isinstance(state, self.state_type):
            state.action = np.asarray(action, dtype=np.float64).copy()
            state.inner = self.inner.taken(state.inner, action)
        return state


class OracleNavigator(Navigator):
    """Base of the ``*-oracle`` navigators: they read the truth of the core they are bound to."""

    privileged = True

    def __init__(self) -> None:
        self.core: NavCore | None = None

    def bind(self, core: NavCore) -> None:
        self.core = core
        self.sensor = core.config.sensor  # privileged: it reads the truth, heading included

    def ned_observation(self, obs: np.ndarray) -> np.ndarray:
        """Observations (N, 6) with the reading in true NED (privileged): a body reading rotated back by the
        bound core's true heading, a referenced one by its heading reference's true error."""
        core = self.bound_core()
        obs = obs[:, :6]
        if core.sensor.body_frame:
            return np.concatenate([ned_from_body(obs[:, :3], core.heading), obs[:, 3:]], axis=1)
        if core.sensor.observes_heading:
            return np.concatenate([body_from_ned(obs[:, :3], core.heading_error()), obs[:, 3:]], axis=1)
        return obs

    def bound_core(self) -> NavCore:
        if self.core is None:
            raise RuntimeError(f"{self.name} must be bound to the env core it navigates (navigator.bind(core))")
        return self.core


def check_same_sensor(navigator: Navigator, sensor: str) -> None:
    """ValueError (one line) unless ``navigator`` can read the magnetometer ``sensor`` (its own, or one whose
    observation extends its own)."""
    if not get_sensor(sensor).feeds(navigator.sensor):
        raise ValueError(f"{navigator.name} reads the {navigator.sensor} sensor but the env's sensor is {sensor}")


def as_batch(observation: np.ndarray, episode_start: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Observations as float64 (N, 6) and episode starts as bool (N,), checked. An observation of a sensor
    with a heading reference (N, 7) gives its first six columns (:func:`observed_heading` the seventh)."""
    obs = np.asarray(observation, dtype=np.float64)
    if obs.ndim == 1:
        obs = obs[None]
    if obs.ndim != 2 or obs.shape[1] not in (6, 7):
        raise ValueError(f"observations must have shape (N, 6), or (N, 7) with a heading, got {np.shape(observation)}")
    obs = obs[:, :6]
    n = len(obs)
    if episode_start is None:
        return obs, np.zeros(n, dtype=bool)
    starts = np.array(episode_start, dtype=bool).reshape(-1)  # a copy (np.broadcast_to costs ~7 µs a call)
    if starts.size == n:
        return obs, starts
    if starts.size == 1:
        return obs, np.full(n, starts[0])
    raise ValueError(f"episode_start must have one value or one per observation ({n}), got {starts.size}")


def observed_heading(observation: np.ndarray) -> np.ndarray | None:
    """The heading (N,) rad that a sensor with a heading reference observes (column 6), or None."""
    obs = np.asarray(observation, dtype=np.float64)
    obs = obs[None] if obs.ndim == 1 else obs
    return obs[:, 6].copy() if obs.ndim == 2 and obs.shape[1] == 7 else None


def heading_to_action(turn_rad: np.ndarray, step_km: np.ndarray, max_turn_rad: float = np.pi,
                      step_range_km: tuple[float, float] = (3.0, 5.0)) -> np.ndarray:
    """Relative turn (rad) and step length (km) -> the env's action in [-1, 1]²."""
    lo, hi = step_range_km
    a0 = np.clip(np.asarray(turn_rad) / max_turn_rad, -1.0, 1.0)
    a1 = np.clip((np.asarray(step_km) - (lo + hi) / 2) / ((hi - lo) / 2), -1.0, 1.0)
    return np.column_stack([a0, a1]).astype(np.float32)


def start_batch(observation: np.ndarray, state: Any, episode_start: np.ndarray | None, state_type: type,
                make_state: Callable[[int], Any], reset_rows: Callable[[Any, np.ndarray, np.ndarray], None]
                ) -> tuple[np.ndarray, Any]:
    """The checked observations and the navigator's state, with rows reset where episodes start.

    A missing (or foreign) state is made fresh with ``make_state(N)`` and all its rows reset.
    """
    obs, starts = as_batch(observation, episode_start)
    if not isinstance(state, state_type):
        state = make_state(len(obs))
        starts[:] = True
    if starts.any():
        reset_rows(state, obs, np.flatnonzero(starts))
    return obs, state
