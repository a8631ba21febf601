"""The `geomagnav` command line. Bad input: one line on stderr, exit status 2.

| module | what |
|---|---|
| :mod:`.options` | the one-line error, JSON output, the options that build an env |
| :mod:`.common` | what a command module is; the options of a navigator's run and of a study |
| :mod:`.checks` | the checks every command's options pass before any work |
| one a command (:data:`COMMANDS`) | its arguments, its options dataclass, its ``run`` |
| this one | the parser and :func:`main` |
"""

from __future__ import annotations

import argparse
import sys
import typing
from collections.abc import Sequence

from geomagnav.cli import bench, demo, evaluate, export, field, navigate, reproduce, sweep, train, tune
from geomagnav.cli.checks import preflight
from geomagnav.cli.common import Command
from geomagnav.cli.options import EXIT_BAD_INPUT, CLIError, _config, env_config, env_grid
from geomagnav.cli.train import training_nav, training_recipe

__all__ = ["COMMANDS", "CLIError", "_config", "build_parser", "env_config", "env_grid", "main", "training_nav",
           "training_recipe"]

#: The commands by name, in the order ``geomagnav --help`` lists them.
COMMANDS: dict[str, Command] = {command.NAME: command for command in (
    demo, field, evaluate, navigate, train, reproduce, export, bench, tune, sweep)}


# ---------------------------------------------------------------------- parser
class OneLineParser(argparse.ArgumentParser):
    """argparse with its usage errors in one line, pointing at ``--help`` instead of
    printing the usage block; the subcommands' parsers are of this class too."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``geomagnav``: one subparser a command of :data:`COMMANDS`."""
    parser = OneLineParser(prog="geomagnav", description="Map-free geomagnetic navigation on IGRF-14.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS.values():
        command.add_arguments(sub.add_parser(command.NAME, help=command.HELP, description=command.HELP))
    return parser


# Options whose value may be a southern/western "LAT,LON" such as -8.84,13.23 (or a --region such as
# -35,-25,140,150, or a --bias such as -5,-5,-5, refused then by its own message), which argparse would
# otherwise take for an option.
_LATLON_OPTIONS = ("--at", "--from", "--to", "--region", "--bias")


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in _LATLON_OPTIONS:
            value = next(it, None)
            if value is not None and _is_numbers(value):
                out.append(f"{arg}={value}")
                continue
            out.append(arg)
            if value is not None:
                out.append(value)
        else:
            out.append(arg)
    return out


def _is_numbers(value: str) -> bool:
    """``-8.84,13.23``, ``-inf,13``, ``-.9e1,13``: a value starting with '-' whose comma-separated parts
    all parse as numbers (inf and nan included; the place parser then judges them)."""
    if not value.startswith("-"):
        return False
    try:
        [float(part) for part in value.split(",")]
    except ValueError:
        return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command of ``argv`` (default ``sys.argv[1:]``); its exit status."""
    parser = build_parser()
    try:
        args, unknown = parser.parse_known_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # --help (0) or a usage error (2, already one line on stderr)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    if unknown:  # named by the command they were given to, not by the top-level parser
        print(f"geomagnav {args.command}: error: unrecognized arguments: {' '.join(unknown)} "
              f"(see geomagnav {args.command} --help)", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        preflight(args)
        command = COMMANDS[args.command]
        command.run(command.Options.from_args(args))
    except (CLIError, ValueError, OSError) as exc:  # OSError: a file system failure, not a bug
        print(f"geomagnav {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print(f"geomagnav {args.command}: error: out of memory", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"geomagnav {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
