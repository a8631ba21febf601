"""`geomagnav train`: PPO-LSTM (our fast trainer) or PPO (Stable-Baselines3) on the batched core.

Run folder layout (``--out DIR``, default ``results/train/ALGO-seedS``):

| file | what |
|---|---|
| ``episodes.csv`` | one row per finished training episode: timestep, success, return, length |
| ``tb/`` | TensorBoard scalars (episode success/return/length, losses) |
| ``checkpoint.pt`` | the latest checkpoint (ppo-lstm; every ``checkpoint_every`` updates and on SIGINT/SIGTERM) |
| ``ALGO.safetensors`` + ``ALGO.json`` | the final model and its card |
| ``curves.png`` | success rate and reward, moving average over 100 episodes (paper Figure 6) |
"""

from __future__ import annotations

import csv
import dataclasses
import gzip
import io
import json
import time
from collections.abc import Callable, Sequence
from datetime import date
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from geomagnav.agents.card_schema import CARD_SCHEMA_VERSION
from geomagnav.agents.learned import CARD_FORMAT
from geomagnav.atomic import reporting_no_room, write_text_atomic
from geomagnav.envs import NavConfig, NavCore
from geomagnav.experiments.recipe import Recipe, input_option_flags
from geomagnav.inputs.env import InputEnv
from geomagnav.inputs.kinds import InputOptions, input_kind

if TYPE_CHECKING:  # torch loads only where a run trains
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig, PPOLSTMTrainer

EPISODE_COLUMNS = ("timestep", "env", "success", "return", "length")

#: ``on_progress(timesteps, sr)``: called after every update with the samples so far and the success
#: rate of the last 100 finished training episodes (None before the first one); it may raise to stop
#: training (``geomagnav tune`` raises ``optuna.TrialPruned`` there).
ProgressCallback = Callable[[int, float | None], None]


def run_name(algo: str, seed: int) -> str:
    return f"{algo}-seed{seed}"


class EpisodeLog:
    """Appends finished episodes to a CSV file (flushed each update) and to TensorBoard."""

    def __init__(self, out: Path, resume_at: int | None = None) -> None:
        """``resume_at``: continue the log of a run resumed at this timestep (later rows, written
        after its checkpoint, are dropped because the resumed run produces them again)."""
        from torch.utils.tensorboard import SummaryWriter

        self.path = out / "episodes.csv"
        kept: list[list[str]] = []
        if resume_at is not None and self.path.exists():
            with self.path.open() as fh:
                kept = [row for row in list(csv.reader(fh))[1:] if int(row[0]) <= resume_at]
        # the log as far as the checkpoint, replaced atomically (a kill here loses no row), then appended to
        text = io.StringIO()
        csv.writer(text).writerows([EPISODE_COLUMNS, *kept])
        write_text_atomic(self.path, text.getvalue())
        with reporting_no_room(self.path):
            self.fh = self.path.open("a", newline="")
        self.writer = csv.writer(self.fh)
        self.tb = SummaryWriter(str(out / "tb"))
        self.count = 0

    def episode(self, timestep: int, env: int, success: bool, ret: float, length: int) -> None:
        with reporting_no_room(self.path):
            self.writer.writerow((timestep, env, int(success), f"{ret:.5f}", length))
        self.count += 1
        self.tb.add_scalar("episode/success", float(success), timestep)
        self.tb.add_scalar("episode/return", ret, timestep)
        self.tb.add_scalar("episode/length", length, timestep)

    def flush(self) -> None:
        with reporting_no_room(self.path):
            self.fh.flush()
        self.tb.flush()

    def close(self) -> None:
        with reporting_no_room(self.path):
            self.fh.close()
        self.tb.close()


