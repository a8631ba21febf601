"""Input kinds: what a learned policy sees, one class each, and the one step both training and
inference call.

A learned navigator sees its observations and its own past actions. Each kind turns
them, step by step, into the policy's input vector; :class:`geomagnav.inputs.env.InputEnv` calls
:meth:`InputKind.step` while training and :class:`geomagnav.agents.learned.LearnedNavigator` calls it
at evaluation, so the two cannot drift apart. A new kind is one subclass here, registered in
:data:`INPUT_KINDS`; ``geomagnav train --inputs`` offers every registered name.

| kind | width | estimator | privileged | what |
|---|---|---|---|---|
| ``observation`` | 6 | no | no | the paper's [X_j, Y_j, Z_j, X_t, Y_t, Z_t] (nT) |
| ``navigator-features`` | 14 | no | no | + what is left, the last field change and action (:mod:`.features`) |
| ``estimator-features`` | 35 | yes | no | + the navigator's own field fit (:mod:`.estimator`) |
| ``estimator-uncertainty`` | 49 | yes | no | + where an unweighted fit puts the target, its error ellipse |
| ``estimator-uncertainty-heading`` | 51 | yes | no | heading reference only: + cos, sin of the observed heading |
| ``estimator-uncertainty-heading-oracle`` | 51 | yes | yes | + cos, sin of the true heading (analysis only) |
| ``ned-world`` | 43 | yes | no | ned only: ``estimator-uncertainty`` without the raw magnitudes (any region) |
| ``ned-world-heading`` | 45 | yes | no | heading reference only: ``estimator-uncertainty-heading`` without them |
| ``strapdown-world`` | 45 | yes | no | strapdown only: the magnetic frame, no raw magnitudes (below) |
| ``strapdown-kalman`` | 54 | yes | no | strapdown only: ``strapdown-world`` + the aim of ``kalman``'s filter (below) |

``estimator-uncertainty-heading`` is ``estimator-uncertainty-heading-oracle`` with the heading that a sensor's
heading reference observes (``heading-ref``, observation 6, its error included) in place of the truth: the
estimator dead-reckons from the observed heading at the start, so its fit is in NED as far as that heading is
right, and the policy sees cos, sin of its dead-reckoned heading.

The world kinds leave out the six absolute components (features 0–5 of ``navigator-features``): the
field's size and sign change over the globe (Z < 0 south of the magnetic equator, > 0 north of it),
so a policy that saw them would learn the regions it trained in rather than how to navigate.

``strapdown-world`` is made for a strapdown magnetometer anywhere on Earth. Its reading (forward,
right, down) gives the magnetic heading μ = atan2(−B_right, B_forward) and the rotation-invariant
H = |B_horizontal| and Z; the target's signature gives H_t, Z_t and its declination D_t. The navigator
takes φ̂₀ = μ₀ + D_t as its initial geographic heading (off by the declination difference between
start and target, a few degrees) and dead-reckons from it with its own turns. Its field estimator
fits (H, 0, Z) against (H_t, 0, Z_t) — the magnetic frame, in which the unknown local declination
drops out — and the policy sees no absolute magnitude (they change size and sign over the globe):

| features | meaning | unit |
|---|---|---|
| 0–7 | features 6–13 of ``navigator-features`` on (H, 0, Z): what is left, the last change, the last action | nT, — |
| 8–42 | the estimator's 35 ``estimator-uncertainty`` outputs on (H, 0, Z) | see :mod:`.estimator` |
| 43–44 | cos, sin of the dead-reckoned heading φ̂ (from φ̂₀ = μ₀ + D_t) | — |

``strapdown-kalman`` adds, as 45–53, the nine aim features of the Kalman filter that the map-free
``kalman`` navigator steers by (:mod:`.tracker`: H, Z and their gradient tracked at the vehicle, in the same
own frame): where its linearization puts the target, its aim, its error ellipse. A student of ``kalman``
on them sees what its teacher steers by; on ``strapdown-world`` it must rebuild that from a window fit.

A kind can be configured (:class:`InputOptions`, stored in a model's card as ``input_options``): the residual
floor of the estimator's error-ellipse features, and the reach at which the length-like inputs level off. A
model is flown with the options it was trained with.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np

from geomagnav.envs.sensor import get_sensor, magnetic_frame_kernel
from geomagnav.inputs import tracker
from geomagnav.inputs.estimator import (
    N_EST_FEATURES,
    N_UNCERTAINTY_FEATURES,
    P_REACH,
    PARAMS,
    PER_FIT,
    S_HEADING,
    S_N,
    STATE_DIM,
    empty_state,
    estimator_kernel,
    estimator_step,
    heading_features,
)
from geomagnav.inputs.features import (
    N_ESTIMATOR_INPUTS,
    N_FEATURES,
    N_UNCERTAINTY_INPUTS,
    navigator_features,
    navigator_features_kernel,
)
from geomagnav.inputs.options import InputOptions


@dataclass
class InputState:
    """What a kind remembers of N vehicles between steps: the last observation (N, 6) nT, the last
    action (N, 2) and, for the estimator kinds, the estimator's state (N, STATE_DIM)."""

    previous_obs: np.ndarray
    previous_action: np.ndarray
    estimator: np.ndarray | None = None

    def copy(self) -> InputState:
        return InputState(self.previous_obs.copy(), self.previous_action.copy(),
                          None if self.estimator is None else self.estimator.copy())


