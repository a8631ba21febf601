"""``geomagnav bench``: the performance benchmarks, ours against the reference libraries, as JSON."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from typing import Any, Self

from geomagnav.cli.options import CLIError, write_json

NAME = "bench"
HELP = "performance benchmarks, ours vs the reference libraries, as JSON"

#: The suites run when --suite is not given: the quick ones (the trainer suites take minutes).
DEFAULT_SUITES = ("field", "wmmhr", "env", "decision")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav bench`` to its parser."""
    # the names of geomagnav.experiments.bench.SUITES, in its order (a test keeps them equal)
    p.add_argument("--suite", action="append",
                   help="run only this suite (repeatable): field, wmmhr, env, decision, train, dagger (a DAgger "
                        "round of the shipped strapdown student's recipe, before and now, ~2 min)")
    p.add_argument("--train", action="store_true",
                   help="add the trainer suite: ours (both update kernels) and skrl PPO_RNN (when installed), "
                        "interleaved, and sb3-contrib RecurrentPPO, 20k steps each (~4 min)")
    p.add_argument("--paper-setup", action="store_true",
                   help="with the trainer suite, also sb3-contrib with one env of 2048 steps, the paper's set-up "
                        "(~4 more minutes)")
    p.add_argument("--json", metavar="PATH", help="also write the results to this file")


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav bench``."""

    suites: tuple[str, ...] | None
    """The suites run (--suite, repeatable; None: :data:`DEFAULT_SUITES`)."""
    train: bool
    """Add the trainer suite."""
    paper_setup: bool
    """With the trainer suite, also sb3-contrib with one env of 2048 steps, the paper's set-up."""
    json: str | None
    """File the results are also written to (None: stdout only)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(suites=tuple(args.suite) if args.suite else None, train=args.train,
                   paper_setup=args.paper_setup, json=args.json)


def run(options: Options) -> None:
    """Run the suites and print their results as JSON (progress on stderr)."""
    from geomagnav.experiments.bench import SUITES

    names = list(options.suites or DEFAULT_SUITES)
    if options.train and "train" not in names:
        names.append("train")
    unknown = [n for n in names if n not in SUITES]
    if unknown:
        raise CLIError(f"unknown benchmark suite {unknown[0]!r}; choose from {', '.join(SUITES)}")
    settings: dict[str, dict[str, Any]] = {"train": {"paper_setup": True}} if options.paper_setup else {}
    for suite in settings:
        if suite not in names:
            raise CLIError(f"--paper-setup is an option of the {suite} suite: add --suite {suite}")
    results = {}
    for name in names:
        print(f"benchmark {name} ...", file=sys.stderr)
        results[name] = SUITES[name](**settings.get(name, {}))
    print(json.dumps(results, indent=1))
    write_json(options.json, results)
