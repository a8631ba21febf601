"""A training recipe: everything that decides what ``geomagnav train`` trains, in one validated value.

The command line builds a :class:`Recipe` (``cli/train.py``), :func:`geomagnav.experiments.trainers.train_recipe`
runs it through the trainer it names (PPO-LSTM, SB3 PPO or DAgger), the model card stores it (:meth:`Recipe.to_card`:
what loading reads at the card's top, the rest under ``"recipe"``; :mod:`geomagnav.agents.card_schema`) and
``geomagnav reproduce`` trains it again from there (:meth:`Recipe.from_card`). :meth:`Recipe.command` is the
``geomagnav train`` command line that builds the same recipe, which a card's training record keeps for a person
to read.

Also here: the ``geomagnav train`` options that give an env (:func:`env_options`) and the env they give back
from a card's record of it (:func:`nav_from_record`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import date
from typing import Any

from geomagnav.agents.hyperparameters import PPOHyperparameters
from geomagnav.envs import NavConfig
from geomagnav.envs.config import stored_disturbances
from geomagnav.envs.noise import NoiseModel
from geomagnav.envs.sensor import get_sensor
from geomagnav.experiments.imitation_config import ImitationConfig
from geomagnav.field import GridSpec, Region
from geomagnav.field.region import PAPER_BOX
from geomagnav.inputs.kinds import InputOptions, input_kind

ALGORITHMS = ("ppo-lstm", "ppo")
"""The learned navigators a recipe trains: the recurrent PPO-LSTM and the memoryless SB3 PPO."""


@dataclass(frozen=True, kw_only=True)
class Recipe:
    """What a training run trains; ``Recipe()`` is the paper's: PPO-LSTM, Table 1, the paper's env.

    Validated once, here, in the terms of ``geomagnav train`` (ValueError, one line); what it names beyond
    itself is checked when it trains, before any work: a ``--init`` model, DAgger's teacher and lead."""

    algorithm: str = "ppo-lstm"
    """The learned navigator trained (``--algo``): ``ppo-lstm`` or the memoryless ``ppo``."""
    timesteps: int | None = None
    """The budget in samples (``--timesteps``; with a teacher, all DAgger rounds' samples, rounded up to whole
    rounds). None: the hyperparameters' ``total_timesteps`` (DAgger: 10 rounds); resumed, the run's own. A
    card's recipe holds the budget its run trained to."""
    seed: int = 0
    """The training seed (``--seed``): the policy's initial weights, the env's draws, the minibatches."""
    inputs: str | None = None
    """What the policy sees (``--inputs``): a registered input kind (:mod:`geomagnav.inputs.kinds`); None: the
    sensor's :attr:`~geomagnav.envs.sensor.Sensor.default_inputs` (the recipe then names it)."""
    input_options: InputOptions = field(default_factory=InputOptions)
    """How the inputs are computed (``--residual-floor``, ``--reach``); a ppo-lstm run's or a DAgger student's
    only."""
    nav: NavConfig = field(default_factory=NavConfig)
    """The env trained in: its noise and noise scales, reward weight, sensor, grid or world regions,
    disturbances (``--noise``, ``--noise-scales``, ``--beta``, ``--sensor``, ``--region``, ``--world``, ...)."""
    hyperparameters: PPOHyperparameters | None = None
    """The network and optimizer settings: a ``PPOLSTMConfig`` for ppo-lstm, a ``PPOConfig`` for ppo. None:
    read from ``config_file``, or without one the paper's Table 1. Its ``seed`` is the recipe's; where the run
    keeps its checkpoints is the run folder's."""
    config_file: str | None = None
    """The YAML the hyperparameters were read from (``--config``), as the command names it; training reads
    ``hyperparameters``, never the file again."""
    init: str | None = None
    """A ppo-lstm model (card path or shipped name) the run starts from (``--init``): PPO's actor, or DAgger's
    student with its observation statistics; None: a fresh policy."""
    imitation: ImitationConfig | None = None
    """DAgger from a teacher into the actor of ``algorithm`` instead of PPO (``--teacher``, ``--lead``, ...);
    None: PPO."""

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"--algo must be {' or '.join(ALGORITHMS)}, got {self.algorithm!r}")
        if self.timesteps is not None and (isinstance(self.timesteps, bool) or not isinstance(self.timesteps, int)
                                           or self.timesteps < 1):
            raise ValueError(f"--timesteps must be positive, got {self.timesteps}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"--seed must be a whole number, got {self.seed!r}")
        if self.inputs is None:
            object.__setattr__(self, "inputs", get_sensor(self.nav.sensor).default_inputs)
        input_kind(self.inputs, self.nav.sensor)  # refuses an unknown kind, or one that cannot read the sensor
        self._check_input_options()
        if self.init is not None and self.algorithm != "ppo-lstm":
            raise ValueError("--init starts a run of --algo ppo-lstm from a trained model; not "
                             f"--algo {self.algorithm}")
        object.__setattr__(self, "hyperparameters", self._hyperparameters().replace(seed=self.seed))

    def _check_input_options(self) -> None:
        stated = self.input_options.to_card()
        if stated and self.algorithm != "ppo-lstm" and self.imitation is None:
            flags = " and ".join(INPUT_OPTION_FLAGS[k] for k in stated)
            raise ValueError(f"{flags}: a setting of ppo-lstm runs and DAgger students; PPO of the memoryless ppo "
                             "computes the default inputs")
        floor, reach = self.input_options.residual_floor_nT, self.input_options.reach_km
        if not (isinstance(floor, int | float) and 0 < floor < math.inf):
            raise ValueError(f"--residual-floor must be a positive number of nT, got {floor}")
        if not (isinstance(reach, int | float) and reach > 0):
            raise ValueError(f"--reach must be a positive number of km, got {reach}")

    def _hyperparameters(self) -> PPOHyperparameters:
        """The hyperparameters given, checked to be of the algorithm's config; or read, or Table 1's."""
        cls = config_class(self.algorithm)
        if self.hyperparameters is None:
            return cls.from_yaml(self.config_file) if self.config_file is not None else cls()
        if type(self.hyperparameters) is not cls:
            raise ValueError(f"the hyperparameters of --algo {self.algorithm} are a {cls.__name__}, not a "
                             f"{type(self.hyperparameters).__name__}")
        return self.hyperparameters

    @property
    def config(self) -> PPOHyperparameters:
        """The hyperparameters (never None once the recipe exists)."""
        assert self.hyperparameters is not None
        return self.hyperparameters

    # ---------------------------------------------------------------------------- the model card
    def to_card(self) -> dict[str, Any]:
        """The model card's keys of this recipe: ``algorithm``, ``inputs``, ``input_options`` and ``env``, which
        loading reads, and the rest under ``"recipe"`` (:data:`geomagnav.agents.card_schema.RECIPE_KEYS`). JSON
        values only, every one structured: no command line to parse."""
        recipe = {"timesteps": self.timesteps, "seed": self.seed, "hyperparameters": self.config.to_dict(),
                  "config_file": self.config_file, "init": self.init,
                  "imitation": None if self.imitation is None else dataclasses.asdict(self.imitation)}
        return {"algorithm": self.algorithm, "inputs": self.inputs, "input_options": self.input_options.to_card(),
                "env": json.loads(json.dumps(self.nav.as_dict())), "recipe": recipe}

    @classmethod
    def from_card(cls, card: Mapping[str, Any]) -> Recipe:
        """The recipe of a current (migrated: :func:`geomagnav.agents.card_schema.migrate`) model card.

        ValueError (one line) for a card without one (a noise-gated pair, a card not written by a trainer), an
        incomplete one, or an env that ``geomagnav train`` does not build. Hyperparameters that the record lacks
        take their defaults: a key is added to a config with the default that keeps older records' meaning."""
        where = f"model {card.get('weights') or 'card'}"
        record = card.get("recipe")
        if not isinstance(record, Mapping):
            raise ValueError(f"{where} records no training recipe; cannot retrain it from its card")
        try:
            algorithm, imitation = card["algorithm"], record["imitation"]
            return cls(algorithm=algorithm, timesteps=record["timesteps"], seed=record["seed"],
                       inputs=card["inputs"], input_options=InputOptions.from_card(card["input_options"]),
                       nav=nav_from_record(card["env"], where),
                       hyperparameters=config_class(algorithm).from_dict(record["hyperparameters"]),
                       config_file=record["config_file"], init=record["init"],
                       imitation=None if imitation is None else ImitationConfig(**imitation))
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"the recipe of {where} is incomplete or damaged ({type(exc).__name__}: {exc})") \
                from None

    def command(self) -> str:
        """The ``geomagnav train`` command line of this recipe (a card's ``trained.command``)."""
        icfg = self.imitation
        return (f"geomagnav train --algo {self.algorithm}" + (f" --teacher {icfg.teacher}" if icfg else "")
                + (f" --timesteps {self.timesteps}" if self.timesteps is not None else "")
                + f" --seed {self.seed} --inputs {self.inputs}" + (teacher_options(icfg) if icfg else "")
                + (f" --init {self.init}" if self.init else "")
                + "".join(f" {k} {v}" for k, v in input_option_flags(self.input_options).items())
                + (f" --lead {icfg.lead} --lead-steps {icfg.lead_steps}" if icfg and icfg.lead else "")
                + (f" --flatness {icfg.flatness:g}" if icfg and icfg.flatness else "")
                + (f" --flatness-along {icfg.flatness_along}"
                   if icfg and icfg.flatness and icfg.flatness_along != ImitationConfig.flatness_along else "")
                + (f" --flatness-tail {icfg.flatness_tail:g}"
                   if icfg and icfg.flatness and icfg.flatness_tail != ImitationConfig.flatness_tail else "")
                + (f" --config {self.config_file}" if self.config_file else "") + env_options(self.nav))