class InputKind:
    """One kind of policy input. Subclasses set the class attributes and, beyond the observation,
    :meth:`_features`."""

    options: InputOptions = InputOptions()
    """How this instance computes its inputs (:meth:`configured`)."""
    params: np.ndarray = PARAMS
    """The estimator kernel's parameters for :attr:`options`."""

    readings: ClassVar[tuple[str, ...]] = ("ned", "body")
    """The axes of the readings this kind can interpret (:attr:`geomagnav.envs.sensor.Sensor.reading`)."""
    reads_heading: ClassVar[bool] = False
    """Reads the heading that the sensor's heading reference observes (observation 6)."""

    name: ClassVar[str]
    width: ClassVar[int]
    summary: ClassVar[str]
    """One line for ``geomagnav train --help``."""
    needs_estimator: ClassVar[bool] = False
    privileged: ClassVar[bool] = False
    """Reads the truth (the core's heading): its navigators are named ``NAME-heading-oracle`` and must
    be bound to the core."""
    long_fit: ClassVar[int | None] = None
    """Column of the first of the long fit's 10 estimator features (its Δp* bearing at +3, its RMS
    residual at +9; :mod:`.estimator`): what a noise-gated pair reads its sensor's noise from. None
    without an estimator."""

    @classmethod
    def reads(cls, sensor: str) -> bool:
        """Whether this kind can read the observations of the registered sensor ``sensor``."""
        s = get_sensor(sensor)
        return s.reading in cls.readings and (s.observes_heading or not cls.reads_heading)

    @classmethod
    def sensor_names(cls) -> list[str]:
        """The registered sensors this kind reads."""
        from geomagnav.envs.sensor import SENSORS

        return [name for name in SENSORS if cls.reads(name)]

    def configured(self, options: InputOptions) -> InputKind:
        """This kind computing its inputs with ``options`` (the registered instance is not changed)."""
        kind = copy.copy(self)
        kind.options, kind.params = options, options.params()
        return kind

    def start(self, n: int) -> InputState:
        """The memory of ``n`` vehicles before their first observation."""
        return InputState(np.zeros((n, 6)), np.zeros((n, 2)), empty_state(n) if self.needs_estimator else None)

    def step(self, state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
             active: np.ndarray | None = None, heading: np.ndarray | None = None) -> np.ndarray:
        """The inputs (N, width) float32 of vehicles that took ``action`` (N, 2) and now observe ``obs``
        (N, 6) nT, or (N, 7) with a heading reference's heading; rows with ``fresh`` begin an episode at
        ``obs`` (their action is ignored).

        ``state`` is updated in place for the ``active`` rows (default all); the other rows keep it and
        their inputs are not meaningful. ``heading`` (N,) rad: the true heading, for privileged kinds only;
        a kind that :attr:`reads_heading` takes observation 6 (or ``heading``, the observed one, where the
        observation given is its first six columns).
        """
        obs = np.asarray(obs, dtype=np.float64)
        action = np.asarray(action, dtype=np.float64)
        if self.reads_heading and obs.shape[-1] == 7:
            heading = obs[:, 6]
        obs = obs[:, :6]
        if self.privileged and heading is None:
            raise ValueError(f"inputs {self.name!r} read the true heading: pass the core's heading")
        if self.reads_heading and heading is None:
            raise ValueError(f"inputs {self.name!r} read a heading reference's heading: observations (N, 7)")
        x = self._features(state, obs, action, np.asarray(fresh, dtype=bool), active, heading)
        rows = slice(None) if active is None else np.asarray(active, dtype=bool)
        state.previous_obs[rows] = obs[rows]
        state.previous_action[rows] = action[rows]
        return x.astype(np.float32)

    def _features(self, state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
                  active: np.ndarray | None, heading: np.ndarray | None) -> np.ndarray:
        return obs


