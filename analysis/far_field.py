"""Where the crust's cost lies: in the far field or in the end game.

``python -m analysis.far_field [--set held-out|strong|dev|fresh|paper] [--region NAME ...] [--sensor ned]
[--heading-error DEG] [--field wmmhr] [--radii 50,100,150] [--pilots straight-oracle,filter-oracle]
[--agent ppo-lstm] [--noise none] [--tasks 100] [--seed 0]``: the world protocol's random tasks of each region
of a set (100–500 km, task and env seed ``seed``; the sets of :mod:`analysis.crust_search`), flown by ``agent``
(its default for the sensor and region) alone, and **relayed**: a privileged far pilot flies each vehicle from
its start until it is first within R km of its target, and there the navigator starts an episode afresh and
flies the rest (:class:`Relay`). The pilots:

- ``straight-oracle`` flies the true bearing, so the relayed SR is the navigator's end game from R km out,
  where it meets the crust's near field alone;
- ``filter-oracle`` (``magnetic-filter-oracle`` for a body-frame reading) steers on the true local gradient:
  the best a navigator that follows a local model of the field can do in the far field;
- ``core-oracle`` steers the least-squares step of the core field alone (IGRF-14's gradient at its true
  position) from its reading to the target's signature: a navigator that knew the large-scale field exactly;
- ``skewed-oracle:DEG`` flies the true bearing turned DEG degrees to the left: how far off a far-field
  bearing may be and still deliver.

Why even the core field's exact gradient misleads where the crust is strong, the tasks' signature displacement
(:mod:`geomagnav.envs.displacement`, printed per region and as the navigator's SR by it with ``--displacement``)
measures: the crust moves the target's signature away from the target, to the place where the core field alone
reads it, and no large-scale model can place the target closer than that.

The gap between the navigator alone and relayed by ``straight-oracle`` is what the far field costs it; between
``straight-oracle`` and ``filter-oracle`` as pilots, what the far field costs a local model even when it is
exact. A relay reads the truth (where the vehicle and its target are, the true field and gradient), so it is a
yardstick, never a navigator: its name ends in ``-oracle``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from analysis.crust_search import SETS, places
from geomagnav.agents.base import Navigator, OracleNavigator, as_batch, heading_to_action
from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.core import NavCore
from geomagnav.envs.displacement import displacement_classes, displacement_labels, task_displacements
from geomagnav.envs.guidance import wrap_angles
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid, GridSpec, Region


@dataclass
class RelayState:
    """Whether each vehicle has been handed to the navigator (N,), and the two pilots' states."""

    handed: np.ndarray
    far: Any = None
    near: Any = None


class Relay(OracleNavigator):
    """``far`` flies each vehicle until it is first within ``radius_km`` of its true target, then ``near``
    flies it from a fresh start there (privileged: it reads the true distance)."""

    def __init__(self, far: Navigator, near: Navigator, radius_km: float) -> None:
        if not radius_km > 0.0:
            raise ValueError(f"a relay needs a radius > 0 km, got {radius_km}")
        super().__init__()
        self.far, self.near, self.radius_km = far, near, float(radius_km)
        self.name = f"{far.name}-{self.radius_km:g}km-{near.name}-relay-oracle"

    def bind(self, core: NavCore) -> None:
        super().bind(core)
        self.far.bind(core)
        self.near.bind(core)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, RelayState]:
        obs, starts = as_batch(observation, episode_start)
        if not isinstance(state, RelayState) or len(state.handed) != len(obs):
            state, starts = RelayState(np.zeros(len(obs), dtype=bool)), np.ones(len(obs), dtype=bool)
        core = self.bound_core()
        handed = state.handed & ~starts
        now = ~handed & (np.hypot(*(core.target - core.pos).T) <= self.radius_km)
        handed |= now
        action, state.near = self.near.predict(observation, state.near, starts | now, deterministic)
        far_action, state.far = self.far.predict(observation, state.far, starts, deterministic)
        action = np.where(handed[:, None], np.asarray(action), np.asarray(far_action)).astype(np.float32)
        state.near = self.near.taken(state.near, action)  # each pilot counts the moves the other made
        state.far = self.far.taken(state.far, action)
        state.handed = handed
        return action, state