def config_class(algorithm: str) -> type[PPOHyperparameters]:
    """The hyperparameters' class of ``algorithm`` (its PPO run's and its DAgger student's network alike)."""
    if algorithm == "ppo-lstm":
        from geomagnav.agents.ppo_lstm import PPOLSTMConfig

        return PPOLSTMConfig
    if algorithm == "ppo":
        from geomagnav.agents.sb3_ppo import PPOConfig

        return PPOConfig
    raise ValueError(f"--algo must be {' or '.join(ALGORITHMS)}, got {algorithm!r}")


# ---------------------------------------------------------------------------- the command line
def teacher_options(icfg: ImitationConfig) -> str:
    """The ``geomagnav train`` flags of the teacher's settings that differ from the defaults."""
    return "".join(f" --{k.replace('_', '-')} {v:g}" if isinstance(v, float) else f" --{k.replace('_', '-')} {v}"
                   for k, v in dataclasses.asdict(icfg).items()
                   if k.startswith("teacher_") and v != getattr(ImitationConfig, k))


#: The ``geomagnav train`` flag of each input option (:class:`~geomagnav.inputs.kinds.InputOptions`).
INPUT_OPTION_FLAGS = {"residual_floor_nT": "--residual-floor", "reach_km": "--reach"}


def input_option_flags(options: InputOptions) -> dict[str, str]:
    """``{flag: value}`` of each option that ``options`` state other than the default (empty for the
    defaults): the options as the run's options and its command record them."""
    return {INPUT_OPTION_FLAGS[k]: f"{v:g}" for k, v in options.to_card().items()}


