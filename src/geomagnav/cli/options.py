"""What every command shares: the one-line error, the JSON output, and the options that build an
environment (``--sensor``, ``--region``/``--crs``/``--field``/``--date``, ``--noise``, ``--max-steps``, the
disturbances ``--external``/``--speed``/``--bias``).

Each group of options is a frozen dataclass built from the parsed arguments by ``from_args``; it holds
the values as given, and its methods check them when the command turns them into the env's config.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

from geomagnav.atomic import write_text_atomic

if TYPE_CHECKING:
    from geomagnav.envs import NavConfig
    from geomagnav.field import GridSpec

EXIT_BAD_INPUT = 2

#: A point of a task or of ``field --at``: latitude, longitude in degrees.
Point = tuple[float, float]


class CLIError(Exception):
    """A user error that the CLI reports in one line."""


def write_json(path: str | Path | None, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` (atomically); nothing when ``path`` is None or empty."""
    if path:
        write_text_atomic(Path(path), json.dumps(data, indent=1))


# ---------------------------------------------------------------------- the magnetometer: --sensor
# Every command that builds an env takes --sensor; SensorOptions is the one place that reads it.
def add_sensor_options(p: argparse.ArgumentParser) -> None:
    """Add --sensor and --heading-error to a command's parser."""
    from geomagnav.envs.sensor import DEFAULT_SENSOR, SENSORS

    p.add_argument("--sensor", default=DEFAULT_SENSOR, metavar="|".join(SENSORS),
                   help="the magnetometer: " + "; ".join(f"{s.name}, {s.summary}" for s in SENSORS.values()))
    p.add_argument("--heading-error", default="0", metavar="DEG",
                   help="1σ of the heading reference's per-episode offset in degrees, with a drift of half that "
                        "(--sensor heading-ref only; default 0, an exact reference)")


@dataclass(frozen=True, kw_only=True)
class SensorOptions:
    """--sensor and --heading-error as given."""

    sensor: str
    """A registered magnetometer's name (default ned, the paper's literal NED reading)."""
    heading_error: str
    """1σ of the heading reference's per-episode offset, degrees, as typed (default "0": exact)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(sensor=args.sensor, heading_error=args.heading_error)

    def nav_fields(self) -> dict[str, Any]:
        """The NavConfig fields ``sensor`` and ``heading_error_deg``, each checked."""
        from geomagnav.envs.sensor import check_sensor

        return {"sensor": check_sensor(self.sensor), "heading_error_deg": self.heading_error_deg()}

    def heading_error_deg(self) -> float:
        """The degrees of --heading-error."""
        from geomagnav.envs.config import MAX_HEADING_ERROR_DEG

        try:
            value = float(self.heading_error)
        except ValueError:
            value = float("nan")
        if not 0.0 <= value <= MAX_HEADING_ERROR_DEG:
            raise CLIError(f"--heading-error expects degrees from 0 to {MAX_HEADING_ERROR_DEG:g}, "
                           f"got {self.heading_error!r}")
        return value


# ---------------------------------------------------------------------- disturbances: --external, --speed, --bias
# On every command that builds an env (those of --sensor); DisturbanceOptions is the one place that
# reads them, and preflight checks them before any work.
def add_disturbance_options(p: argparse.ArgumentParser) -> None:
    """Add --external, --speed and --bias to a command's parser."""
    from geomagnav.envs.config import MAX_SPEED_M_S, MIN_SPEED_M_S
    from geomagnav.envs.external import EXTERNALS

    p.add_argument("--external", default="none", metavar="|".join(EXTERNALS),
                   help="external variation in what the magnetometer reads: none (default), quiet (the Sq daily "
                        "variation) or storm (a geomagnetic storm on top of it); docs/environment.md")
    p.add_argument("--speed", default="2", metavar="M_S",
                   help=f"vehicle speed in m/s, the clock of the external variation (default 2, an AUV's; "
                        f"{MIN_SPEED_M_S:g} to {MAX_SPEED_M_S:g})")
    p.add_argument("--bias", default="0", metavar="NT|BX,BY,BZ",
                   help="constant magnetometer bias (hard iron) in the sensor's axes, nT: one magnitude for all "
                        "axes or one per axis; each episode draws its signs (default 0)")


