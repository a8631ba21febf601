"""``geomagnav train``: a learned navigator trained by PPO, or by DAgger from a teacher, into a run
folder (checkpoints, curves, model card)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

from geomagnav.cli.options import (
    CLIError,
    EnvOptions,
    add_disturbance_options,
    add_env_options,
    add_sensor_options,
)

if TYPE_CHECKING:
    from geomagnav.envs import NavConfig
    from geomagnav.experiments.recipe import Recipe

NAME = "train"
HELP = "train a learned navigator (checkpoints, curves, model card)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav train`` to its parser."""
    from geomagnav.agents.registry import navigator_names
    from geomagnav.envs.sensor import SENSORS
    from geomagnav.inputs.kinds import INPUT_KINDS

    p.add_argument("--algo", required=True, choices=tuple(navigator_names("learned")))
    p.add_argument("--config", metavar="YAML", help="hyperparameters (default: the paper's Table 1)")
    p.add_argument("--timesteps", type=int, help="training steps (default: the config's, 1,000,000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", default="none", help="sensor noise during training (default none, as the paper)")
    p.add_argument("--noise-scales", metavar="F,F,...",
                   help="curriculum: each episode scales the noise by one of these factors, e.g. 0,0.25,0.5,1")
    p.add_argument("--beta", type=float, help="weight of the reward's heading term (default 0.1; docs/environment.md)")
    p.add_argument("--world", action="store_true",
                   help="train on the world's training regions (geomagnav.field.world: 31 boxes over the globe, "
                        "one drawn per episode; with --field wmmhr also 2 where the crust is strong) instead of one "
                        "region; the held-out regions are never trained on")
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
    defaults = ", ".join(f"{s.default_inputs} under {name}" for name, s in SENSORS.items())
    p.add_argument("--inputs", choices=tuple(INPUT_KINDS),
                   help=f"policy inputs (default: the sensor's, {defaults}): "
                        + "; ".join(f"{k.name}: {k.summary}" for k in INPUT_KINDS.values()))
    p.add_argument("--init", metavar="MODEL",
                   help="ppo-lstm only: start from this model (card path or shipped name, same --inputs): PPO, "
                        "e.g. to fine-tune a DAgger student (see actor_warmup_updates in the config), or with "
                        "--teacher a DAgger student, its input statistics kept")
    p.add_argument("--residual-floor", type=float, metavar="NT",
                   help="ppo-lstm runs and DAgger students: the fit residual the estimator's error-ellipse "
                        "features add in quadrature, nT (default 0.1); the model card keeps it, so the model "
                        "flies with it")
    p.add_argument("--reach", type=float, metavar="KM",
                   help="ppo-lstm runs and DAgger students: the length at which the inputs' distances and error "
                        "ellipses level off, km, r -> r / (1 + r / KM) (default: none); the model card keeps it")
    _add_teacher_arguments(p)
    add_sensor_options(p)
    add_disturbance_options(p)


