"""What every command shares: the one-line error, the JSON output, and the options that build an
environment (``--sensor``, ``--region``/``--crs``/``--field``/``--date``, ``--noise``, ``--max-steps``, the
disturbances ``--external``/``--speed``/``--bias``) and a navigator."""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from geomagnav.atomic import write_text_atomic

EXIT_BAD_INPUT = 2


class CLIError(Exception):
    """A user error that the CLI reports in one line."""


def _write_json(path: str | Path | None, data: Any) -> None:
    if path:
        write_text_atomic(Path(path), json.dumps(data, indent=1))


# ---------------------------------------------------------------------- the magnetometer: --sensor
# Every command that builds an env takes --sensor; these helpers are the one place that reads it.
SENSOR_COMMANDS = ("navigate", "evaluate", "train", "demo", "tune", "sweep")


def _add_sensor_option(p: argparse.ArgumentParser) -> None:
    from geomagnav.envs.sensor import DEFAULT_SENSOR, SENSORS

    p.add_argument("--sensor", default=DEFAULT_SENSOR, metavar="|".join(SENSORS),
                   help="the magnetometer: " + "; ".join(f"{s.name}, {s.summary}" for s in SENSORS.values()))
    p.add_argument("--heading-error", default="0", metavar="DEG",
                   help="1σ of the heading reference's per-episode offset in degrees, with a drift of half that "
                        "(--sensor heading-ref only; default 0, an exact reference)")


def _sensor(args: argparse.Namespace) -> Any:
    from geomagnav.envs.sensor import check_sensor

    return check_sensor(args.sensor)


def _heading_error(args: argparse.Namespace) -> float:
    """The degrees of ``--heading-error`` (0 for a command without it)."""
    from geomagnav.envs.config import MAX_HEADING_ERROR_DEG

    text = getattr(args, "heading_error", "0")
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value <= MAX_HEADING_ERROR_DEG:
        raise CLIError(f"--heading-error expects degrees from 0 to {MAX_HEADING_ERROR_DEG:g}, got {text!r}")
    return value


def _with_sensor(config: Any, args: argparse.Namespace) -> Any:
    """``config`` (a NavConfig) with the sensor of ``--sensor`` and its ``--heading-error``."""
    return config.replace(sensor=_sensor(args), heading_error_deg=_heading_error(args))


def _navigator(args: argparse.Namespace, config: Any) -> Any:
    """The navigator of --agent/--model/--seed for the sensor and region of ``config``."""
    from geomagnav.agents.registry import make_navigator

    return make_navigator(args.agent, args.model, seed=args.seed, sensor=config.sensor, region=config.grid.region)


# ---------------------------------------------------------------------- disturbances: --external, --speed, --bias
# On every command that builds an env (those of --sensor); disturbances() is the one place that
# reads them, and preflight calls it before any work.
DISTURBANCE_COMMANDS = SENSOR_COMMANDS


def add_disturbance_options(p: argparse.ArgumentParser) -> None:
    """Add --external, --speed and --bias to a command's parser."""
    from geomagnav.envs.config import MAX_SPEED_M_S, MIN_SPEED_M_S

    p.add_argument("--external", default="none", metavar="none|quiet|storm",
                   help="external variation in what the magnetometer reads: none (default), quiet (the Sq daily "
                        "variation) or storm (a geomagnetic storm on top of it); docs/environment.md")
    p.add_argument("--speed", default="2", metavar="M_S",
                   help=f"vehicle speed in m/s, the clock of the external variation (default 2, an AUV's; "
                        f"{MIN_SPEED_M_S:g} to {MAX_SPEED_M_S:g})")
    p.add_argument("--bias", default="0", metavar="NT|BX,BY,BZ",
                   help="constant magnetometer bias (hard iron) in the sensor's axes, nT: one magnitude for all "
                        "axes or one per axis; each episode draws its signs (default 0)")