class SkewedOracle(OracleNavigator):
    """Flies the true bearing to the target turned ``skew_deg`` to the left, 4 km steps (privileged)."""

    def __init__(self, skew_deg: float) -> None:
        super().__init__()
        self.skew = np.radians(skew_deg)
        self.name = f"skewed-oracle:{skew_deg:g}"

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        core = self.bound_core()
        obs, _ = as_batch(observation, episode_start)
        d = core.target - core.pos
        turn = wrap_angles(np.arctan2(d[:, 1], d[:, 0]) - self.skew - core.heading)
        return heading_to_action(turn, np.full(len(obs), 4.0)), None


class CoreOracle(OracleNavigator):
    """Steers Δp = G⁺ (B_t − B), G the core field's gradient (3×2 nT/km, IGRF-14 on ``core_grid``) at the true
    position, B its NED reading, at 4 km steps (privileged: it reads the core field map, position and heading)."""

    name = "core-oracle"

    def __init__(self, core_grid: FieldGrid) -> None:
        super().__init__()
        self.core_grid = core_grid

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        core = self.bound_core()
        obs = self.ned_observation(as_batch(observation, episode_start)[0])
        gradient = self.core_grid.gradients(core.pos[:, 0], core.pos[:, 1])[:, :3]
        step = np.einsum("kij,kj->ki", np.linalg.pinv(gradient), obs[:, 3:6] - obs[:, :3])
        turn = wrap_angles(np.arctan2(step[:, 1], step[:, 0]) - core.heading)
        return heading_to_action(turn, np.full(len(obs), 4.0)), None


def pilot(name: str, seed: int, sensor: str, region: Region) -> Navigator:
    """A far pilot by name: ``core-oracle``, ``skewed-oracle:DEG``, or a registered navigator."""
    if name == CoreOracle.name:
        return CoreOracle(FieldGrid.load(GridSpec(region=region)))
    kind, _, deg = name.partition(":")
    if kind == "skewed-oracle":
        try:
            return SkewedOracle(float(deg))
        except ValueError:
            raise ValueError(f"skewed-oracle needs a skew in degrees, e.g. skewed-oracle:20, got {name!r}") from None
    return make_navigator(name, None, seed=seed, sensor=sensor)


@dataclass(frozen=True)
class Row:
    """One region × way of flying: SR and SPL (fractions) over its tasks, and which tasks it reached."""

    region: str
    flown: str
    sr: float
    spl: float
    reached: tuple[bool, ...] = ()


def relayed(region: Region, name: str, sensor: str = "ned", field: str = "wmmhr", noise: str = "none",
            radii: Sequence[float] = (100.0,), pilots: Sequence[str] = ("straight-oracle",), agent: str = "ppo-lstm",
            tasks: int = 100, seed: int = 0, heading_error_deg: float = 0.0) -> list[Row]:
    """``agent`` alone and relayed by each pilot to each radius on ``region``'s tasks (module docstring);
    ``heading_error_deg`` the heading reference's stated error (``heading-ref`` only)."""
    grid = FieldGrid.load(GridSpec(region=region, field=field))
    drawn = random_tasks(FieldGrid.load(GridSpec(region=region)), tasks, seed=seed)  # the world protocol's
    config = NavConfig(grid=grid.spec, sensor=sensor, heading_error_deg=heading_error_deg).replace(noise=noise)

    def navigator() -> Navigator:
        return make_navigator(agent, None, seed=seed, sensor=sensor, region=region)

    flights: list[tuple[str, Navigator]] = [("alone", navigator())]
    for far in pilots:
        flights += [(f"{far} to {r:g} km", Relay(pilot(far, seed, sensor, region), navigator(), r)) for r in radii]
    rows = []
    for flown, nav in flights:
        run = run_tasks(nav, drawn, config, grid, seed=seed, progress=False)
        m = run.metrics()
        rows.append(Row(name, flown, m["sr"], m["spl"], tuple(bool(e.success) for e in run.episodes)))
    return rows