def read_episodes(path: Path) -> dict[str, np.ndarray]:
    """Columns of an ``episodes.csv`` (or of its gzipped copy shipped with a model, ``*.csv.gz``)."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {c: np.array([float(r[c]) for r in rows]) for c in EPISODE_COLUMNS}


def write_card(path: Path, card: dict[str, Any]) -> None:
    write_text_atomic(path, json.dumps(card, indent=1))


def run_options(recipe: Recipe, **extra: str) -> dict[str, str]:
    """The ``geomagnav train`` options that decide what a run of ``recipe`` trains, as ``{option: value}``
    strings (``extra``: the trainer's own, e.g. ``--init``). A resumed run must be given the same."""
    nav = recipe.nav
    return {"--seed": str(recipe.seed), "--inputs": recipe.inputs,
            "--noise": nav.noise.spec if nav.noise.is_noisy else "none",
            "--noise-scales": ",".join(f"{x:g}" for x in nav.noise_scales) or "none", "--beta": f"{nav.beta:g}",
            **extra}


#: The options of the env's disturbances (a resumed run's env records them, not its options).
DISTURBANCE_OPTIONS = {"external": "--external", "speed_m_s": "--speed", "bias_nT": "--bias"}

#: Config fields a resumed run may differ in: where its checkpoint goes and its budget (--timesteps).
RESUME_FREE = ("checkpoint_dir", "total_timesteps")
#: The version of the run record a checkpoint keeps (:func:`resume_record`). A run folder of another version
#: is not resumed: its record, config or env state may mean something else today.
RUN_RECORD_VERSION = 1


def resume_record(options: dict[str, str], nav: NavConfig, config: dict[str, Any], timesteps: int) -> dict[str, Any]:
    """What a checkpoint keeps of its run for :func:`check_resume` (JSON-like values only)."""
    return {"version": RUN_RECORD_VERSION, "options": dict(options), "env": nav.as_dict(), "config": dict(config),
            "timesteps": int(timesteps)}


def check_resume(out: Path, stored: dict[str, Any], given: dict[str, Any]) -> None:
    """Refuse to resume the run in ``out`` with options, env or config other than it was started with, or one
    that an older geomagnav wrote (a record of another :data:`RUN_RECORD_VERSION`, or none).

    ``stored`` / ``given``: :func:`resume_record` of the checkpoint (``{}`` where it keeps none) and of this
    command.
    """
    def differ(what: str, a: Any, b: Any) -> ValueError:
        return ValueError(f"--resume: the run in {out} was started with {what} {a}, not {b}; resume it with "
                          "the options it was started with (only --timesteps may grow)")

    if stored.get("version") != RUN_RECORD_VERSION:
        raise ValueError(f"--resume: the run in {out} was written by another version of geomagnav, whose runs "
                         "this one does not resume; start a new --out")
    stored = json.loads(json.dumps(stored))
    given = json.loads(json.dumps(given))
    for option, value in given["options"].items():
        if stored["options"].get(option) != value:
            raise differ(option, stored["options"].get(option), value)
    if stored["env"] != given["env"]:
        key = next(k for k in sorted({*stored["env"], *given["env"]}) if stored["env"].get(k) != given["env"].get(k))
        raise differ(DISTURBANCE_OPTIONS.get(key, f"the env setting {key} ="), stored["env"].get(key),
                     given["env"].get(key))
    theirs, ours = stored["config"], given["config"]
    key = next((k for k in ours if k not in RESUME_FREE and theirs.get(k) != ours[k]), None)
    if key is not None:
        raise differ(f"--config {key}:", theirs.get(key), ours[key])


def training_env(num_envs: int, nav: NavConfig, inputs: str, options: InputOptions | None = None) -> InputEnv:
    """The batched env a policy with these ``inputs`` (a kind of :mod:`geomagnav.inputs.kinds`, configured with
    ``options``) trains on: the core of ``nav`` (every region of it) behind the kind."""
    kind = input_kind(inputs, nav.sensor, options)  # refused before any grid is built
    return InputEnv(NavCore(num_envs, nav), kind)


def trained_card(recipe: Recipe, weights: Path, **measured: Any) -> dict[str, Any]:
    """The card of a model of ``recipe`` saved in ``weights`` (:mod:`geomagnav.agents.card_schema`); ``measured``:
    what the run measured, the card's ``trained`` record (steps trained, wall times, ...), to which the date
    and the recipe's command line are added. The recipe's ``timesteps`` are the budget the run trained to."""
    card = recipe.to_card()
    return {"format": CARD_FORMAT, "schema_version": CARD_SCHEMA_VERSION, "algorithm": card.pop("algorithm"),
            "weights": weights.name, **card,
            "trained": {**measured, "date": date.today().isoformat(), "command": recipe.command()}}


def train_ppo_lstm(out: Path, recipe: Recipe, resume: bool = False, progress: bool = True,
                   on_progress: ProgressCallback | None = None) -> Path:
    """Train the PPO run of ``recipe`` (ppo-lstm, no teacher) on the batched core behind its inputs; returns
    the model card's path.

    ``resume``: continue the run in ``out`` from its checkpoint, writing into ``out``; the options
    (:func:`run_options`), env and config must be the run's own (:func:`check_resume`), the recipe's
    ``timesteps`` (default: the run's) at least the steps done. ``on_progress``: see :data:`ProgressCallback`."""
    if recipe.algorithm != "ppo-lstm" or recipe.imitation is not None:
        raise ValueError(f"train_ppo_lstm trains PPO runs of ppo-lstm, not {recipe.command()!r}")
    cfg = dataclasses.replace(recipe.config, seed=recipe.seed, checkpoint_dir=str(out))
    nav, init = recipe.nav, recipe.init
    options = run_options(recipe, **{"--init": init or "none"}, **input_option_flags(recipe.input_options))
    total = _resumed_total(out, options, nav, cfg, recipe.timesteps) if resume \
        else int(recipe.timesteps or cfg.total_timesteps)
    out.mkdir(parents=True, exist_ok=True)
    env = training_env(cfg.num_envs, nav, recipe.inputs, recipe.input_options)
    trainer = _ppo_lstm_trainer(out, cfg, env, resume, init, recipe.inputs)
    trainer.run_info["resume"] = resume_record(options, nav, cfg.to_dict(), total)
    log = EpisodeLog(out, trainer.num_timesteps if resume else None)
    trainer.on_episode = lambda e: log.episode(e.timestep, e.env_index, e.success, e.episode_return,
                                               e.episode_length)
    bar = tqdm(total=total, initial=trainer.num_timesteps, unit="step", desc="ppo-lstm", disable=not progress)
    trainer.on_update = _update_report(trainer, log, bar, on_progress)
    started = time.time()
    try:
        trainer.train(total)
    finally:
        bar.close()
        log.close()
    trainer.save_checkpoint()  # a finished run can be extended with --resume and more --timesteps
    weights = out / "ppo-lstm.safetensors"
    trainer.save_model(weights)
    card = trained_card(dataclasses.replace(recipe, timesteps=total), weights, timesteps=trainer.num_timesteps,
                        train_wall_s=round(trainer.timings["rollout_s"] + trainer.timings["update_s"], 1),
                        session_wall_s=round(time.time() - started, 1))
    card_path = out / "ppo-lstm.json"
    write_card(card_path, card)
    plot_training_curves({"ppo-lstm": out / "episodes.csv"}, out / "curves.png")
    return card_path


def _resumed_total(out: Path, options: dict[str, str], nav: NavConfig, cfg: PPOLSTMConfig,
                   timesteps: int | None) -> int:
    """The timesteps a resumed run in ``out`` trains to (``timesteps``, default the run's own), its
    checkpoint checked to be of these options, env and config."""
    from geomagnav.agents.ppo_lstm.checkpoint import CHECKPOINT_NAME, read_checkpoint

    checkpoint = out / CHECKPOINT_NAME
    if not (checkpoint.exists() or checkpoint.is_symlink()):
        raise ValueError(f"--resume: no checkpoint in {out}")
    ck = read_checkpoint(checkpoint)
    stored = (ck.get("run_info") or {}).get("resume") or {}
    check_resume(out, stored, resume_record(options, nav, cfg.to_dict(), 0))
    total = int(timesteps or stored["timesteps"])
    if total < int(ck["num_timesteps"]):
        raise ValueError(f"--resume: --timesteps {total} is below the {ck['num_timesteps']} steps the run in "
                         f"{out} has trained")
    return total


def _ppo_lstm_trainer(out: Path, cfg: PPOLSTMConfig, env: InputEnv, resume: bool, init: str | None,
                      inputs: str) -> PPOLSTMTrainer:
    """The trainer of a run in ``out`` on ``env``: resumed from its checkpoint, or new with ``cfg``, its
    actor that of model ``init`` (taking ``inputs``) where given."""
    from geomagnav.agents.ppo_lstm import PPOLSTMTrainer
    from geomagnav.agents.ppo_lstm.checkpoint import CHECKPOINT_NAME

    if resume:
        # the checkpoint's config names the folder it was written in: this run's is --out
        return PPOLSTMTrainer.resume(out / CHECKPOINT_NAME, env, checkpoint_dir=str(out))
    trainer = PPOLSTMTrainer(env, cfg)
    if init is not None:
        trainer.load_actor(initial_agent(init, inputs))
    return trainer


def _update_report(trainer: PPOLSTMTrainer, log: EpisodeLog, bar: tqdm,
                   on_progress: ProgressCallback | None) -> Callable[[Any], None]:
    """The trainer's ``on_update``: the log flushed and its losses to TensorBoard, the progress bar, and
    ``on_progress`` with the success rate of the last 100 finished episodes."""
    def on_update(stats: Any) -> None:
        log.flush()
        for key in ("policy_loss", "value_loss", "approx_kl", "explained_variance", "std", "fps"):
            log.tb.add_scalar(f"train/{key}", getattr(stats, key), stats.timesteps)
        recent = trainer.episodes[-100:]
        sr = float(np.mean([e.success for e in recent])) if recent else None
        if sr is not None:
            bar.set_postfix(sr=f"{sr:.2f}", fps=f"{stats.fps:.0f}")
        bar.update(stats.timesteps - bar.n)
        if on_progress is not None:
            on_progress(stats.timesteps, sr)

    return on_update


def initial_agent(init: str, inputs: str) -> Any:
    """The PPO-LSTM agent of model ``init`` (card path or shipped name), checked to take ``inputs``: what a PPO
    run or a DAgger student starts from (``train --init``)."""
    from geomagnav.agents.loading import model_card_path, read_card
    from geomagnav.agents.ppo_lstm import PPOLSTMAgent

    path = model_card_path("ppo-lstm", init)
    card = read_card(path, "ppo-lstm")
    if "members" in card:
        raise ValueError(f"--init {init}: a noise-gated pair; start from one of its members")
    if card["inputs"] != inputs:
        raise ValueError(f"--init {init} takes --inputs {card['inputs']}, not {inputs}")
    try:
        return PPOLSTMAgent.load(path.with_name(str(card.get("weights", ""))))
    except Exception as exc:  # safetensors raises its own types on damaged files
        raise ValueError(f"--init {init}: its weights are missing or damaged: {exc}") from None


def plot_training_curves(runs: dict[str, Path], path: Path, window: int = 100) -> Path:
    """Paper Figure 6: success rate and episode reward, moving average over ``window`` episodes."""
    from geomagnav.experiments.figures import NAVIGATOR_COLORS, plt, save_figure

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    for name, csv_path in runs.items():
        cols = read_episodes(csv_path)
        if len(cols["success"]) < window:
            continue
        kernel = np.ones(window) / window
        episodes = np.arange(window, len(cols["success"]) + 1)
        for ax, key in zip(axes, ("success", "return"), strict=True):
            # "ppo-lstm (noisy member)" takes the colour of its navigator
            ax.plot(episodes, np.convolve(cols[key], kernel, mode="valid"), label=name,
                    color=NAVIGATOR_COLORS.get(name, NAVIGATOR_COLORS.get(name.split(" ")[0])))
    axes[0].set_ylabel(f"success rate (moving average, {window} episodes)")
    axes[1].set_ylabel(f"episode reward (moving average, {window} episodes)")
    for ax in axes:
        ax.set_xlabel("training episode")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend()
    return save_figure(fig, path)


def describe(path: Path) -> Sequence[str]:
    """What a trainer's card (schema :data:`~geomagnav.agents.card_schema.CARD_SCHEMA_VERSION`) says of its run."""
    card = json.loads(path.read_text())
    trained = card["trained"]
    return [f"model card {path}", f"  {card['algorithm']}, {trained['timesteps']} steps, seed "
            f"{card['recipe']['seed']}, {trained['train_wall_s']} s of training"]
