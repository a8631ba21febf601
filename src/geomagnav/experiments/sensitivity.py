"""How much a navigator's decisions move when its readings move by one unit of float32 rounding.

A navigator whose action depends on the last bit of a magnetometer reading gives results that belong to
the CPU and the library versions that computed them, not to the method: another machine rounds one
operation differently, and the episode flies elsewhere. This module measures it the way a user would
meet it. A flight is recorded once (by ``mpsc``, the map-free baseline, so that every navigator is
replayed on the same readings), then replayed open-loop into the navigator twice: as recorded, and with
every reading of every step multiplied by ``1 + δ·s``, s = ±1 drawn per component, δ = 1e-7 by default
(about one float32 unit: ~0.003 nT of a 30,000 nT component).

Which moves the navigator's memory counts (its dead reckoning, its fits, its last action) decides what is
measured. ``as_flown`` (the default): each step it is told the move the vehicle really made
(:meth:`~geomagnav.agents.base.Navigator.taken`), so its memory agrees with where the readings were taken
and only the readings differ between the two replays: this is the conditioning of its inputs and policy.
``own``: its memory counts its own actions, which in an open-loop replay were never flown; from the first
action that differs, the two replays' memories describe two different tracks, both contradicting the
readings, and the difference grows with the episode (the navigator's closed-loop dynamics driven open-loop,
not rounding).

| statistic | meaning |
|---|---|
| ``p90``, ``max`` | 90th percentile and largest change of an action over all steps (max over its two components) |
| ``changed`` | fraction of steps whose action moved by more than 1e-3 |
| ``gate_switches`` | for a noise-gated pair: fraction of vehicle-episodes whose gate chose another member |

``python -m geomagnav.experiments.sensitivity`` prints these for every shipped default navigator;
``--agent NAME [--model M] --sensor S`` for one navigator (a baseline, a teacher, a card), in the paper's region.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from geomagnav.agents.base import Navigator
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.sensor import DEFAULT_SENSOR
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import task_core
from geomagnav.field import FieldGrid, GridSpec, Region

RELATIVE = 1e-7
"""The perturbation of every reading, relative (about one float32 unit)."""
CHANGED = 1e-3
"""An action that moves by more than this has changed (a heading command of 0.2°, a step of 1 m)."""
VEHICLES = 12
"""Vehicles of the protocol's flight: 12 × 3 episodes, 36 vehicle-episodes, enough that one ill-conditioned
episode (a task that ends circling its target, where a float32 unit can turn a decision) is one in 36."""


@dataclass(frozen=True)
class Flight:
    """Readings to replay: ``obs`` (T, N, 6) nT, ``starts`` (T, N) episode starts, ``actions`` (T, N, 2) the moves
    flown after each reading, ``flying`` (T, N) whether the vehicle was still in its episode at that step (frozen
    vehicles' steps count in no statistic)."""

    obs: np.ndarray
    starts: np.ndarray
    actions: np.ndarray
    flying: np.ndarray


@dataclass(frozen=True)
class Sensitivity:
    """The statistics of the module docstring, over ``steps`` flying vehicle-steps."""

    p90: float
    max: float
    changed: float
    gate_switches: float
    steps: int


def record_flight(grid: FieldGrid, config: NavConfig, vehicles: int = 4, episodes: int = 3, steps: int = 60,
                  seed: int = 0, agent: str = "mpsc", region: Region | None = None,
                  as_evaluated: bool = True) -> Flight:
    """``episodes`` episodes of ``steps`` steps of ``vehicles`` random tasks (task seeds ``seed``, ``seed + 1``, …)
    flown by ``agent`` (a learned one: its model for ``region``, None the paper's), one after the other, as one
    replay. ``as_evaluated=False``: the tasks drawn as one set and every draw from the env's one stream (the
    flights :mod:`~geomagnav.experiments.flatness` measures its scale on, which shipped recipes name)."""
    navigator = make_navigator(agent, sensor=config.sensor, region=region)
    obs_t, starts_t, actions_t, flying_t = [], [], [], []
    for e in range(episodes):
        tasks = random_tasks(grid, vehicles, seed + e, *config.task_km, in_blocks=as_evaluated)
        core, obs = task_core(tasks, config, grid, seed + e, task_streams=as_evaluated)
        navigator.bind(core)
        state = None
        for t in range(steps):
            obs_t.append(np.asarray(obs, dtype=np.float64).copy())
            starts_t.append(np.full(vehicles, t == 0))
            flying_t.append(core.active.copy())
            action, state = navigator.predict(obs, state, starts_t[-1], deterministic=True)
            actions_t.append(np.asarray(action, dtype=np.float64).copy())
            obs = core.step(action)[0]
    return Flight(np.stack(obs_t), np.stack(starts_t), np.stack(actions_t), np.stack(flying_t))


def replay(navigator: Navigator, obs: np.ndarray, starts: np.ndarray,
           flown: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """The actions (T, N, 2) of ``navigator`` on the readings ``obs`` (T, N, 6) fed open-loop, and for a
    noise-gated pair each vehicle's choice of member (T, N) after each step (None for any other). ``flown``
    (T, N, 2): the moves its memory is told after each step (None: its own actions)."""
    state, actions, choices = None, [], []
    for t in range(len(obs)):
        action, state = navigator.predict(obs[t], state, starts[t], deterministic=True)
        actions.append(np.asarray(action, dtype=np.float64).reshape(-1, 2))
        if flown is not None:
            state = navigator.taken(state, flown[t])
        choice = getattr(state, "choice", None)
        choices.append(None if choice is None else np.asarray(choice).copy())
    return np.stack(actions), None if choices[0] is None else np.stack(choices)


def perturbed(obs: np.ndarray, relative: float = RELATIVE, seed: int | np.random.Generator = 0) -> np.ndarray:
    """``obs`` with every component multiplied by 1 ± ``relative`` (the sign drawn per component, from a generator
    of ``seed`` or from the generator given)."""
    sign = np.random.default_rng(seed).choice([-1.0, 1.0], size=np.shape(obs))
    return obs * (1.0 + relative * sign)


MEMORIES = ("as_flown", "own")
"""Which moves the navigator's memory counts in a replay (module docstring)."""


def measure(navigator: Navigator, flight: Flight, relative: float = RELATIVE, seed: int = 0,
            memory: str = "as_flown") -> Sensitivity:
    """The statistics of the module docstring for ``navigator`` on ``flight``."""
    if memory not in MEMORIES:
        raise ValueError(f"memory must be one of {', '.join(MEMORIES)}, got {memory!r}")
    flown = flight.actions if memory == "as_flown" else None
    base, base_choice = replay(navigator, flight.obs, flight.starts, flown)
    moved, moved_choice = replay(navigator, perturbed(flight.obs, relative, seed), flight.starts, flown)
    change = np.abs(moved - base).max(axis=2)[flight.flying]
    switches = 0.0
    if base_choice is not None and moved_choice is not None:
        # a vehicle-episode switched if its choice differs at any step it was still flying
        episode = np.cumsum(flight.starts[:, 0]) - 1  # (T,) the episode of each step
        differs = (base_choice != moved_choice) & flight.flying
        switched = [differs[episode == e].any(axis=0) for e in range(episode[-1] + 1)]
        switches = float(np.mean(switched))
    return Sensitivity(float(np.percentile(change, 90)), float(change.max()), float((change > CHANGED).mean()),
                       switches, int(change.size))


WORLD_REGION = Region(40, 50, -107.5, -97.5)
"""Where the NED world defaults are measured: training region T25 (``geomagnav.field.world``), none held out."""
#: The shipped defaults: (agent, sensor, region), the region None for the paper's; ``heading-ref`` at its env's
#: default, an exact reference, where its own pair flies.
DEFAULTS: tuple[tuple[str, str, Region | None], ...] = tuple(
    (agent, sensor, region) for sensor, region in (("ned", None), ("ned", WORLD_REGION), ("strapdown", None),
                                                   ("heading-ref", None), ("heading-ref", WORLD_REGION))
    for agent in ("ppo-lstm", "ppo"))


def default_flight(sensor: str, region: Region | None, noise: str, seed: int = 0, vehicles: int = VEHICLES,
                   as_evaluated: bool = True) -> Flight:
    """The replay every default is measured on: ``mpsc``'s flight of ``vehicles`` × 3 episodes × 60 steps
    (``as_evaluated``: :func:`record_flight`'s)."""
    grid = FieldGrid.load(GridSpec() if region is None else GridSpec(region=region))
    return record_flight(grid, NavConfig(grid=grid.spec, sensor=sensor, noise=parse_noise(noise)), vehicles=vehicles,
                         seed=seed, as_evaluated=as_evaluated)


def flatness_flight(sensor: str, region: Region | None, noise: str, seed: int = 0) -> Flight:
    """The flight the flatness penalty's scale is measured on (:mod:`~geomagnav.experiments.flatness`): 4 vehicles,
    the tasks drawn as one set and every draw from the env's one stream, as the shipped recipes with a penalty
    measured it (their scale, and so their training, stays what the recipe gave)."""
    return default_flight(sensor, region, noise, seed, vehicles=4, as_evaluated=False)


FLIGHTS = {"protocol": default_flight, "flatness": flatness_flight}
"""What ``--flights`` replays: the protocol's flight, or the flatness scale's (on which the flatness figures of
docs/reproducibility.md were measured)."""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--relative", type=float, default=RELATIVE)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--memory", choices=MEMORIES, default="as_flown")
    parser.add_argument("--flights", choices=tuple(FLIGHTS), default="protocol",
                        help="the protocol's flight (12 vehicles) or the flatness scale's (4, drawn as one set)")
    parser.add_argument("--agent", help="measure this navigator only (default: every shipped default)")
    parser.add_argument("--model", help="with --agent: its model (a shipped name or a card's path)")
    parser.add_argument("--sensor", help=f"with --agent: the sensor it reads (default {DEFAULT_SENSOR})")
    args = parser.parse_args(argv)
    if args.agent is None and (args.model is not None or args.sensor is not None):
        parser.error("--model and --sensor choose what --agent measures; give --agent")
    runs = DEFAULTS if args.agent is None else ((args.agent, args.sensor or DEFAULT_SENSOR, None),)
    print(f"memory {args.memory}, relative perturbation {args.relative:g}, seed {args.seed}")
    print("| agent | sensor | region | noise | p90 | max | steps > 1e-3 | gate switches |")
    print("|---|---|---|---|---|---|---|---|")
    for agent, sensor, region in runs:
        for noise in ("none", "100"):
            flight = FLIGHTS[args.flights](sensor, region, noise, args.seed)
            try:
                navigator = make_navigator(agent, args.model, sensor=sensor, region=region)
            except ValueError as exc:  # an unknown name, a model of another sensor: one line, no traceback
                parser.error(str(exc))
            s = measure(navigator, flight, args.relative, args.seed, args.memory)
            where = "paper" if region is None else region.key()
            print(f"| {agent} | {sensor} | {where} | {noise} | {s.p90:.1e} | {s.max:.1e} | {100 * s.changed:.1f} % "
                  f"| {100 * s.gate_switches:.1f} % |", flush=True)


if __name__ == "__main__":
    main()
