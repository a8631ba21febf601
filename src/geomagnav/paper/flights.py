"""The one loop of the protocols that fly navigators region by region (``--world``, ``--disturbances``).

For each place (a named region): its grids are loaded once per field model, one random task set is
drawn (on the region's navigable box, which no field model changes), and then every sensor × setting ×
navigator flies those tasks, the env seeded alike, so that rows differ only in what they name. A
protocol says what a *setting* is (a noise level, a disturbance condition), which field model and env
it means, and which navigators (with their models and row labels) fly under each sensor and region.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

from geomagnav.agents.registry import make_navigator
from geomagnav.envs import NavConfig
from geomagnav.envs.sensor import get_sensor
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import Run, run_tasks
from geomagnav.field import FieldGrid, GridSpec, Region

Setting = TypeVar("Setting")

#: (navigator, model — a card's path, a shipped name, or None for the one ``--agent`` picks —, row label
#: or None for the navigator's own name)
Pilot = tuple[str, Path | str | None, str | None]


@dataclass(frozen=True)
class Flight(Generic[Setting]):
    """One place × sensor × setting × navigator and the run of its tasks."""

    place: str
    region: Region
    sensor: str
    setting: Setting
    agent: str
    label: str
    run: Run
    grid: FieldGrid
    """The field grid the run flew on."""


def fly(places: Sequence[tuple[str, Region]], tasks: int, seed: int, sensors: Sequence[str],
        settings: Sequence[Setting], field_of: Callable[[Setting], str],
        config_of: Callable[[Setting, GridSpec, str], NavConfig],
        pilots: Callable[[str, Region], Sequence[Pilot]]) -> Iterator[Flight[Setting]]:
    """Fly ``tasks`` random tasks (task and env seed ``seed``) of each place under every sensor × setting
    with every pilot of ``pilots(sensor, region)``; a learned navigator with no model shipped for the
    sensor, or a plug-in that reads another sensor, is left out (its rows are absent)."""
    for place, region in places:
        grids = {f: FieldGrid.load(GridSpec(region=region, field=f)) for f in dict.fromkeys(map(field_of, settings))}
        task_set = random_tasks(next(iter(grids.values())), tasks, seed=seed)
        for sensor in sensors:
            for setting in settings:
                grid = grids[field_of(setting)]
                config = config_of(setting, grid.spec, sensor)
                for agent, model, label in pilots(sensor, region):
                    try:
                        navigator = make_navigator(agent, model, seed=seed, sensor=sensor, region=region)
                    except ValueError:  # no model of this learned navigator is shipped for this sensor
                        continue
                    if not navigator.privileged and not get_sensor(sensor).feeds(navigator.sensor):
                        continue  # a plug-in navigator made for another sensor (an oracle reads it when bound)
                    run = run_tasks(navigator, task_set, config, grid, seed=seed, progress=False, label=agent)
                    yield Flight(place, region, sensor, setting, agent, label or navigator.name, run, grid)