def _add_teacher_arguments(p: argparse.ArgumentParser) -> None:
    """Add --teacher, its --teacher-* settings, --lead and --lead-steps."""
    from geomagnav.agents.classical.filter_oracle import LINEARIZATIONS
    from geomagnav.experiments.imitation_config import FLATNESS_ALONG

    # experiments.imitate.TEACHERS' names, by hand so that --help need not import torch (a test keeps them equal)
    p.add_argument("--teacher", choices=("filter-oracle", "magnetic-filter-oracle", "fit", "kalman", "map-oracle"),
                   help="instead of PPO, DAgger from this navigator (privileged, or the map-free fit or kalman "
                        "under strapdown; map-oracle reads the field map, the crust included) into the actor of "
                        "--algo "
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
    p.add_argument("--teacher-linearization", choices=LINEARIZATIONS,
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
    p.add_argument("--flatness", type=float, metavar="W",
                   help="with --teacher: fit the student also to keep its action still where a float32 unit of "
                        "the readings moves its inputs, with this weight (geomagnav.experiments.flatness; "
                        "default 0: none; 1e7 (ppo) and 1e8 (ppo-lstm) bring the strapdown students under the "
                        "rounding bound)")
    p.add_argument("--flatness-along", choices=FLATNESS_ALONG,
                   help="with --flatness: move the inputs by each input's rounding scale over the sensitivity "
                        "flights, with random signs (scale, the default), or by each step's own move under a "
                        "float32 unit of its readings, computed alongside (rounding)")
    p.add_argument("--flatness-tail", type=float, metavar="SHARE",
                   help="with --flatness: weigh only this share of each batch's steps, those whose action the "
                        "penalty moves most (default 1: every step)")


@dataclass(frozen=True, kw_only=True)
class TeacherOptions:
    """--teacher and the DAgger settings that go with it; None: the setting's default."""

    teacher: str | None
    """The navigator DAgger imitates (None: PPO, no DAgger)."""
    teacher_margin: float | None
    """filter-oracle's pull-back of its aim along its estimate's long axis, in σ (default 1)."""
    teacher_forgetting: float | None
    """filter-oracle's forgetting per step (default 0.98)."""
    teacher_linearization: str | None
    """filter-oracle's gradient of a past constraint: trapezoid (default) or tangent."""
    teacher_weave_deg: float | None
    """filter-oracle's end-game weave across the target's line, degrees (default 20)."""
    lead: str | None
    """A learned model (card path or shipped name) that flies each episode's first steps."""
    lead_steps: int | None
    """The steps of each episode that ``lead`` flies (default 4)."""
    flatness: float | None
    """The weight of the student's rounding-flatness penalty (default 0)."""
    flatness_along: str | None
    """What that penalty moves the inputs by: ``scale`` (default) or ``rounding``."""
    flatness_tail: float | None
    """The share of each batch's steps that penalty weighs, those it moves most (default 1: all)."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(teacher=args.teacher, teacher_margin=args.teacher_margin,
                   teacher_forgetting=args.teacher_forgetting, teacher_linearization=args.teacher_linearization,
                   teacher_weave_deg=args.teacher_weave_deg, lead=args.lead, lead_steps=args.lead_steps,
                   flatness=args.flatness, flatness_along=args.flatness_along, flatness_tail=args.flatness_tail)

    def given(self) -> dict[str, Any]:
        """The :class:`~geomagnav.experiments.imitate.ImitationConfig` settings given, by field name."""
        settings = {"teacher_margin": self.teacher_margin, "teacher_forgetting": self.teacher_forgetting,
                    "teacher_linearization": self.teacher_linearization, "teacher_weave_deg": self.teacher_weave_deg,
                    "lead": self.lead, "lead_steps": self.lead_steps, "flatness": self.flatness,
                    "flatness_along": self.flatness_along, "flatness_tail": self.flatness_tail}
        return {k: v for k, v in settings.items() if v is not None}


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav train``."""

    algo: str
    """The learned navigator trained: ppo or ppo-lstm."""
    config: str | None
    """YAML of hyperparameters (None: the paper's Table 1)."""
    timesteps: int | None
    """Training steps (None: the config's, 1,000,000; with a teacher, all DAgger rounds' samples)."""
    seed: int
    """Training seed (default 0)."""
    noise_scales: str | None
    """Curriculum as typed, F,F,...: each episode scales the noise by one of these factors (None: none)."""
    beta: float | None
    """Weight of the reward's heading term (None: the env's, 0.1)."""
    world: bool
    """Train on the world's training regions instead of one region."""
    identifiable_tasks: bool
    """Train only on tasks whose target's H and Z do not recur beyond 25 km of it."""
    out: str | None
    """Run folder (None: results/train/ALGO-seedS)."""
    resume: bool
    """Continue from the run folder's checkpoint."""
    overwrite: bool
    """Start afresh in a run folder that holds a run, the old one moved aside."""
    inputs: str | None
    """The policy's inputs, a registered input kind (None: the sensor's default)."""
    init: str | None
    """Model (card path or shipped name) a ppo-lstm run, PPO or DAgger, starts from (None: a fresh policy)."""
    residual_floor: float | None
    """nT: the estimator's error-ellipse residual floor (None: the inputs' default, 0.1 nT)."""
    reach: float | None
    """km: the length at which the inputs' distances level off (None: the inputs' default, none)."""
    teacher: TeacherOptions
    """DAgger's teacher and its settings."""
    env: EnvOptions
    """The env trained in, its noise included."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(algo=args.algo, config=args.config, timesteps=args.timesteps, seed=args.seed,
                   noise_scales=args.noise_scales, beta=args.beta, world=args.world,
                   identifiable_tasks=args.identifiable_tasks, out=args.out, resume=args.resume,
                   overwrite=args.overwrite, inputs=args.inputs, init=args.init, residual_floor=args.residual_floor,
                   reach=args.reach,
                   teacher=TeacherOptions.from_args(args), env=EnvOptions.from_args(args))

    def nav(self) -> NavConfig:
        """The env trained on: the env's options with --noise-scales, --beta, --identifiable-tasks, --world."""
        nav = self.env.config()
        if self.noise_scales:
            try:
                scales = tuple(float(x) for x in self.noise_scales.split(","))
            except ValueError:
                raise CLIError(f"--noise-scales expects numbers separated by commas, got {self.noise_scales!r}") \
                    from None
            nav = nav.replace(noise_scales=scales)
        if self.beta is not None:
            if not self.beta >= 0:
                raise CLIError(f"--beta must be a number >= 0, got {self.beta}")
            nav = nav.replace(beta=self.beta)
        if self.identifiable_tasks:
            nav = nav.replace(identifiable_tasks=True)
        if self.world:
            if self.env.grid.region is not None:
                raise CLIError("--world trains on the world's training regions; give it or --region, not both")
            from geomagnav.experiments.recipe import world_config

            nav = world_config(nav)
        return nav

    def recipe(self) -> Recipe:
        """The recipe these options give (:class:`~geomagnav.experiments.recipe.Recipe`, validated there): the
        env of :meth:`nav`, the hyperparameters read from --config, DAgger's settings where --teacher is given."""
        from geomagnav.experiments.imitation_config import ImitationConfig
        from geomagnav.experiments.recipe import Recipe
        from geomagnav.inputs.kinds import InputOptions

        nav = self.nav()
        teacher = self.teacher
        if teacher.teacher is None and teacher.given():
            raise CLIError("the --teacher-*, --lead and --flatness options set DAgger's teacher, lead and fit; "
                           "give --teacher")
        if teacher.lead_steps is not None and teacher.lead is None:
            raise CLIError("--lead-steps sets the steps that --lead flies; give --lead")
        if teacher.flatness_along is not None and not teacher.flatness:
            raise CLIError("--flatness-along says what the --flatness penalty moves the inputs by; give --flatness")
        if teacher.flatness_tail is not None and not teacher.flatness:
            raise CLIError("--flatness-tail says which steps the --flatness penalty weighs; give --flatness")
        imitation = None if teacher.teacher is None else ImitationConfig(teacher=teacher.teacher, **teacher.given())
        stated = {k: v for k, v in (("residual_floor_nT", self.residual_floor), ("reach_km", self.reach))
                  if v is not None}
        return Recipe(algorithm=self.algo, timesteps=self.timesteps, seed=self.seed, inputs=self.inputs,
                      input_options=InputOptions(**stated), nav=nav,
                      config_file=str(Path(self.config)) if self.config else None, init=self.init,
                      imitation=imitation)


def training_nav(args: argparse.Namespace) -> NavConfig:
    """The env ``geomagnav train`` trains on, from its parsed arguments (:meth:`Options.nav`)."""
    return Options.from_args(args).nav()


def training_recipe(args: argparse.Namespace) -> Recipe:
    """The recipe ``geomagnav train`` trains, from its parsed arguments (:meth:`Options.recipe`)."""
    return Options.from_args(args).recipe()


def run(options: Options) -> None:
    """Train the options' recipe into the run folder (claimed first) and print the model card's summary."""
    from geomagnav.experiments.run_folder import claim_run_folder
    from geomagnav.experiments.train import describe, run_name
    from geomagnav.experiments.trainers import train_recipe

    recipe = options.recipe()
    out = Path(options.out or f"results/train/{run_name(recipe.algorithm, recipe.seed)}")
    with claim_run_folder(out, options.resume, options.overwrite):
        card = train_recipe(recipe, out, resume=options.resume,
                            on_round=lambda r, n, loss: print(f"round {r}/{n}: loss {loss:.4f}", flush=True))
    print("\n".join(describe(card)))