@dataclass(frozen=True, kw_only=True)
class DisturbanceOptions:
    """--external, --speed and --bias as given."""

    external: str
    """External variation: none (default), quiet or storm."""
    speed: str
    """Vehicle speed in m/s as typed, the clock of the external variation (default "2")."""
    bias: str
    """Magnetometer bias in nT as typed: one magnitude or BX,BY,BZ (default "0")."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(external=args.external, speed=args.speed, bias=args.bias)

    def nav_fields(self) -> dict[str, Any]:
        """The NavConfig fields ``external``, ``speed_m_s`` and ``bias_nT``, each checked."""
        from geomagnav.envs.config import MAX_SPEED_M_S, MIN_SPEED_M_S
        from geomagnav.envs.external import EXTERNALS
        from geomagnav.envs.sensor import parse_bias

        if self.external not in EXTERNALS:
            raise CLIError(f"--external must be one of {', '.join(EXTERNALS)}, got {self.external!r}")
        try:
            speed = float(self.speed)
        except ValueError:
            speed = float("nan")
        if not MIN_SPEED_M_S <= speed <= MAX_SPEED_M_S:
            raise CLIError(f"--speed expects a vehicle speed in m/s from {MIN_SPEED_M_S:g} to {MAX_SPEED_M_S:g}, "
                           f"got {self.speed!r}")
        try:
            bias = parse_bias(self.bias)
        except ValueError as exc:
            raise CLIError(f"--{exc}") from None  # parse_bias's messages begin with "bias"
        return {"external": self.external, "speed_m_s": speed, "bias_nT": bias}


def disturbances(args: argparse.Namespace) -> dict[str, Any]:
    """The NavConfig fields of --external, --speed and --bias (empty for a command without them)."""
    return DisturbanceOptions.from_args(args).nav_fields() if hasattr(args, "external") else {}


# ---------------------------------------------------------------------- environment options: region, CRS, date
# One pair of helpers for every command that builds an environment:
# add_env_options puts --region, --crs, --date and --field on a parser, GridOptions / EnvOptions turn
# them into the GridSpec / NavConfig. No command reads these options itself.
def add_env_options(p: argparse.ArgumentParser) -> None:
    """Add --region, --crs, --date and --field to a command's parser."""
    from geomagnav.field.region import MAX_ABS_LAT, MAX_LON_SPAN

    p.add_argument("--region", metavar="LAT_MIN,LAT_MAX,LON_MIN,LON_MAX",
                   help=f"navigation region, degrees (default the paper's -15,-5,10,20); |lat| <= {MAX_ABS_LAT:g}, "
                        f"at most {MAX_LON_SPAN:g} deg of longitude; its grid is built once (~1 s) and cached")
    p.add_argument("--crs", metavar="EPSG:N", help="projected plane of the region (default: the WGS 84 UTM zone of "
                                                   "its centre; EPSG:32333 for the paper's region)")
    p.add_argument("--date", metavar="YYYY-MM-DD", help="epoch of the field (default 2025-01-01)")
    # The field model of the grid; a model trained on one may fly on the other
    from geomagnav.field.models import DEFAULT_FIELD, FIELD_MODELS

    p.add_argument("--field", default=DEFAULT_FIELD, choices=FIELD_MODELS,
                   help="field model: igrf14, the paper's core field (default), or wmmhr, NOAA's WMMHR2025 with the "
                        "crustal field to degree 133 (dates 2024-11-13 to 2029-12-31)")