class Observation(InputKind):
    name, width = "observation", 6
    summary = "the paper's 6 observations only"


class NavigatorFeatures(InputKind):
    name, width = "navigator-features", N_FEATURES
    summary = "the 6 observations, what is left to converge, the last field change and action"

    def _features(self, state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
                  active: np.ndarray | None, heading: np.ndarray | None) -> np.ndarray:
        return navigator_features(obs, state.previous_obs, action, fresh)


def _kernel_args(state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
                 active: np.ndarray | None) -> tuple[np.ndarray, ...]:
    """(obs, previous obs, action, fresh, active, estimator state) as the compiled input kernels take them."""
    n = len(obs)
    return (np.ascontiguousarray(obs, dtype=np.float64), np.ascontiguousarray(state.previous_obs, dtype=np.float64),
            np.ascontiguousarray(action, dtype=np.float64), np.ascontiguousarray(fresh, dtype=np.bool_),
            np.ones(n, dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_),
            state.estimator)


@numba.njit(cache=True)
def _estimator_inputs_kernel(obs, previous, action, fresh, active, estimator, p, out):  # pragma: no cover - compiled
    """``navigator-features`` and the estimator's features side by side into ``out`` (N, 14 + 21 or 35)
    float64 in one compiled call: as NumPy-level calls (their conversions, allocations and the
    concatenation) they cost ~5 µs of a single vehicle's 30 µs decision budget."""
    n = obs.shape[0]
    own = np.empty((n, N_FEATURES), dtype=np.float32)
    navigator_features_kernel(obs, previous, action, fresh, own)
    fit = np.zeros((n, out.shape[1] - N_FEATURES))
    estimator_kernel(estimator, obs, action, fresh, active, p, fit)
    for k in range(n):
        for c in range(N_FEATURES):
            out[k, c] = own[k, c]
        for c in range(fit.shape[1]):
            out[k, N_FEATURES + c] = fit[k, c]


class EstimatorFeatures(NavigatorFeatures):
    name, width, needs_estimator = "estimator-features", N_ESTIMATOR_INPUTS, True
    long_fit = N_FEATURES + PER_FIT
    readings = ("ned",)  # its fit dead-reckons in a frame where the readings of a turning hull would spin
    summary = "navigator-features plus the navigator's own field estimator's fit"
    uncertainty: ClassVar[bool] = False

    def _features(self, state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
                  active: np.ndarray | None, heading: np.ndarray | None) -> np.ndarray:
        assert state.estimator is not None
        if heading is None:
            n = len(obs)
            # zeros, not empty: the kernel leaves rows not active alone, and uninitialized memory there can
            # overflow the float32 cast of step()
            out = np.zeros((n, N_FEATURES + (N_UNCERTAINTY_FEATURES if self.uncertainty else N_EST_FEATURES)))
            _estimator_inputs_kernel(*_kernel_args(state, obs, action, fresh, active), self.params, out)
            return out
        est = estimator_step(state.estimator, obs, action, fresh, active=active, uncertainty=self.uncertainty,
                             initial_heading=heading, p=self.params)
        parts = [super()._features(state, obs, action, fresh, active, heading), est]
        parts.append(heading_features(state.estimator))
        return np.concatenate(parts, axis=1)