def _print_relays(rows: Sequence[Row]) -> None:
    print("| region | flown | SR | SPL |\n|---|---|---|---|")
    for row in rows:
        print(f"| {row.region} | {row.flown} | {100 * row.sr:.1f} | {100 * row.spl:.1f} |")
    for flown in dict.fromkeys(r.flown for r in rows):
        group = [r for r in rows if r.flown == flown]
        print(f"| pooled | {flown} | {100 * np.mean([r.sr for r in group]):.1f} | "
              f"{100 * np.mean([r.spl for r in group]):.1f} |")


def _print_displacements(chosen: Sequence[tuple[str, Region]], rows: Sequence[Row], field: str, tasks: int,
                         seed: int) -> None:
    print(f"\nHow far {field}'s crust moves the targets' signatures from where IGRF-14 reads them, km:\n")
    print("| region | median | 80th percentile | share over 100 km |\n|---|---|---|---|")
    alone = {r.region: r.reached for r in rows if r.flown == "alone"}
    moved, reached = [], []
    for name, region in chosen:
        drawn = random_tasks(FieldGrid.load(GridSpec(region=region)), tasks, seed=seed)
        km = task_displacements(FieldGrid.load(GridSpec(region=region, field=field)), drawn)
        median, p80 = (np.percentile(km, q, method="lower") for q in (50, 80))  # inf: out of the box
        print(f"| {name} | {median:.0f} | {p80:.0f} | {np.mean(km > 100.0):.2f} |")
        moved.append(km)
        reached.append(np.array(alone[name]))
    km, ok = np.concatenate(moved), np.concatenate(reached)
    print("\nThe navigator alone by how far its task's signature moved, all regions:\n")
    print("| displacement | tasks | SR % |\n|---|---|---|")
    classes, labels = np.array(displacement_classes(km)), displacement_labels()
    for label in labels:
        inside = classes == label
        if label != labels[-1] or inside.any():
            print(f"| {label} | {int(inside.sum())} | {f'{100 * ok[inside].mean():.1f}' if inside.any() else '—'} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="held-out", choices=("held-out", *SETS))
    parser.add_argument("--region", action="append", help="only this region of the set (repeatable)")
    parser.add_argument("--sensor", default="ned")
    parser.add_argument("--heading-error", type=float, default=0.0, help="heading-ref's stated error, degrees")
    parser.add_argument("--field", default="wmmhr")
    parser.add_argument("--radii", default="50,100,150", help="km, comma-separated")
    parser.add_argument("--pilots", default="straight-oracle,filter-oracle")
    parser.add_argument("--agent", default="ppo-lstm")
    parser.add_argument("--noise", default="none")
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--displacement", action="store_true",
                        help="also how far the crust moves each target's signature (field wmmhr)")
    args = parser.parse_args(argv)
    try:
        radii = [float(r) for r in args.radii.split(",")]
        chosen = [(n, r) for n, r in places(args.set) if not args.region or n in args.region]
        if not chosen:
            raise ValueError(f"no region of set {args.set} is named {', '.join(args.region)}")
        rows = [row for name, region in chosen
                for row in relayed(region, name, args.sensor, args.field, args.noise, radii, args.pilots.split(","),
                                   args.agent, args.tasks, args.seed, args.heading_error)]
    except ValueError as exc:
        parser.error(str(exc))
    error = f" at {args.heading_error:g}°" if args.heading_error else ""
    print(f"`{args.agent}`, {args.sensor}{error}, {args.field}, noise {args.noise}: SR / SPL %\n")
    _print_relays(rows)
    if args.displacement:
        _print_displacements(chosen, rows, args.field, args.tasks, args.seed)


if __name__ == "__main__":
    main()
