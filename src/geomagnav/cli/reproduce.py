"""``geomagnav reproduce``: every protocol of the paper into one report, or one of the protocols
beyond it (the world's held-out regions, the disturbances, the heading reference)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Self

from geomagnav.cli.options import CLIError, write_json
from geomagnav.paper.reproduction import ReproduceOptions

NAME = "reproduce"
HELP = "every protocol of the paper (Tables 2, 3; Figures 5, 6, 7, 10, 12) into one REPORT.md"

#: The paper's protocols: the defaults of --seeds, --tasks and --decision-tasks.
PAPER = ReproduceOptions()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav reproduce`` to its parser."""
    p.add_argument("--quick", action="store_true",
                   help="use the shipped models (under 10 minutes) instead of training every learned model again")
    p.add_argument("--out", default="results/reproduce", metavar="DIR",
                   help="output folder (default results/reproduce)")
    p.add_argument("--seeds", type=int, default=PAPER.seeds,
                   help=f"evaluation seeds: task sets and env seeds 0..K-1 (default {PAPER.seeds})")
    p.add_argument("--tasks", type=int, default=PAPER.tasks,
                   help=f"random tasks per seed in Table 2 (default {PAPER.tasks}, the paper's)")
    p.add_argument("--decision-tasks", type=int, default=PAPER.decision_tasks,
                   help=f"identical single-vehicle tasks of Figure 12 (default {PAPER.decision_tasks}, the paper's)")
    p.add_argument("--world", action="store_true",
                   help="instead of the paper's protocols, the world protocol: the navigators in the 14 held-out "
                        "regions, every sensor (heading-ref at a stated 0.3°), noise none / 100 nT / rm3100 on IGRF-14 "
                        "and none / 5 / 100 nT on WMMHR, --tasks tasks each -> OUT/WORLD.md "
                        "(default 300 tasks; 100 is the documented run); with --quick the shipped world "
                        "navigators, without it they are trained again from their cards first (~20 min)")
    p.add_argument("--disturbances", action="store_true",
                   help="instead of the paper's protocols, the disturbance protocol: the shipped navigators on "
                        "igrf14 / wmmhr x no / quiet / storm external variation x no / 200 nT bias at 100 nT "
                        "noise, every sensor (heading-ref at a stated 0.3 deg), the paper's region and the held-out "
                        "regions, --tasks tasks each -> OUT/DISTURBANCES.md (50 is the documented run)")
    p.add_argument("--heading", action="store_true",
                   help="instead of the paper's protocols, the heading-reference protocol: the shipped navigators "
                        "under --sensor heading-ref at heading errors 0 / 0.1 / 0.3 / 1 / 3 deg x noise none / "
                        "100 nT / rm3100 in the paper's region, --tasks tasks -> OUT/HEADING.md (the default "
                        "300 is the documented run, ~5 min)")
    p.add_argument("--agent", dest="agents", action="append", metavar="NAME",
                   help="with --world: also fly this navigator in every region, sensor and noise it reads (a "
                        "registered name, package.module:factory or an installed plug-in's name; repeatable)")
    p.add_argument("--json", metavar="PATH", help="also write the report's numbers as JSON")


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav reproduce``."""

    quick: bool
    """Fly the shipped models instead of training every learned model again."""
    out: str
    """Output folder (default results/reproduce)."""
    seeds: int
    """Evaluation seeds 0..K-1: task sets and env seeds (default 3)."""
    tasks: int
    """Random tasks per seed in Table 2, or per cell of the other protocols (default 300)."""
    decision_tasks: int
    """Identical single-vehicle tasks of Figure 12 (default 200)."""
    world: bool
    """Run the world protocol instead of the paper's."""
    disturbances: bool
    """Run the disturbance protocol instead of the paper's."""
    heading: bool
    """Run the heading-reference protocol instead of the paper's."""
    agents: tuple[str, ...]
    """Navigators the world protocol flies besides its own (--agent, repeatable)."""
    json: str | None
    """File the report's numbers are written to as JSON (None: none)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(quick=args.quick, out=args.out, seeds=args.seeds, tasks=args.tasks,
                   decision_tasks=args.decision_tasks, world=args.world, disturbances=args.disturbances,
                   heading=args.heading, agents=tuple(args.agents or ()), json=args.json)


def run(options: Options) -> None:
    """Run the protocol the options choose and print or write its report."""
    if options.world + options.disturbances + options.heading > 1:
        raise CLIError("--world, --disturbances and --heading are three protocols; run them one at a time")
    if options.agents and not options.world:
        raise CLIError("--agent adds a navigator to the world protocol: give --world too")
    out = Path(options.out)
    if options.heading:
        from geomagnav.paper.heading import write_heading_report

        command = f"geomagnav reproduce --heading --tasks {options.tasks}"
        print(f"wrote {write_heading_report(out, options.tasks, command=command)}")
    elif options.disturbances:
        from geomagnav.paper.disturbances import write_disturbance_report

        command = f"geomagnav reproduce --disturbances --tasks {options.tasks}"
        print(f"wrote {write_disturbance_report(out, options.tasks, command=command)}")
    elif options.world:
        _world(options)
    else:
        _paper(options)


def _world(options: Options) -> None:
    """The world protocol, with the navigators of --agent besides its own."""
    from geomagnav.agents.registry import make_navigator
    from geomagnav.paper.world import AGENTS, write_world_report

    extra = [a for a in options.agents if a not in AGENTS]
    for agent in extra:
        make_navigator(agent)  # an unknown or broken one is refused before any region is flown
    command = "geomagnav reproduce --world" + (" --quick" if options.quick else "") + f" --tasks {options.tasks}" + \
        "".join(f" --agent {a}" for a in extra)
    report = write_world_report(Path(options.out), options.tasks, command=command, quick=options.quick,
                                navigators=(*AGENTS, *extra))
    print(f"wrote {report}")


def _paper(options: Options) -> None:
    """The paper's protocols into REPORT.md; its command line names the options that differ from the paper's."""
    from geomagnav.paper.reproduce import reproduce, reproduction_json

    counts = {"seeds": options.seeds, "tasks": options.tasks, "decision_tasks": options.decision_tasks}
    command = "geomagnav reproduce" + (" --quick" if options.quick else "") + \
        "".join(f" --{k.replace('_', '-')} {v}" for k, v in counts.items() if v != getattr(PAPER, k))
    rep = reproduce(ReproduceOptions(Path(options.out), options.quick, options.seeds, options.tasks,
                                     options.decision_tasks, command=command))
    write_json(options.json, reproduction_json(rep))
