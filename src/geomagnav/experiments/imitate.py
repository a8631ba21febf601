"""DAgger: a map-free PPO-LSTM actor taught by a privileged teacher.

``geomagnav train --algo ppo-lstm --teacher filter-oracle --noise 100 --inputs estimator-uncertainty``

The teacher (``filter-oracle``: the true gradient, position and heading) flies well under 100 nT
noise; the student is the PPO-LSTM actor on the navigator's own inputs only (its observations,
actions and field fit: :mod:`geomagnav.inputs.features`), so at evaluation it is as map-free as any
learned navigator here. Training is DAgger (Ross et al., 2011): round 0 records the teacher flying
``num_envs`` vehicles for ``steps`` steps; every later round the *student* flies (so it learns to
recover from its own mistakes) while the teacher, run alongside on the same measurements, says what
it would do; the student is fitted to all rounds' teacher actions by mean squared error on its
Gaussian mean, whole episodes as sequences (BPTT through the episode from a zero state).

What the student can learn is the teacher's action as far as it follows from the student's own
inputs: in effect the regional field structure that the teacher's gradient encodes, learned from
training flights — as the weights of any trained policy are. The teacher may also be map-free
(``--teacher fit``, strapdown: :mod:`geomagnav.agents.classical.fit`): then every one of its moves
follows from what the student sees. A teacher that dead-reckons its own moves is told the student's
(:meth:`~geomagnav.agents.base.Navigator.taken`); the privileged ones read the true position instead.

The pieces: the settings (:mod:`.imitation_config`), the flights and their labels
(:mod:`.imitation_flights`), the students and their fit (:mod:`.imitation_students`); here the rounds,
their checkpoints and the model card. Their names import from here too.

Checkpoints: after each round the student, its optimizer, the observation statistics and every
round's student weights (a few hundred kB) are written atomically; ``--resume`` re-collects the
earlier rounds' data from them (collection is deterministic and fast) and continues, giving the same
model as an uninterrupted run.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from geomagnav.agents.hyperparameters import PPOHyperparameters
from geomagnav.agents.ppo_lstm.checkpoint import read_checkpoint, restore_error, write_checkpoint
from geomagnav.agents.ppo_lstm.seeding import seed_everything
from geomagnav.envs import NavConfig
from geomagnav.experiments.flatness import rounding_scale
from geomagnav.experiments.imitation_config import ImitationConfig
from geomagnav.experiments.imitation_flights import TEACHERS, LabelledEpisode, Round, collect, episodes, lead_navigator
from geomagnav.experiments.imitation_students import STUDENTS, LSTMStudent, MLPStudent, Student
from geomagnav.experiments.recipe import Recipe, input_option_flags
from geomagnav.experiments.train import (
    EpisodeLog,
    check_resume,
    initial_agent,
    resume_record,
    run_options,
    trained_card,
    training_env,
    write_card,
)
from geomagnav.inputs.env import InputEnv
from geomagnav.inputs.kinds import input_kind

__all__ = ["CHECKPOINT", "CHECKPOINT_FORMAT", "CHECKPOINT_KEYS", "DEFAULT_ROUNDS", "STUDENTS", "TEACHERS",
           "ImitationConfig", "LSTMStudent", "LabelledEpisode", "MLPStudent", "Round", "Student", "collect",
           "episodes", "imitate", "lead_navigator"]

CHECKPOINT = "imitation.pt"
CHECKPOINT_FORMAT = "geomagnav.imitation.checkpoint/1"
#: Keys every imitation checkpoint holds (those written before it had a format included).
CHECKPOINT_KEYS = ("policy", "optimizer", "obs_rms", "rng", "torch_rng", "done", "history")
DEFAULT_ROUNDS = 10
"""Rounds (the teacher's first included) of a run given no ``timesteps``."""


@dataclass
class _Run:
    """One DAgger run: its recipe and, between rounds, how far it is (the rounds fitted, the student weights
    each later round flew with, the training wall time) and the data of all its rounds."""

    out: Path
    recipe: Recipe
    """The recipe, its ``timesteps`` the budget the run trains to."""
    cfg: PPOHyperparameters
    options: dict[str, str]
    rounds: int
    obs_dim: int
    student: Student
    rng: np.random.Generator
    done: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    wall: float = 0.0
    data: list[LabelledEpisode] = field(default_factory=list)

    @property
    def icfg(self) -> ImitationConfig:
        """The DAgger settings."""
        assert self.recipe.imitation is not None
        return self.recipe.imitation

    @property
    def round_samples(self) -> int:
        """The samples of one round: ``num_envs × steps``."""
        return self.icfg.num_envs * self.icfg.steps

    def round_seed(self, r: int) -> int:
        """The seed of round ``r``'s env."""
        return self.recipe.seed * 1000 + r


# Settings added after runs were first checkpointed, with what a checkpoint without them meant: a run set so
# records them by their absence, so that such a checkpoint resumes.
_LATER_SETTINGS: dict[str, object] = {"flatness_along": "scale", "flatness_tail": 1.0}


def _imitation_options(recipe: Recipe, icfg: ImitationConfig) -> dict[str, str]:
    """The options that decide what the run trains (:func:`~geomagnav.experiments.train.run_options`) with
    the teacher's flags and the imitation settings ``icfg``."""
    return run_options(recipe, **{"--algo": recipe.algorithm, "--teacher": icfg.teacher},
                       **({"--init": recipe.init} if recipe.init is not None else {}),
                       **input_option_flags(recipe.input_options),
                       **{f"--{k.replace('_', '-')}" if k.startswith("teacher_") else f"imitation {k}": str(v)
                          for k, v in dataclasses.asdict(icfg).items()
                          if k != "teacher" and not (k in _LATER_SETTINGS and v == _LATER_SETTINGS[k])})


def _resumed_checkpoint(out: Path, options: dict[str, str], nav: NavConfig,
                        cfg: PPOHyperparameters) -> tuple[dict[str, Any], int]:
    """The checkpoint of the run in ``out``, checked to be of these options, env and config
    (:func:`~geomagnav.experiments.train.check_resume`), and the timesteps it was started with."""
    ck_path = out / CHECKPOINT
    if not (ck_path.exists() or ck_path.is_symlink()):
        raise ValueError(f"--resume: no imitation checkpoint in {out}")
    ck = read_checkpoint(ck_path, fmt=None, keys=CHECKPOINT_KEYS)
    stored = ck.get("resume") or {}
    check_resume(out, stored, resume_record(options, nav, cfg.to_dict(), 0))
    return ck, int(stored["timesteps"])


def _restore(run: _Run, ck: dict[str, Any]) -> None:
    """Continue ``run`` from its checkpoint ``ck``: the student, its optimizer and statistics, both
    generators' states, and how far the run is."""
    if run.rounds < int(ck["done"]):
        raise ValueError(f"--resume: --timesteps {run.recipe.timesteps} makes {run.rounds} rounds, fewer than the "
                         f"{ck['done']} the run in {run.out} has done")
    try:
        run.student.module.load_state_dict(ck["policy"])
        run.student.optimizer.load_state_dict(ck["optimizer"])
        run.student.obs_rms.load_state_dict(ck["obs_rms"])
        run.rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        run.done, run.history, run.wall = int(ck["done"]), list(ck["history"]), float(ck.get("wall_s", 0.0))
    except (KeyError, TypeError, IndexError, AttributeError, RuntimeError, ValueError) as exc:
        raise restore_error(run.out / CHECKPOINT, exc) from None


def _recollect(run: _Run, r: int, flyer: Student, env: InputEnv) -> None:
    """Collect finished round ``r`` again exactly as it was collected: flown by the teacher (round 0) or by
    the student weights that flew it, loaded into ``flyer``."""
    flies = None
    if r > 0:
        flyer.module.load_state_dict(run.history[r - 1]["policy"])
        flyer.obs_rms.load_state_dict(run.history[r - 1]["obs_rms"])
        flies = flyer.pilot
    run.data += episodes(*collect(run.recipe.nav, run.recipe.inputs, run.icfg, run.round_seed(r), flies, env=env))


def _fly_and_fit(run: _Run, r: int, log: EpisodeLog, env: InputEnv) -> float:
    """Round ``r``: the teacher (round 0) or the student flies, the teacher labels, the student is fitted to
    all rounds' labels; returns the fit's mean loss."""
    student, icfg = run.student, run.icfg
    round_started = time.time()
    flies = None if r == 0 else student.pilot
    if r > 0:
        run.history.append({"policy": {k: v.clone() for k, v in student.module.state_dict().items()},
                            "obs_rms": student.obs_rms.state_dict()})
    # the log is the student's learning curve: the teacher's own round 0 is not in it
    flown = collect(run.recipe.nav, run.recipe.inputs, icfg, run.round_seed(r), flies, log if r > 0 else None,
                    r * run.round_samples, env)
    if r == 0 and not student.started_from_model:  # a model's weights are fitted to its own statistics
        student.obs_rms.update(flown.inputs.reshape(-1, run.obs_dim).astype(np.float64))
    new = episodes(*flown)
    run.data += new
    # every round costs the same: passes over as many episodes as it added, drawn from all rounds
    loss = student.fit(run.data, (icfg.epochs_first if r == 0 else icfg.epochs) * len(new), run.rng)
    log.flush()
    run.done = r + 1
    run.wall += time.time() - round_started
    return loss


def _write_run_checkpoint(run: _Run) -> None:
    """Write the checkpoint of ``run`` after a round (atomically): what :func:`_restore` continues from."""
    student, cfg = run.student, run.cfg
    write_checkpoint({"format": CHECKPOINT_FORMAT, "policy": student.module.state_dict(),
                      "optimizer": student.optimizer.state_dict(), "obs_rms": student.obs_rms.state_dict(),
                      "rng": run.rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "done": run.done,
                      "history": run.history, "wall_s": run.wall, "config": cfg.to_dict(),
                      "resume": resume_record(run.options, run.recipe.nav, cfg.to_dict(), run.recipe.timesteps or 0)},
                     run.out / CHECKPOINT)


def _card(run: _Run, weights: Path, session_s: float) -> dict[str, Any]:
    """The model card of the finished ``run`` whose student is saved in ``weights``."""
    return trained_card(run.recipe, weights, timesteps=run.rounds * run.round_samples, rounds=run.rounds,
                        train_wall_s=round(run.wall, 1), session_wall_s=round(session_s, 1))


def imitate(out: Path, recipe: Recipe, resume: bool = False,
            on_round: Callable[[int, int, float], None] | None = None) -> Path:
    """Teach the actor of the recipe's algorithm (``ppo-lstm`` or the memoryless ``ppo``) by DAgger from its
    teacher (``recipe.imitation``); writes ``ALGORITHM.safetensors`` and its card ``ALGORITHM.json`` into ``out``.

    The recipe's ``timesteps`` count the samples of all rounds (teacher's first included), rounded up to whole
    rounds; None: :data:`DEFAULT_ROUNDS` rounds (resumed: the run's own budget). ``on_round(round, rounds,
    loss)`` is called after each round's fit."""
    icfg = recipe.imitation
    if icfg is None:
        raise ValueError(f"imitate teaches a student by DAgger from a teacher; {recipe.command()!r} names none")
    if icfg.teacher not in TEACHERS:  # refused before any work, as a missing lead or another sensor's
        raise ValueError(f"unknown teacher {icfg.teacher!r}; choose from {', '.join(TEACHERS)}")
    if icfg.lead:
        lead_navigator(icfg.lead, recipe.nav)
    cfg, timesteps = recipe.config.replace(seed=recipe.seed), recipe.timesteps
    torch.set_num_threads(getattr(cfg, "num_threads", 1))
    seed_everything(recipe.seed)
    options = _imitation_options(recipe, icfg)
    ck: dict[str, Any] | None = None
    if resume:
        ck, stored_timesteps = _resumed_checkpoint(out, options, recipe.nav, cfg)
        timesteps = stored_timesteps if timesteps is None else timesteps
    rounds = DEFAULT_ROUNDS if timesteps is None else icfg.rounds(timesteps)
    out.mkdir(parents=True, exist_ok=True)
    obs_dim = input_kind(recipe.inputs).width
    make = STUDENTS[recipe.algorithm][0]
    # in this order: the student's initial weights are the seeded torch generator's first draws
    student = make(obs_dim, cfg, icfg)
    if recipe.init is not None:
        student.start_from(initial_agent(recipe.init, recipe.inputs))
    if icfg.flatness > 0 and icfg.flatness_along == "scale":
        student.rounding_scale = rounding_scale(input_kind(recipe.inputs, recipe.nav.sensor, recipe.input_options),
                                                recipe.nav.sensor)
    rng = np.random.default_rng(recipe.seed)
    run = _Run(out, dataclasses.replace(recipe, timesteps=timesteps or rounds * icfg.num_envs * icfg.steps), cfg,
               options, rounds, obs_dim, student, rng)
    if ck is not None:
        _restore(run, ck)
    log = EpisodeLog(out, run.done * run.round_samples if resume else None)
    started = time.time()
    flyer = make(obs_dim, cfg, icfg)
    # one env for all rounds, reset by each round's seed
    env = training_env(icfg.num_envs, recipe.nav, recipe.inputs, recipe.input_options)
    try:
        for r in range(rounds):
            if r < run.done:
                _recollect(run, r, flyer, env)
                continue
            loss = _fly_and_fit(run, r, log, env)
            _write_run_checkpoint(run)
            if on_round is not None:
                on_round(run.done, rounds, loss)
    finally:
        log.close()
    weights = out / f"{recipe.algorithm}.safetensors"
    run.student.save(weights)
    card_path = out / f"{recipe.algorithm}.json"
    write_card(card_path, _card(run, weights, time.time() - started))
    return card_path
