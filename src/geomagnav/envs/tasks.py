"""Navigation tasks: seeded random start/target pairs, named places, ``LAT,LON`` strings, task files.

A task file is JSON: ``{"tasks": [{"start": [lat, lon], "target": [lat, lon]}, ...]}`` (degrees).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from geomagnav.atomic import write_text_atomic
from geomagnav.field import FieldGrid, Region
from geomagnav.field.grid import LATLON
from geomagnav.field.region import check_latitude, check_longitude
from geomagnav.reading import MiB, parse_json, read_input

DEFAULT_MIN_KM = 100.0
DEFAULT_MAX_KM = 500.0
#: The paper's city pairs (Figure 7), start -> target, by place name: the demo and the report fly them.
CITY_PAIRS = (("Boma", "N'dalatando"), ("Luanda", "Lobito"), ("Huambo", "Menongue"))
#: Largest task file read (a task takes ~70 bytes of JSON: about a million tasks).
TASK_FILE_MAX_BYTES = 64 * MiB


@dataclass(frozen=True)
class Task:
    """A start and a target, geodetic (lat, lon) in degrees."""

    start: tuple[float, float]
    target: tuple[float, float]
    name: str = ""

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"start": list(self.start), "target": list(self.target)}
        if self.name:
            out["name"] = self.name
        return out


@lru_cache(maxsize=1)
def places() -> dict[str, tuple[float, float]]:
    """Named places shipped with the package: name -> (lat, lon) in degrees."""
    text = resources.files("geomagnav.data").joinpath("places.json").read_text()
    return {name: (float(lat), float(lon)) for name, (lat, lon) in json.loads(text)["places"].items()}


def parse_place(text: str) -> tuple[str, float, float]:
    """A place name (case-insensitive) or ``LAT,LON`` in degrees -> (label, lat, lon)."""
    text = text.strip()
    by_name = {name.casefold(): name for name in places()}
    if text.casefold() in by_name:
        name = by_name[text.casefold()]
        return (name, *places()[name])
    parts = text.split(",")
    if len(parts) == 2:
        try:
            lat, lon = float(parts[0]), float(parts[1])
        except ValueError:
            pass
        else:
            return text, check_latitude(lat), check_longitude(lon)
    known = ", ".join(places())
    raise ValueError(f"unknown place {text!r}: give LAT,LON in degrees or one of: {known}")


def check_in_area(region: Region, lat: float, lon: float, label: str) -> None:
    if not bool(region.contains(lat, lon)):
        raise ValueError(
            f"{label} ({lat:.4f}, {lon:.4f}) is outside the navigable area "
            f"(lat {region.lat_min:g}..{region.lat_max:g}, lon {region.lon_min:g}..{region.lon_max:g})"
        )


def place_task(region: Region, start: str, target: str) -> Task:
    """A task between two places (names or ``LAT,LON``), both inside the navigable area."""
    s_name, s_lat, s_lon = parse_place(start)
    t_name, t_lat, t_lon = parse_place(target)
    check_in_area(region, s_lat, s_lon, f"start {s_name}")
    check_in_area(region, t_lat, t_lon, f"target {t_name}")
    return Task((s_lat, s_lon), (t_lat, t_lon), f"{s_name}->{t_name}")


class TaskSampler:
    """Start and target uniform (by area on the plane) in the navigable area, ``min_km``–``max_km`` apart.

    Works on the plane in km; the navigable-area test uses the grid's lat/lon channels so that it
    agrees exactly with the environment's own area check.
    """

    def __init__(self, grid: FieldGrid, min_km: float = DEFAULT_MIN_KM, max_km: float = DEFAULT_MAX_KM) -> None:
        if not (math.isfinite(min_km) and math.isfinite(max_km) and 0 <= min_km < max_km):
            raise ValueError(f"task distance range must satisfy 0 <= min < max, got {min_km}..{max_km} km")
        self.grid = grid
        self.region = grid.region
        self.min_km, self.max_km = float(min_km), float(max_km)
        self.bounds = self.region.plane_bounds()

    def inside(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        latlon = self.grid.sample(n, e, LATLON)
        return self.region.contains(latlon[:, 0], latlon[:, 1])

    def _points(self, rng: np.random.Generator, k: int) -> np.ndarray:
        n_min, n_max, e_min, e_max = self.bounds
        out = np.empty((0, 2))
        while len(out) < k:
            cand = np.column_stack([rng.uniform(n_min, n_max, 2 * k + 8), rng.uniform(e_min, e_max, 2 * k + 8)])
            out = np.concatenate([out, cand[self.inside(cand[:, 0], cand[:, 1])]])
        return out[:k]

    def sample(self, rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``k`` tasks as plane arrays (start (k, 2), target (k, 2)) in km.

        ValueError when the region is too small for the distance range (its plane diagonal below
        ``min_km``, or so few pairs that far apart that 200 rounds of candidates find fewer than ``k``).
        """
        n_min, n_max, e_min, e_max = self.bounds
        too_small = ValueError(f"the region {self.region.label()} is too small for tasks of {self.min_km:g}–"
                               f"{self.max_km:g} km; give a larger region")
        if np.hypot(n_max - n_min, e_max - e_min) < self.min_km:
            raise too_small
        starts, targets = np.empty((0, 2)), np.empty((0, 2))
        for _ in range(200):
            if len(starts) >= k:
                break
            s, t = self._points(rng, 4 * k + 8), self._points(rng, 4 * k + 8)
            d = np.hypot(*(t - s).T)
            ok = (d >= self.min_km) & (d <= self.max_km)
            starts, targets = np.concatenate([starts, s[ok]]), np.concatenate([targets, t[ok]])
        if len(starts) < k:
            raise too_small
        return starts[:k], targets[:k]