def env_options(nav: NavConfig) -> str:
    """The ``geomagnav train`` options that build ``nav`` (empty for the default env)."""
    return (f" --noise {nav.noise.spec}" if nav.noise.is_noisy else "") \
        + (f" --noise-scales {','.join(f'{x:g}' for x in nav.noise_scales)}" if nav.noise_scales else "") \
        + (f" --beta {nav.beta:g}" if nav.beta != NavConfig.beta else "") \
        + (f" --sensor {nav.sensor}" if nav.sensor != NavConfig.sensor else "") + grid_options(nav.grid) \
        + (" --world" if nav.regions else "") + (" --identifiable-tasks" if nav.identifiable_tasks else "") \
        + disturbance_options(nav)


def disturbance_options(nav: NavConfig) -> str:
    """The --external, --speed and --bias options that give ``nav``'s disturbances (empty for none)."""
    bias = nav.bias_nT
    return (f" --external {nav.external}" if nav.external != NavConfig.external else "") \
        + (f" --speed {nav.speed_m_s:.12g}" if nav.speed_m_s != NavConfig.speed_m_s else "") \
        + ((f" --bias {bias[0]:.12g}" if len(set(bias)) == 1 else f" --bias {','.join(f'{b:.12g}' for b in bias)}")
           if any(bias) else "") \
        + (f" --heading-error {nav.heading_error_deg:.12g}" if nav.heading_error_deg else "")