class EstimatorUncertainty(EstimatorFeatures):
    name, width, uncertainty = "estimator-uncertainty", N_UNCERTAINTY_INPUTS, True
    summary = "estimator-features plus that fit's uncertainty"


class EstimatorUncertaintyHeading(EstimatorUncertainty):
    name, width, reads_heading = "estimator-uncertainty-heading", N_UNCERTAINTY_INPUTS + 2, True
    summary = "heading reference only: estimator-uncertainty plus the heading the reference observes"


class EstimatorUncertaintyHeadingOracle(EstimatorUncertainty):
    name, width, privileged = "estimator-uncertainty-heading-oracle", N_UNCERTAINTY_INPUTS + 2, True
    summary = "privileged, an analysis: estimator-uncertainty plus the vehicle's true heading"


class NedWorld(EstimatorUncertainty):
    name, width = "ned-world", N_UNCERTAINTY_INPUTS - 6
    long_fit = N_FEATURES + PER_FIT - 6
    summary = "ned only: estimator-uncertainty without the absolute magnitudes (any region)"

    def _features(self, state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
                  active: np.ndarray | None, heading: np.ndarray | None) -> np.ndarray:
        return super()._features(state, obs, action, fresh, active, heading)[:, 6:]


class NedWorldHeading(NedWorld):
    name, width, reads_heading = "ned-world-heading", N_UNCERTAINTY_INPUTS + 2 - 6, True
    summary = "heading reference only: estimator-uncertainty-heading without the absolute magnitudes (any region)"


@numba.njit(cache=True)
def _strapdown_world_kernel(obs, previous, action, fresh, active, estimator, p, out):  # pragma: no cover - compiled
    """All of :class:`StrapdownWorld`'s inputs (N, 45) float64 into ``out`` in one compiled call: both
    magnetic frames, ``navigator-features`` on them, the estimator (dead-reckoning fresh rows from
    μ₀ + D_t) and the heading's cos, sin. Done as NumPy-level calls with their allocations and checks it
    cost ~11 µs of a single vehicle's 30 µs decision budget. Returns the observation's magnetic frame
    (N, 6), for kernels that build on these inputs."""
    n = obs.shape[0]
    magnetic, heading0 = np.zeros((n, 6)), np.empty(n)
    previous_magnetic, unused = np.zeros((n, 6)), np.empty(n)
    own = np.empty((n, N_FEATURES), dtype=np.float32)
    magnetic_frame_kernel(obs, magnetic, heading0)
    magnetic_frame_kernel(previous, previous_magnetic, unused)
    navigator_features_kernel(magnetic, previous_magnetic, action, fresh, own)
    fit = np.zeros((n, N_UNCERTAINTY_FEATURES))
    estimator_kernel(estimator, magnetic, action, fresh, active, p, fit)
    for k in range(n):
        for c in range(8):
            out[k, c] = own[k, 6 + c]
        for c in range(N_UNCERTAINTY_FEATURES):
            out[k, 8 + c] = fit[k, c]
        if fresh[k] and active[k]:
            estimator[k, S_HEADING] = heading0[k]
        out[k, 8 + N_UNCERTAINTY_FEATURES] = math.cos(estimator[k, S_HEADING])
        out[k, 9 + N_UNCERTAINTY_FEATURES] = math.sin(estimator[k, S_HEADING])
    return magnetic