def refuse_arrived(idx: np.ndarray, d0: np.ndarray, km: np.ndarray, zeta: float) -> None:
    """Refuse given tasks whose start already passes the success test (start == target, or under
    ~0.1–0.9 km apart, docs/environment.md): they would "succeed" in one step with an undefined
    SPL. ``idx``: the tasks' vehicles; ``d0``: their normalized distances at the start; ``km``: start to
    target. Random tasks are ``task_km`` apart and never arrive at the start."""
    arrived = np.flatnonzero(d0 < zeta)
    if len(arrived):
        j = int(arrived[0])
        raise ValueError(f"task {int(idx[j])}: its start already meets the target's signature (normalized "
                         f"distance {d0[j]:.3g} < zeta {zeta:g}; start and target {km[j]:.3g} km "
                         "apart): nothing to navigate")


#: Tasks :func:`random_tasks` draws at a time: a fixed block, so that its lists are prefixes of each other.
RANDOM_TASK_BLOCK = 64


def random_tasks(grid: FieldGrid, k: int, seed: int, min_km: float = DEFAULT_MIN_KM,
                 max_km: float = DEFAULT_MAX_KM, in_blocks: bool = True) -> list[Task]:
    """``k`` random tasks; the same seed always gives the same list, and a shorter list is the start of a
    longer one (``--tasks 20`` flies the first 20 of ``--tasks 100``): they are drawn in blocks of
    :data:`RANDOM_TASK_BLOCK`, whatever ``k``. ``in_blocks=False``: drawn as one set of ``k`` (no list the
    start of another; the flights the shipped recipes' flatness penalty measured its scale on)."""
    if k <= 0:
        raise ValueError(f"number of tasks must be positive, got {k}")
    sampler, rng = TaskSampler(grid, min_km, max_km), np.random.default_rng(seed)
    if in_blocks:
        blocks = [sampler.sample(rng, RANDOM_TASK_BLOCK) for _ in range(-(-k // RANDOM_TASK_BLOCK))]
        starts, targets = (np.concatenate([b[j] for b in blocks])[:k] for j in (0, 1))
    else:
        starts, targets = sampler.sample(rng, k)
    s_lat, s_lon = grid.region.to_latlon(starts[:, 0], starts[:, 1])
    t_lat, t_lon = grid.region.to_latlon(targets[:, 0], targets[:, 1])
    pairs = zip(s_lat, s_lon, t_lat, t_lon, strict=True)
    return [Task((float(a), float(b)), (float(c), float(d))) for a, b, c, d in pairs]


def load_task_file(path: str | Path, region: Region) -> list[Task]:
    """Tasks from a JSON task file; ValueError with the reason when it is malformed or empty."""
    path = Path(path)
    try:
        text = read_input(path, "task file", TASK_FILE_MAX_BYTES)
    except FileNotFoundError:
        raise ValueError(f"task file {path} not found") from None
    try:
        data = parse_json(text, f"task file {path}")
    except json.JSONDecodeError as exc:
        raise ValueError(f"task file {path} is not valid JSON: {exc}") from None
    items = data.get("tasks") if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise ValueError(f"task file {path} has no tasks: expected {{\"tasks\": [{{\"start\": [lat, lon], ...}}]}}")
    tasks = []
    for i, item in enumerate(items):
        try:
            s_lat, s_lon = (float(v) for v in item["start"])
            t_lat, t_lon = (float(v) for v in item["target"])
            name = str(item.get("name", ""))
        except (KeyError, TypeError, ValueError):
            raise ValueError(
                f"task file {path}: task {i} needs \"start\": [lat, lon] and \"target\": [lat, lon]"
            ) from None
        for lat, lon in ((s_lat, s_lon), (t_lat, t_lon)):
            check_latitude(lat)
            check_longitude(lon)
        check_in_area(region, s_lat, s_lon, f"task {i} start")
        check_in_area(region, t_lat, t_lon, f"task {i} target")
        tasks.append(Task((s_lat, s_lon), (t_lat, t_lon), name))
    return tasks


def save_task_file(path: str | Path, tasks: list[Task]) -> None:
    """Write tasks as a task file, atomically."""
    write_text_atomic(Path(path), json.dumps({"tasks": [t.as_dict() for t in tasks]}, indent=1))



def spanning_tasks(region: Region, rows: int = 2, cols: int = 3, length_km: float = 300.0) -> list[Task]:
    """``rows × cols`` fixed tasks that span the region: the Table 3 / Figure 10 task set.

    The lat/lon box is cut into ``rows × cols`` equal cells (north to south, west to east); task i
    is centred on the centre of cell i, ``length_km`` long on the plane, and flies the bearing
    i · 360° / (rows · cols) clockwise from grid north — so the tasks cover every part of the region
    and every direction relative to the field's contours, at the middle of the Table 2 distance range.
    """
    k = rows * cols
    tasks = []
    for i in range(k):
        r, c = divmod(i, cols)
        lat = region.lat_max - (r + 0.5) * (region.lat_max - region.lat_min) / rows
        lon = region.lon_min + (c + 0.5) * (region.lon_max - region.lon_min) / cols
        n, e = region.to_plane(lat, lon)
        bearing = 360.0 * i / k
        dn, de = 0.5 * length_km * math.cos(math.radians(bearing)), 0.5 * length_km * math.sin(math.radians(bearing))
        s_lat, s_lon = region.to_latlon(n - dn, e - de)
        t_lat, t_lon = region.to_latlon(n + dn, e + de)
        for la, lo, what in ((s_lat, s_lon, "start"), (t_lat, t_lon, "target")):
            check_in_area(region, float(la), float(lo), f"spanning task {i + 1} {what}")
        name = f"T{i + 1} ({'north' if r == 0 else 'south' if r == rows - 1 else 'middle'} row, cell {c + 1}, " \
               f"bearing {bearing:.0f} deg)"
        tasks.append(Task((round(float(s_lat), 6), round(float(s_lon), 6)),
                          (round(float(t_lat), 6), round(float(t_lon), 6)), name))
    return tasks
