"""The `geomagnav` command line (SPEC section 8). Bad input: one line on stderr, exit status 2."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from geomagnav.atomic import write_text_atomic

EXIT_BAD_INPUT = 2


class CLIError(Exception):
    """A user error that the CLI reports in one line."""


def _write_json(path: str | Path | None, data: Any) -> None:
    if path:
        write_text_atomic(Path(path), json.dumps(data, indent=1))


def parse_latlon(text: str) -> tuple[float, float]:
    from geomagnav.field.region import check_latitude, check_longitude

    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        lat, lon = float(parts[0]), float(parts[1])
    except ValueError:
        raise CLIError(f"--at expects LAT,LON in degrees (e.g. -8.84,13.23), got {text!r}") from None
    return check_latitude(lat), check_longitude(lon)


# ---------------------------------------------------------------------- commands
def cmd_field(args: argparse.Namespace) -> None:
    from geomagnav.field import FieldGrid

    grid = FieldGrid.load()
    if args.at is None and args.plot is None and args.json is None:
        print(f"field grid {grid.shape[0]}x{grid.shape[1]} nodes at {grid.h:g} km; "
              f"n {grid.n0:.0f}..{grid.n1:.0f} km, e {grid.e0:.0f}..{grid.e1:.0f} km (EPSG:32333)")
    if args.at is not None or args.json is not None:
        lat, lon = parse_latlon(args.at) if args.at is not None else (-10.0, 15.0)
        if not grid.region.contains(lat, lon):
            raise CLIError(f"({lat}, {lon}) is outside the region of the field grid")
        elements = grid.elements_at(lat, lon).as_dict()
        units = {"D": "deg", "I": "deg"}
        print(f"IGRF-14 at lat {lat:.4f}, lon {lon:.4f} ({grid.spec.when.isoformat()}, {grid.spec.height_km:g} km):")
        for key, value in elements.items():
            print(f"  {key} = {value:12.3f} {units.get(key, 'nT')}")
        _write_json(args.json, {"lat": lat, "lon": lon, "date": grid.spec.when.isoformat(), **elements})
    if args.plot is not None:
        from geomagnav.experiments.figures import plot_field_maps

        print(f"wrote {plot_field_maps(grid, args.plot)}")


def cmd_bench(args: argparse.Namespace) -> None:
    from geomagnav.experiments.bench import SUITES

    names = args.suite or list(SUITES)
    unknown = [n for n in names if n not in SUITES]
    if unknown:
        raise CLIError(f"unknown benchmark suite {unknown[0]!r}; choose from {', '.join(SUITES)}")
    results = {}
    for name in names:
        print(f"benchmark {name} ...", file=sys.stderr)
        results[name] = SUITES[name]()
    print(json.dumps(results, indent=1))
    _write_json(args.json, results)


def cmd_demo(args: argparse.Namespace) -> None:
    from geomagnav.experiments.demo import run_demo

    run_demo(Path(args.out))


# ---------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="geomagnav", description="Map-free geomagnetic navigation on IGRF-14.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, handler: Callable[[argparse.Namespace], None], help_: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(handler=handler)
        return p

    p = add("demo", cmd_demo, "the main job on embedded defaults: navigators on city pairs and random tasks")
    p.add_argument("--out", default="results/demo", help="output folder (default results/demo)")

    p = add("field", cmd_field, "build or load the IGRF-14 field grid; print, write or plot it")
    p.add_argument("--at", metavar="LAT,LON", help="print X, Y, Z, F, H, D, I at a point (degrees)")
    p.add_argument("--plot", metavar="PATH", help="write the Figure 5 maps (F, X, Y, Z) as PNG")
    p.add_argument("--json", metavar="PATH", help="write the elements at --at as JSON (keys X..I)")

    p = add("bench", cmd_bench, "performance benchmarks, ours vs the reference libraries, as JSON")
    p.add_argument("--suite", action="append", help="run only this suite (repeatable): field, env")
    p.add_argument("--json", metavar="PATH", help="also write the results to this file")
    return parser


# Options whose value may be a southern/western "LAT,LON" such as -8.84,13.23, which argparse would
# otherwise take for an option.
_LATLON_OPTIONS = ("--at", "--from", "--to")


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in _LATLON_OPTIONS:
            value = next(it, None)
            if value is not None and value.startswith("-") and value[1:2].replace(".", "").isdigit():
                out.append(f"{arg}={value}")
                continue
            out.append(arg)
            if value is not None:
                out.append(value)
        else:
            out.append(arg)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    try:
        args.handler(args)
    except (CLIError, ValueError, FileNotFoundError) as exc:
        print(f"geomagnav {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"geomagnav {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
