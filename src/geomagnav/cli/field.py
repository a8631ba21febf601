"""``geomagnav field``: the field grid built or loaded; its elements at a point printed or written as
JSON, its maps plotted."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING, Self

from geomagnav.cli.options import CLIError, GridOptions, add_env_options, write_json

if TYPE_CHECKING:
    from geomagnav.field import FieldGrid

NAME = "field"
HELP = "build or load the field grid (IGRF-14 or WMMHR2025); print, write or plot it"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav field`` to its parser."""
    p.add_argument("--at", metavar="LAT,LON", help="print X, Y, Z, F, H, D, I at a point (degrees, or a place name)")
    p.add_argument("--plot", metavar="PATH", help="write the Figure 5 maps (F, X, Y, Z) as PNG; with --field wmmhr "
                                                  "also the crust's maps as PATH's name + '-crust' (e.g. f-crust.png)")
    p.add_argument("--json", metavar="PATH", help="write the elements at --at as JSON (keys X..I)")
    add_env_options(p)


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav field``."""

    at: str | None
    """The point whose elements are printed: LAT,LON in degrees or a place name (None: no point)."""
    plot: str | None
    """PNG of the Figure 5 maps, F, X, Y, Z (None: no maps)."""
    json: str | None
    """File the elements at ``at`` are written to as JSON (None: none)."""
    grid: GridOptions
    """The grid: region, plane, epoch and field model."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(at=args.at, plot=args.plot, json=args.json, grid=GridOptions.from_args(args))


def run(options: Options) -> None:
    """Load (or build) the grid; print its summary, or the elements at --at, and write the maps."""
    from geomagnav.envs.tasks import parse_place
    from geomagnav.field import FieldGrid
    from geomagnav.field.models import FIELD_LABELS

    if options.json is not None and options.at is None:
        raise CLIError("--json writes the elements at a point: give --at LAT,LON too")
    at = parse_place(options.at)[1:] if options.at is not None else None
    grid = FieldGrid.load(options.grid.spec([at] if at else []))
    if options.at is None and options.plot is None and options.json is None:
        print(f"field grid {grid.shape[0]}x{grid.shape[1]} nodes at {grid.h:g} km; "
              f"n {grid.n0:.0f}..{grid.n1:.0f} km, e {grid.e0:.0f}..{grid.e1:.0f} km ({grid.region.label()}, "
              f"{grid.region.crs}, {FIELD_LABELS[grid.spec.field]}, {grid.spec.when.isoformat()})")
    if at is not None:
        _print_elements(grid, *at, options.json)
    if options.plot is not None:
        from geomagnav.experiments.figures import plot_crust_maps, plot_field_maps

        print(f"wrote {plot_field_maps(grid, options.plot)}")
        crust_path = plot_crust_maps(grid, options.plot)
        if crust_path is not None:
            print(f"wrote {crust_path}")


def _print_elements(grid: FieldGrid, lat: float, lon: float, json_path: str | None) -> None:
    """Print X, Y, Z, F, H, D, I at (lat, lon) (and the crust's part of X, Y, Z); write them to ``json_path``."""
    from geomagnav.field.models import FIELD_LABELS, crust_ned

    if not grid.region.contains(lat, lon):
        raise CLIError(f"({lat}, {lon}) is outside the region of the field grid")
    elements = grid.elements_at(lat, lon).as_dict()
    units = {"D": "deg", "I": "deg"}
    spec = grid.spec
    print(f"{FIELD_LABELS[spec.field]} at lat {lat:.4f}, lon {lon:.4f} ({spec.when.isoformat()}, "
          f"{spec.height_km:g} km):")
    for key, value in elements.items():
        print(f"  {key} = {value:12.3f} {units.get(key, 'nT')}")
    crust = crust_ned(spec.field, lat, lon, spec.height_km, spec.when)
    if crust is not None:  # direct synthesis at the point, not the grid's interpolation
        print("  of which the crust (degrees 16-133): " + ", ".join(
            f"{k} {v:+.3f}" for k, v in zip("XYZ", crust, strict=True)) + " nT")
    write_json(json_path, {"lat": lat, "lon": lon, "date": spec.when.isoformat(), "field": spec.field, **elements})