def disturbances(args: argparse.Namespace) -> dict[str, Any]:
    """The NavConfig fields of --external, --speed and --bias (empty for a command without them)."""
    if not hasattr(args, "external"):
        return {}
    from geomagnav.envs.config import MAX_SPEED_M_S, MIN_SPEED_M_S
    from geomagnav.envs.external import EXTERNALS
    from geomagnav.envs.sensor import parse_bias

    if args.external not in EXTERNALS:
        raise CLIError(f"--external must be one of {', '.join(EXTERNALS)}, got {args.external!r}")
    try:
        speed = float(args.speed)
    except ValueError:
        speed = float("nan")
    if not MIN_SPEED_M_S <= speed <= MAX_SPEED_M_S:
        raise CLIError(f"--speed expects a vehicle speed in m/s from {MIN_SPEED_M_S:g} to {MAX_SPEED_M_S:g}, "
                       f"got {args.speed!r}")
    try:
        bias = parse_bias(args.bias)
    except ValueError as exc:
        raise CLIError(f"--{exc}") from None  # parse_bias's messages begin with "bias"
    return {"external": args.external, "speed_m_s": speed, "bias_nT": bias}


# ---------------------------------------------------------------------- environment options: region, CRS, date
# One pair of helpers for every command that builds an environment:
# add_env_options puts --region, --crs and --date on a parser, env_grid / env_config turn them into
# the GridSpec / NavConfig. No command reads these options itself.
def add_env_options(p: argparse.ArgumentParser) -> None:
    """Add --region, --crs and --date to a command's parser."""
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


def _parse_date(text: str | None) -> Any:
    from datetime import date

    if text is None:
        return None
    try:
        if not re.fullmatch(r"\d{4}-\d{2}-\d{2}", text):
            raise ValueError
        return date.fromisoformat(text)
    except ValueError:
        raise CLIError(f"--date expects a calendar date YYYY-MM-DD, got {text!r}") from None


def env_grid(args: argparse.Namespace, points: Sequence[tuple[float, float]] = ()) -> Any:
    """The GridSpec of --region, --crs, --field and --date.

    Without --region: the paper's region, unless ``points`` (lat, lon in degrees: a task's start and
    target, the point of ``field --at``) do not all lie in it; then the region built around them
    (``Region.around``: a margin of 200 km or half their separation, whichever is more).
    """
    from geomagnav.field import GridSpec, Region

    crs = _parse_crs(args.crs)
    if args.region is not None:
        region = Region(*_parse_region(args.region), crs=crs)
    else:
        region = Region(crs=crs)
        if points and not all(bool(region.contains(lat, lon)) for lat, lon in points):
            lats, lons = zip(*points, strict=True)
            region = Region.around(lats, lons, crs=crs)
    when = _parse_date(args.date)
    return GridSpec(region=region, field=args.field, **({"when": when} if when is not None else {}))


def env_config(args: argparse.Namespace, points: Sequence[tuple[float, float]] = ()) -> Any:
    """The NavConfig of a command: its grid from :func:`env_grid`, its --sensor, --noise,
    --max-steps and disturbances where the command has them."""
    config = _config(getattr(args, "noise", "none"), getattr(args, "max_steps", None)).replace(
        grid=env_grid(args, points), **disturbances(args))
    return _with_sensor(config, args) if hasattr(args, "sensor") else config


def _config(noise: str, max_steps: int | None = None) -> Any:
    from geomagnav.envs import NavConfig

    config = NavConfig().replace(noise=noise)
    return config.replace(max_steps=max_steps) if max_steps is not None else config


def training_nav(args: argparse.Namespace) -> Any:
    """The env ``geomagnav train`` trains on, from its --noise, --noise-scales and --beta."""
    nav = env_config(args)
    if args.noise_scales:
        try:
            scales = tuple(float(x) for x in args.noise_scales.split(","))
        except ValueError:
            raise CLIError(f"--noise-scales expects numbers separated by commas, got {args.noise_scales!r}") from None
        nav = nav.replace(noise_scales=scales)
    if args.beta is not None:
        if not args.beta >= 0:
            raise CLIError(f"--beta must be a number >= 0, got {args.beta}")
        nav = nav.replace(beta=args.beta)
    if args.identifiable_tasks:
        nav = nav.replace(identifiable_tasks=True)
    if args.world:
        if args.region is not None:
            raise CLIError("--world trains on the world's training regions; give it or --region, not both")
        from geomagnav.experiments.train import world_config

        nav = world_config(nav)
    return nav


def _navigate_plot(args: argparse.Namespace) -> str:
    """Where ``navigate`` writes its map: --plot, or results/navigate-AGENT.png."""
    return args.plot or f"results/navigate-{args.agent}.png"
