"""What a command module is (:class:`Command`) and the options that two commands share: a navigator
flown on tasks (``evaluate``, ``navigate``) and a study of training runs (``tune``, ``sweep``)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, Self

from geomagnav.cli.options import CLIError, EnvOptions, add_env_options

if TYPE_CHECKING:
    from geomagnav.agents.base import Navigator
    from geomagnav.agents.registry import NavigatorSpec
    from geomagnav.envs import NavConfig


class CommandOptions(Protocol):
    """A command's options: a frozen dataclass built from the parsed arguments."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self: ...


class Command(Protocol):
    """A command module: its name and one-line help, the arguments it adds to its parser, its options
    and the function that runs it."""

    NAME: str
    HELP: str
    Options: type[CommandOptions]

    def add_arguments(self, p: argparse.ArgumentParser) -> None: ...

    def run(self, options: Any) -> None: ...


# ---------------------------------------------------------------------- a navigator on tasks: evaluate, navigate
def _listed(specs: list[NavigatorSpec]) -> str:
    return "; ".join(f"{s.name}: {s.summary}" + ("" if len(s.sensors) > 1 else f" ({s.sensors[0]} only)")
                     for s in specs)


def add_run_options(p: argparse.ArgumentParser) -> None:
    """Add the options of a navigator's run: --agent (the registry's navigators, by kind), --model,
    --noise, --seed, --max-steps, --json, --plot and the env's."""
    from geomagnav.agents.registry import NAVIGATORS

    specs = list(NAVIGATORS.values())
    p.add_argument("--agent", required=True, metavar="NAME",
                   help="learned navigators -- " + _listed([s for s in specs if s.kind == "learned"])
                   + ". Classical baselines -- " + _listed([s for s in specs if s.kind == "classical"
                                                            and not s.privileged])
                   + ". Privileged references, which read the truth -- " + _listed([s for s in specs
                                                                                    if s.privileged])
                   + ". Any of them + '+hard-iron' (strapdown only, e.g. mpsc+hard-iron): calibrates its "
                     "magnetometer's horizontal hard iron in flight after a 9 km compass swing; + '+search' (e.g. "
                     "ppo-lstm+search): escapes a local minimum of the signature distance. Your own: "
                     "package.module:factory or an installed plug-in's name (docs/extending.md)")
    p.add_argument("--model", help="model file of a learned agent (default: the shipped model)")
    p.add_argument("--noise", default="none", help="none, a sigma in nT (e.g. 100) or rm3100 (default none)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tasks and the env (default 0)")
    p.add_argument("--max-steps", type=int, help="step budget (default 400)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.add_argument("--plot", metavar="PATH", help="write a trajectory map (PNG)")
    add_env_options(p)


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """The options of a navigator's run (:func:`add_run_options`)."""

    agent: str
    """A registered navigator, NAME+hard-iron, NAME+search, package.module:factory or an installed plug-in's name."""
    model: str | None
    """Model card path or shipped model name of a learned agent (None: the shipped model)."""
    seed: int
    """Seed of the tasks and the env (default 0)."""
    json: str | None
    """File the results are written to as JSON (None: none)."""
    plot: str | None
    """PNG of the trajectory map (None: none, or the command's default map)."""
    env: EnvOptions
    """The env, its noise and step budget included."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(agent=args.agent, model=args.model, seed=args.seed, json=args.json, plot=args.plot,
                   env=EnvOptions.from_args(args))

    def navigator(self, config: NavConfig) -> Navigator:
        """The navigator of --agent/--model/--seed for the sensor and region of ``config``."""
        from geomagnav.agents.registry import make_navigator

        return make_navigator(self.agent, self.model, seed=self.seed, sensor=config.sensor,
                              region=config.grid.region)


def print_metrics(agent: str, m: dict[str, Any]) -> None:
    """Print a run's headline metrics in one line."""
    print(f"{agent}: SR {100 * m['sr']:.1f} %  SPL {100 * m['spl']:.1f} %  false successes "
          f"{100 * m['false_success_rate']:.1f} %  median final error {m['final_error_km_median']:.1f} km  "
          f"decision {1e6 * m['decision_time_s_median']:.1f} µs/vehicle  ({m['n_tasks']} tasks)")


# ---------------------------------------------------------------------- a study of training runs: tune, sweep
def add_study_options(p: argparse.ArgumentParser, what: str) -> None:
    """Add the options of a study named after the command ``what``: --algo, --timesteps, --storage,
    --study, --timeout, --out, --noise, --eval-tasks, --eval-seed, --heartbeat, --json and the env's."""
    from geomagnav.experiments.tune.defaults import ALGOS, DEFAULT_STORAGE, EVAL_SEED, EVAL_TASKS, HEARTBEAT_S

    p.add_argument("--algo", required=True, choices=ALGOS)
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


@dataclass(frozen=True, kw_only=True)
class StudyOptions:
    """The options of a study (:func:`add_study_options`)."""

    algo: str
    """The algorithm every trial trains: ppo or ppo-lstm."""
    timesteps: int | None
    """Training steps per trial (None: the config's)."""
    storage: str | None
    """Optuna RDB URL shared by all workers (None: the SQLite file under results/tune)."""
    name: str | None
    """The study's name (--study; None: COMMAND-ALGO)."""
    timeout: float | None
    """Seconds after which no trial starts (None: no limit)."""
    out: str | None
    """Folder of the trial runs (None: results/COMMAND/STUDY)."""
    eval_tasks: int
    """Held-out random tasks of the objective."""
    eval_seed: int
    """Seed of the held-out tasks and their env, never a training seed."""
    heartbeat: int
    """Seconds between a worker's heartbeats; a trial silent for twice as long is failed and retried."""
    json: str | None
    """File the study's results are written to as JSON (None: none)."""
    env: EnvOptions
    """The env of training and evaluation, its noise included."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(algo=args.algo, timesteps=args.timesteps, storage=args.storage, name=args.study,
                   timeout=args.timeout, out=args.out, eval_tasks=args.eval_tasks, eval_seed=args.eval_seed,
                   heartbeat=args.heartbeat, json=args.json, env=EnvOptions.from_args(args))

    def check_positive(self, option: str, count: int) -> None:
        """The command's count (``option``, e.g. trials) and the study's own counts and times are positive."""
        for name, value in ((option, count), ("timeout", self.timeout), ("timesteps", self.timesteps),
                            ("eval-tasks", self.eval_tasks), ("heartbeat", self.heartbeat)):
            if value is not None and value <= 0:
                raise CLIError(f"--{name} must be positive, got {value:g}")
