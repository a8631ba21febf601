"""The `geomagnav` command line. Bad input: one line on stderr, exit status 2.

| module | what |
|---|---|
| :mod:`.options` | the one-line error, JSON output, the options that build an env and a navigator |
| :mod:`.checks` | the checks every command's options pass before any work |
| :mod:`.commands` | one function per command |
| this one | the parser and :func:`main` |
"""

from __future__ import annotations

import argparse
import sys
import typing
from collections.abc import Callable, Sequence

from geomagnav.cli.checks import preflight
from geomagnav.cli.commands import (
    cmd_bench,
    cmd_demo,
    cmd_evaluate,
    cmd_export,
    cmd_field,
    cmd_navigate,
    cmd_reproduce,
    cmd_sweep,
    cmd_train,
    cmd_tune,
)
from geomagnav.cli.options import (
    DISTURBANCE_COMMANDS,
    EXIT_BAD_INPUT,
    SENSOR_COMMANDS,
    CLIError,
    _add_sensor_option,
    _config,
    add_disturbance_options,
    add_env_options,
    env_config,
    env_grid,
    training_nav,
)

__all__ = ["CLIError", "_config", "build_parser", "env_config", "env_grid", "main", "training_nav"]

# ---------------------------------------------------------------------- parser
class OneLineParser(argparse.ArgumentParser):
    """argparse with its usage errors in one line, pointing at ``--help`` instead of
    printing the usage block; the subcommands' parsers are of this class too."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="geomagnav", description="Map-free geomagnetic navigation on IGRF-14.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, handler: Callable[[argparse.Namespace], None], help_: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(handler=handler)
        return p

    p = add("demo", cmd_demo, "the main job on embedded defaults: navigators on city pairs and random tasks")
    p.add_argument("--out", default="results/demo", help="output folder (default results/demo)")
    add_env_options(p)

    p = add("field", cmd_field, "build or load the field grid (IGRF-14 or WMMHR2025); print, write or plot it")
    p.add_argument("--at", metavar="LAT,LON", help="print X, Y, Z, F, H, D, I at a point (degrees, or a place name)")
    p.add_argument("--plot", metavar="PATH", help="write the Figure 5 maps (F, X, Y, Z) as PNG; with --field wmmhr "
                                                  "also the crust's maps as PATH's name + '-crust' (e.g. f-crust.png)")
    p.add_argument("--json", metavar="PATH", help="write the elements at --at as JSON (keys X..I)")
    add_env_options(p)

    def add_run_options(p: argparse.ArgumentParser) -> None:
        from geomagnav.agents.registry import NAVIGATORS, NavigatorSpec

        def listed(specs: list[NavigatorSpec]) -> str:
            return "; ".join(f"{s.name}: {s.summary}" + ("" if len(s.sensors) > 1 else f" ({s.sensors[0]} only)")
                             for s in specs)

        specs = list(NAVIGATORS.values())
        p.add_argument("--agent", required=True, metavar="NAME",
                       help="learned navigators -- " + listed([s for s in specs if s.kind == "learned"])
                       + ". Classical baselines -- " + listed([s for s in specs if s.kind == "classical"
                                                              and not s.privileged])
                       + ". Privileged references, which read the truth -- " + listed([s for s in specs
                                                                                       if s.privileged])
                       + ". Any of them + '+hard-iron' (strapdown only, e.g. mpsc+hard-iron): calibrates its "
                         "magnetometer's horizontal hard iron in flight after a 9 km compass swing. Your own: "
                         "package.module:factory or an installed plug-in's name (docs/extending.md)")
        p.add_argument("--model", help="model file of a learned agent (default: the shipped model)")
        p.add_argument("--noise", default="none", help="none, a sigma in nT (e.g. 100) or rm3100 (default none)")
        p.add_argument("--seed", type=int, default=0, help="seed of the tasks and the env (default 0)")
        p.add_argument("--max-steps", type=int, help="step budget (default 400)")
        p.add_argument("--json", metavar="PATH", help="write the results as JSON")
        p.add_argument("--plot", metavar="PATH", help="write a trajectory map (PNG)")
        add_env_options(p)

    p = add("evaluate", cmd_evaluate, "run a navigator on many tasks and report SR, SPL and the other metrics")
    add_run_options(p)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--tasks", type=int, default=300, help="number of random tasks (default 300)")
    group.add_argument("--tasks-file", metavar="F", help="JSON task file instead of random tasks")

    p = add("navigate", cmd_navigate, "run a navigator on one task and write its trajectory map")
    add_run_options(p)
    p.add_argument("--from", dest="from_", required=True, metavar="P", help="start: a place name or LAT,LON")
    p.add_argument("--to", required=True, metavar="P", help="target: a place name or LAT,LON")

    p = add("train", cmd_train, "train a learned navigator (checkpoints, curves, model card)")
    p.add_argument("--algo", required=True, choices=("ppo", "ppo-lstm"))
    p.add_argument("--config", metavar="YAML", help="hyperparameters (default: the paper's Table 1)")
    p.add_argument("--timesteps", type=int, help="training steps (default: the config's, 1,000,000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", default="none", help="sensor noise during training (default none, as the paper)")
    p.add_argument("--noise-scales", metavar="F,F,...",
                   help="curriculum: each episode scales the noise by one of these factors, e.g. 0,0.25,0.5,1")
    p.add_argument("--beta", type=float, help="weight of the reward's heading term (default 0.1; docs/environment.md)")
    p.add_argument("--world", action="store_true",
                   help="train on the world's training regions (geomagnav.field.world: 31 boxes over the globe, "
                        "one drawn per episode) instead of one region; the held-out regions are never trained on")
    p.add_argument("--identifiable-tasks", action="store_true",
                   help="train only on random tasks whose target's H and Z do not recur beyond 25 km of it "
                        "(no ghost: geomagnav.envs.identifiability); the field map chooses the tasks, no "
                        "navigator sees it")
    p.add_argument("--out", metavar="DIR", help="run folder (default results/train/ALGO-seedS)")
    add_env_options(p)
    p.add_argument("--resume", action="store_true", help="continue from the run folder's checkpoint")
    p.add_argument("--overwrite", action="store_true",
                   help="start afresh in a run folder that holds a run: the old run is moved aside to "
                        "DIR.replaced-N, never deleted")
    from geomagnav.inputs.kinds import DEFAULT_INPUTS, INPUT_KINDS

    p.add_argument("--inputs", default=DEFAULT_INPUTS, choices=tuple(INPUT_KINDS),
                   help="policy inputs: " + "; ".join(f"{k.name}: {k.summary}" for k in INPUT_KINDS.values()))
    p.add_argument("--init", metavar="MODEL",
                   help="ppo-lstm only: start PPO from this model (card path or shipped name, same --inputs), "
                        "e.g. to fine-tune a DAgger student; see actor_warmup_updates in the config")
    # experiments.imitate.TEACHERS' names, by hand so that --help need not import torch (a test keeps them equal)
    p.add_argument("--teacher", choices=("filter-oracle", "magnetic-filter-oracle", "fit", "kalman"),
                   help="instead of PPO, DAgger from this navigator (privileged, or the map-free fit or kalman "
                        "under strapdown) into the actor of --algo "
                        "(ppo-lstm, or ppo: the memoryless MLP); the student sees only its --inputs "
                        "(geomagnav.experiments.imitate); --timesteps counts all "
                        "rounds' samples (512k a round; default 10 rounds)")
    p.add_argument("--teacher-margin", type=float,
                   help="with --teacher filter-oracle: its aim's pull-back along its estimate's long axis, "
                        "in σ (default 1; 0 heads straight for the estimate)")
    p.add_argument("--teacher-forgetting", type=float,
                   help="with --teacher filter-oracle: its filter's forgetting per step (default 0.98)")
    p.add_argument("--teacher-weave-deg", type=float,
                   help="with --teacher filter-oracle: its end-game weave across the target's line, degrees "
                        "(default 20; 0: none)")
    p.add_argument("--teacher-linearization", choices=("trapezoid", "tangent"),
                   help="with --teacher filter-oracle: each past constraint's gradient, the mean of its own and "
                        "the current one (trapezoid, default) or its own (tangent)")
    p.add_argument("--lead", metavar="MODEL",
                   help="with --teacher: a learned model (card path or shipped name) flies every episode from its "
                        "start until a noise-gated pair led by it would hand the vehicle over (for its first "
                        "--lead-steps steps): the start such a pair gives the student as its quiet "
                        "member (python -m geomagnav.paper.ship --pair ... --lead noisy)")
    p.add_argument("--lead-steps", type=int,
                   help="with --lead: the steps of each episode it flies (default 4, the pair's "
                        "decide_at_step)")

    p = add("reproduce", cmd_reproduce, "every protocol of the paper (Tables 2, 3; Figures 5, 6, 7, 10, 12) "
                                        "into one REPORT.md")
    p.add_argument("--quick", action="store_true",
                   help="use the shipped models (under 10 minutes) instead of training every learned model again")
    p.add_argument("--out", default="results/reproduce", metavar="DIR",
                   help="output folder (default results/reproduce)")
    p.add_argument("--seeds", type=int, default=3, help="evaluation seeds: task sets and env seeds 0..K-1 (default 3)")
    p.add_argument("--tasks", type=int, default=300, help="random tasks per seed in Table 2 (default 300, the paper's)")
    p.add_argument("--decision-tasks", type=int, default=200,
                   help="identical single-vehicle tasks of Figure 12 (default 200, the paper's)")
    p.add_argument("--world", action="store_true",
                   help="instead of the paper's protocols, the world protocol: the navigators in the 12 held-out "
                        "regions, both sensors, noise none / 100 nT / rm3100, --tasks tasks each -> OUT/WORLD.md "
                        "(default 300 tasks; 100 is the documented run); with --quick the shipped world "
                        "navigators, without it they are trained again from their cards first (~20 min)")
    p.add_argument("--disturbances", action="store_true",
                   help="instead of the paper's protocols, the disturbance protocol: the shipped navigators on "
                        "igrf14 / wmmhr x no / quiet / storm external variation x no / 200 nT bias at 100 nT "
                        "noise, both sensors, the paper's region and the held-out regions, --tasks tasks each "
                        "-> OUT/DISTURBANCES.md (100 is the documented run)")
    p.add_argument("--heading", action="store_true",
                   help="instead of the paper's protocols, the heading-reference protocol: the shipped navigators "
                        "under --sensor heading-ref at heading errors 0 / 0.1 / 0.3 / 1 / 3 deg x noise none / "
                        "100 nT / rm3100 in the paper's region, --tasks tasks -> OUT/HEADING.md (the default "
                        "300 is the documented run, ~5 min)")
    p.add_argument("--agent", dest="agents", action="append", metavar="NAME",
                   help="with --world: also fly this navigator in every region, sensor and noise it reads (a "
                        "registered name, package.module:factory or an installed plug-in's name; repeatable)")
    p.add_argument("--json", metavar="PATH", help="also write the report's numbers as JSON")

    p = add("export", cmd_export, "export a PPO-LSTM policy to ONNX for edge devices")
    p.add_argument("--model", help="model card or shipped model name (default: the shipped ppo-lstm)")
    p.add_argument("--onnx", required=True, metavar="OUT", help="output .onnx file")

    p = add("bench", cmd_bench, "performance benchmarks, ours vs the reference libraries, as JSON")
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
    def add_study_options(p: argparse.ArgumentParser, what: str) -> None:
        from geomagnav.experiments.tune.defaults import DEFAULT_STORAGE, EVAL_SEED, EVAL_TASKS, HEARTBEAT_S

        p.add_argument("--algo", required=True, choices=("ppo", "ppo-lstm"))
        p.add_argument("--timesteps", type=int, help="training steps per trial (default: the config's)")
        p.add_argument("--storage", metavar="URL", help=f"Optuna RDB URL shared by all workers, e.g. "
                       f"postgresql://user@host/db (default {DEFAULT_STORAGE})")
        p.add_argument("--study", metavar="NAME", help=f"study name; workers with the same one share it "
                       f"(default {what}-ALGO)")
        p.add_argument("--timeout", type=float, metavar="S", help="stop starting trials after S seconds")
        p.add_argument("--out", metavar="DIR", help=f"trial runs (default results/{what}/STUDY)")
        p.add_argument("--noise", default="none", help="sensor noise in training and evaluation (default none)")
        p.add_argument("--eval-tasks", type=int, default=EVAL_TASKS,
                       help=f"held-out random tasks of the objective (default {EVAL_TASKS})")
        p.add_argument("--eval-seed", type=int, default=EVAL_SEED,
                       help=f"seed of the held-out tasks and their env, never a training seed (default {EVAL_SEED})")
        p.add_argument("--heartbeat", type=int, default=HEARTBEAT_S, metavar="S",
                       help=f"worker heartbeat; a trial silent for 2*S s is failed and retried (default {HEARTBEAT_S})")
        p.add_argument("--json", metavar="PATH", help="write the study's results as JSON")
        add_env_options(p)

    p = add("tune", cmd_tune, "Optuna hyperparameter study (SQLite file by default, any RDB URL for many workers)")
    add_study_options(p, "tune")
    p.add_argument("--trials", type=int, required=True, help="the study ends with N trials complete or pruned")
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial (default 0)")
    p.add_argument("--config", metavar="YAML", help="base config the sampled values override (default Table 1)")
    p.add_argument("--sampler-seed", type=int, help="seed of the TPE sampler (default random)")

    p = add("sweep", cmd_sweep, "train one config with K seeds; mean and 95 %% CI of the held-out SR and SPL")
    add_study_options(p, "sweep")
    p.add_argument("--seeds", type=int, required=True, metavar="K", help="training seeds S..S+K-1")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first training seed (default 0)")
    p.add_argument("--config", metavar="YAML", help="the config (default Table 1), e.g. the best.yaml of a tune")
    for name in SENSOR_COMMANDS:
        _add_sensor_option(sub.choices[name])
    for name in DISTURBANCE_COMMANDS:
        add_disturbance_options(sub.choices[name])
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
        args.handler(args)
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