def grid_options(spec: GridSpec) -> str:
    """The --region, --crs, --date and --field options that give ``spec`` (empty for the paper's grid)."""
    region, box = spec.region, (spec.region.lat_min, spec.region.lat_max, spec.region.lon_min, spec.region.lon_max)
    # .12g: the box back exactly as given (an auto region's 0.01° steps, or a user's digits).
    # --region=...: a southern or western box starts with '-', which argparse would take for an option.
    return (f" --region={','.join(f'{v:.12g}' for v in box)}" if box != PAPER_BOX else "") \
        + (f" --crs {region.crs}" if region.crs != Region(*box).crs else "") \
        + (f" --date {spec.when.isoformat()}" if spec.when != GridSpec.when else "") \
        + (f" --field {spec.field}" if spec.field != GridSpec.field else "")


def world_config(nav: NavConfig) -> NavConfig:
    """``nav`` on the world's training regions (``geomagnav train --world``): with a crustal field the boxes
    where the crust is strong as well (:func:`geomagnav.field.world.training_regions`)."""
    from geomagnav.field.models import has_crust
    from geomagnav.field.world import training_regions

    return nav.replace(regions=tuple(region for _, region in training_regions(has_crust(nav.grid.field))))


def nav_from_record(env: Mapping[str, Any], where: str = "the model") -> NavConfig:
    """The env of a record (a migrated card's ``env``: :meth:`NavConfig.as_dict`), rebuilt from the options
    ``geomagnav train`` takes; ValueError for one it does not build (``where`` names the model)."""
    noise, grid = env["noise"], env["grid"]
    nav = NavConfig().replace(noise=NoiseModel(noise["name"], tuple(noise["sigma_nT"])).spec, sensor=env["sensor"])
    # the region, CRS, date and field `geomagnav train --region --crs --date --field` takes
    nav = nav.replace(grid=GridSpec(region=Region(**grid["region"]), when=date.fromisoformat(grid["when"]),
                                    field=grid["field"]))
    if env["noise_scales"]:
        nav = nav.replace(noise_scales=tuple(env["noise_scales"]))
    nav = nav.replace(beta=env["beta"], identifiable_tasks=env.get("identifiable_tasks", False),
                      **stored_disturbances(env))
    if env.get("regions"):  # geomagnav train --world
        nav = world_config(nav)
    if json.loads(json.dumps(nav.as_dict())) != json.loads(json.dumps(dict(env))):  # as a card stores it: lists
        raise ValueError(f"the env of {where} is not one that `geomagnav train` builds; cannot retrain it from "
                         "its card")
    return nav