def _parse_region(text: str) -> tuple[float, float, float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 4:
            raise ValueError
        lat_min, lat_max, lon_min, lon_max = (float(x) for x in parts)
    except ValueError:
        raise CLIError(f"--region expects LAT_MIN,LAT_MAX,LON_MIN,LON_MAX in degrees, got {text!r}") from None
    return lat_min, lat_max, lon_min, lon_max


def _parse_crs(text: str | None) -> str | None:
    if text is None:
        return None
    match = re.fullmatch(r"\s*EPSG:(\d+)\s*", text, flags=re.IGNORECASE)
    if match is None:
        raise CLIError(f"--crs expects EPSG:N (e.g. EPSG:32632), got {text!r}")
    return f"EPSG:{int(match.group(1))}"


def _parse_date(text: str | None) -> date | None:
    if text is None:
        return None
    try:
        if not re.fullmatch(r"\d{4}-\d{2}-\d{2}", text):
            raise ValueError
        return date.fromisoformat(text)
    except ValueError:
        raise CLIError(f"--date expects a calendar date YYYY-MM-DD, got {text!r}") from None


@dataclass(frozen=True, kw_only=True)
class GridOptions:
    """--region, --crs, --date and --field as given: where the field grid lies and what it holds."""

    region: str | None
    """LAT_MIN,LAT_MAX,LON_MIN,LON_MAX in degrees as typed (None: the paper's region, or one around the points)."""
    crs: str | None
    """The region's projected plane, EPSG:N (None: the WGS 84 UTM zone of its centre)."""
    date: str | None
    """Epoch of the field, YYYY-MM-DD (None: 2025-01-01)."""
    field: str
    """Field model: igrf14 (default) or wmmhr."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(region=args.region, crs=args.crs, date=args.date, field=args.field)

    def spec(self, points: Sequence[Point] = ()) -> GridSpec:
        """The GridSpec of these options.

        Without --region: the paper's region, unless ``points`` (lat, lon in degrees: a task's start and
        target, the point of ``field --at``) do not all lie in it; then the region built around them
        (``Region.around``: a margin of 200 km or half their separation, whichever is more).
        """
        from geomagnav.field import GridSpec, Region

        crs = _parse_crs(self.crs)
        if self.region is not None:
            region = Region(*_parse_region(self.region), crs=crs)
        else:
            region = Region(crs=crs)
            if points and not all(bool(region.contains(lat, lon)) for lat, lon in points):
                lats, lons = zip(*points, strict=True)
                region = Region.around(lats, lons, crs=crs)
        when = _parse_date(self.date)
        return GridSpec(region=region, field=self.field, **({"when": when} if when is not None else {}))


@dataclass(frozen=True, kw_only=True)
class EnvOptions:
    """Everything that builds a command's env: its grid, sensor, disturbances, noise and step budget."""

    grid: GridOptions
    """Where the env lies and its field model."""
    sensor: SensorOptions
    """The magnetometer and its heading reference."""
    disturbances: DisturbanceOptions
    """External variation, vehicle speed and magnetometer bias."""
    noise: str
    """Sensor noise: none, a σ in nT or rm3100 ("none" for a command without --noise)."""
    max_steps: int | None
    """Step budget (None: the env's default, 400)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(grid=GridOptions.from_args(args), sensor=SensorOptions.from_args(args),
                   disturbances=DisturbanceOptions.from_args(args), noise=getattr(args, "noise", "none"),
                   max_steps=getattr(args, "max_steps", None))

    def config(self, points: Sequence[Point] = ()) -> NavConfig:
        """The NavConfig: its grid from :meth:`GridOptions.spec` of ``points``, then its noise, step
        budget, disturbances and sensor."""
        config = _config(self.noise, self.max_steps).replace(grid=self.grid.spec(points),
                                                             **self.disturbances.nav_fields())
        return config.replace(**self.sensor.nav_fields())


def env_grid(args: argparse.Namespace, points: Sequence[Point] = ()) -> GridSpec:
    """The GridSpec of a command's --region, --crs, --field and --date (:meth:`GridOptions.spec`)."""
    return GridOptions.from_args(args).spec(points)


def env_config(args: argparse.Namespace, points: Sequence[Point] = ()) -> NavConfig:
    """The NavConfig of a command that builds an env (:meth:`EnvOptions.config`)."""
    return EnvOptions.from_args(args).config(points)


def _config(noise: str, max_steps: int | None = None) -> NavConfig:
    from geomagnav.envs import NavConfig

    config = NavConfig().replace(noise=noise)
    return config.replace(max_steps=max_steps) if max_steps is not None else config