class StrapdownWorld(InputKind):
    name, width, needs_estimator = "strapdown-world", 8 + N_UNCERTAINTY_INPUTS - N_FEATURES + 2, True
    long_fit = 8 + PER_FIT
    readings = ("body",)
    summary = "strapdown only: the magnetic frame and its own field fit, no raw magnitudes (any region)"

    def _features(self, state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
                  active: np.ndarray | None, heading: np.ndarray | None) -> np.ndarray:
        assert state.estimator is not None
        n = len(obs)
        out = np.zeros((n, self.width))  # rows not active stay 0 (see EstimatorFeatures)
        _strapdown_world_kernel(*_kernel_args(state, obs, action, fresh, active), self.params, out)
        return out


@numba.njit(cache=True)
def _strapdown_kalman_kernel(obs, previous, action, fresh, active, estimator, p, out):  # pragma: no cover - compiled
    """All of :class:`StrapdownKalman`'s inputs (N, 54): :class:`StrapdownWorld`'s, then the filter of
    :mod:`.tracker` (its state after the estimator's, at column ``STATE_DIM``) stepped on the reading's
    (H, Z) at the dead-reckoned position, and its aim features."""
    magnetic = _strapdown_world_kernel(obs, previous, action, fresh, active, estimator, p, out)
    n = obs.shape[0]
    reading, target = np.empty((n, 2)), np.empty((n, 2))
    for k in range(n):
        reading[k, 0], reading[k, 1] = magnetic[k, 0], magnetic[k, 2]
        target[k, 0], target[k, 1] = magnetic[k, 3], magnetic[k, 5]
    tracker.track_kernel(estimator, STATE_DIM, reading, estimator[:, S_N:S_N + 2], fresh, active)
    first = out.shape[1] - tracker.N_AIM_FEATURES
    for k in range(n):
        if active[k]:
            tracker.aim_features(estimator[k], STATE_DIM, target[k], estimator[k, S_HEADING], p[P_REACH], out[k],
                                 first)


class StrapdownKalman(StrapdownWorld):
    name, width = "strapdown-kalman", StrapdownWorld.width + tracker.N_AIM_FEATURES
    summary = "strapdown only: strapdown-world plus the aim of kalman's filter of H, Z and their gradient"

    def start(self, n: int) -> InputState:
        return InputState(np.zeros((n, 6)), np.zeros((n, 2)), np.zeros((n, STATE_DIM + tracker.TRACK_DIM)))

    def _features(self, state: InputState, obs: np.ndarray, action: np.ndarray, fresh: np.ndarray,
                  active: np.ndarray | None, heading: np.ndarray | None) -> np.ndarray:
        assert state.estimator is not None
        out = np.zeros((len(obs), self.width))  # rows not active stay 0 (see EstimatorFeatures)
        _strapdown_kalman_kernel(*_kernel_args(state, obs, action, fresh, active), self.params, out)
        return out


INPUT_KINDS: dict[str, InputKind] = {kind.name: kind() for kind in (
    Observation, NavigatorFeatures, EstimatorFeatures, EstimatorUncertainty, EstimatorUncertaintyHeading,
    EstimatorUncertaintyHeadingOracle, NedWorld, NedWorldHeading, StrapdownWorld, StrapdownKalman)}


def input_kind(name: str, sensor: str | None = None, options: InputOptions | None = None) -> InputKind:
    """The registered kind called ``name`` (configured with ``options``, if given); with ``sensor``, ValueError
    (one line) unless the kind reads that sensor (e.g. the NED field estimator under a strapdown magnetometer)."""
    kind = INPUT_KINDS.get(name)
    if kind is None:
        raise ValueError(f"unknown policy inputs {name!r}; choose from {', '.join(INPUT_KINDS)}")
    if sensor is not None and not kind.reads(sensor):
        usable = ", ".join(k.name for k in INPUT_KINDS.values() if k.reads(sensor))
        raise ValueError(f"policy inputs {name!r} read the {' or '.join(kind.sensor_names())} sensor, not {sensor}; "
                         f"under the {sensor} sensor use --inputs {usable}")
    return kind if options is None or options == kind.options else kind.configured(options)


__all__ = ["INPUT_KINDS", "InputKind", "InputOptions", "InputState", "input_kind"]
