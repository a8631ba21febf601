"""`geomagnav tune` and `geomagnav sweep`: Optuna studies over the training of PPO and PPO-LSTM.

**Tune.** One trial = one training run with hyperparameters drawn by the algorithm's sampler
(:data:`SAMPLERS`, rl-baselines3-zoo style) on a fixed budget and training seed; its objective is the
success rate (SR) of the trained model on a fixed held-out set of random evaluation tasks, drawn and
run with a seed (:data:`EVAL_SEED`) that no training run uses. During training the success rate of
the last 100 training episodes is reported about :data:`REPORTS_PER_TRIAL` times, and Optuna's
``MedianPruner`` stops trials that fall below the median of earlier trials at the same step. The best
finished trial is exported as a YAML config that ``geomagnav train --algo A --config`` accepts.

**Sweep.** One trial = one training seed of a fixed config (a ``GridSampler`` over the seeds); the
report is the mean and Student-t 95 % confidence interval of SR and SPL over the seeds.

**Storage and workers.** Every study lives in an Optuna RDB storage: an SQLite file by default
(:data:`DEFAULT_STORAGE`), or any SQLAlchemy URL (``postgresql://user@host/db``) that many workers on
many machines share: each worker runs the same command with the same ``--storage`` and ``--study``.
Workers record a heartbeat; a trial whose worker died (no heartbeat for ``2 * heartbeat`` seconds)
is marked FAIL and re-queued with the same parameters (``RetryHeartbeatStaleTrialCallback``), so a
killed worker loses at most its running trial. A study of N trials is done when N trials are COMPLETE
or PRUNED in total, however many workers ran them: a worker starts a trial only while finished +
running trials are fewer than N, and waits (instead of leaving) while others' trials still run, so
that it can take over one whose worker died.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import optuna
from optuna.study import MaxTrialsCallback
from optuna.trial import FrozenTrial, TrialState

from geomagnav.atomic import write_text_atomic
from geomagnav.experiments.stats import t_interval
from geomagnav.experiments.tune_defaults import DEFAULT_STORAGE, EVAL_SEED, EVAL_TASKS, HEARTBEAT_S

if TYPE_CHECKING:  # torch, SB3 and the field load only where a trial trains (workers start fast)
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.agents.sb3_ppo import PPOConfig
    from geomagnav.envs import NavConfig

    Config = PPOLSTMConfig | PPOConfig

REPORTS_PER_TRIAL = 10
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)
ALGOS = ("ppo", "ppo-lstm")

#: Named MLP widths of the actor and critic heads (rl-baselines3-zoo's names).
NET_ARCH: dict[str, list[int]] = {"tiny": [32, 32], "small": [64, 64], "medium": [128, 128]}


# ---------------------------------------------------------------------------------------- samplers
def _sample_ppo_common(trial: optuna.Trial) -> dict[str, Any]:
    """The part of the search space that PPO and PPO-LSTM share (SB3 / Table 1 names):

    ========================= ====================================== =================
    key                       range                                  Table 1
    ========================= ====================================== =================
    ``learning_rate``         log-uniform [1e-5, 3e-3], constant      1.0881e-4
    ``ent_coef``              log-uniform [1e-8, 1e-2]                3.65e-6
    ``gamma``                 {0.98, 0.99, 0.995, 0.999}              0.995
    ``gae_lambda``            {0.9, 0.95, 0.98, 0.99}                 0.95
    ``clip_range``            {0.1, 0.2, 0.3}                         0.2
    ``n_epochs``              {5, 10, 20}                             20
    ``n_steps``               {1024, 2048, 4096} samples per update   2048
    ``batch_size``            {256, 512, 1024}, at most ``n_steps``   512
    ``vf_coef``               uniform [0.2, 1.0]                      0.462
    ``max_grad_norm``         {0.5, 0.8, 1.0, 2.0}                    0.8
    ``log_std_init``          uniform [-3, -0.5]                      -2
    ``net_arch`` (pi = vf)    tiny [32, 32], small [64, 64], medium   small
                              [128, 128]
    ``activation``            {relu, tanh}                            relu
    ========================= ====================================== =================
    """
    n_steps = trial.suggest_categorical("n_steps", [1024, 2048, 4096])
    arch = NET_ARCH[trial.suggest_categorical("net_arch", list(NET_ARCH))]
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99, 0.995, 0.999]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98, 0.99]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
        "n_steps": n_steps,
        "batch_size": min(trial.suggest_categorical("batch_size", [256, 512, 1024]), n_steps),
        "vf_coef": trial.suggest_float("vf_coef", 0.2, 1.0),
        "max_grad_norm": trial.suggest_categorical("max_grad_norm", [0.5, 0.8, 1.0, 2.0]),
        "log_std_init": trial.suggest_float("log_std_init", -3.0, -0.5),
        "net_arch_pi": list(arch),
        "net_arch_vf": list(arch),
        "activation": trial.suggest_categorical("activation", ["relu", "tanh"]),
    }


def sample_ppo_lstm_params(trial: optuna.Trial) -> dict[str, Any]:
    """PPO-LSTM search space: the shared PPO space (:func:`_sample_ppo_common`: learning rate, entropy
    coefficient, gamma, GAE lambda, clip, epochs, samples per update, minibatch, value coefficient,
    gradient clip, log-std init, MLP widths, activation) plus

    ========================= ====================================== =================
    ``lstm_hidden_size``      {32, 64, 128} units                     64
    ``bptt_len``              {32, 64, 128} steps                     64
    ========================= ====================================== =================

    ``num_envs`` stays 32 (every ``n_steps`` choice is a multiple of it). Returns overrides of
    :class:`~geomagnav.agents.ppo_lstm.PPOLSTMConfig` fields.
    """
    params = _sample_ppo_common(trial)
    params["lstm_hidden_size"] = trial.suggest_categorical("lstm_hidden_size", [32, 64, 128])
    params["bptt_len"] = trial.suggest_categorical("bptt_len", [32, 64, 128])
    return params


def sample_ppo_params(trial: optuna.Trial) -> dict[str, Any]:
    """SB3 PPO search space: the shared PPO space (:func:`_sample_ppo_common`) with 8 envs. Returns
    overrides of :class:`~geomagnav.agents.sb3_ppo.PPOConfig` fields."""
    return _sample_ppo_common(trial)


#: Search-space function of each algorithm: ``trial -> {config field: value}``.
SAMPLERS: dict[str, Callable[[optuna.Trial], dict[str, Any]]] = {
    "ppo-lstm": sample_ppo_lstm_params,
    "ppo": sample_ppo_params,
}


# ---------------------------------------------------------------------------------------- training
def load_config(algo: str, path: str | Path | None) -> Config:
    """The algorithm's config from a sectioned YAML file, or its Table 1 defaults."""
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.agents.sb3_ppo import PPOConfig

    cls = PPOLSTMConfig if algo == "ppo-lstm" else PPOConfig
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}")
    if path is None:
        return cls()
    if not Path(path).is_file():
        raise ValueError(f"config file {path} not found")
    return cls.from_yaml(path)


@dataclass
class Evaluation:
    """The fixed held-out tasks of a study and the env settings they run with."""

    nav: NavConfig
    tasks: int = EVAL_TASKS
    seed: int = EVAL_SEED
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def run(self, algo: str, card: Path) -> dict[str, float]:
        from geomagnav.agents.registry import make_navigator
        from geomagnav.envs.tasks import random_tasks
        from geomagnav.experiments.evaluate import run_tasks
        from geomagnav.field import FieldGrid

        if "tasks" not in self._cache:
            grid = FieldGrid.load(self.nav.grid)
            lo, hi = self.nav.task_km
            self._cache.update(grid=grid, tasks=random_tasks(grid, self.tasks, seed=self.seed, min_km=lo, max_km=hi))
        run = run_tasks(make_navigator(algo, card), self._cache["tasks"], self.nav, self._cache["grid"],
                        seed=self.seed, progress=False)
        m = run.metrics()
        return {"sr": m["sr"], "spl": m["spl"]}


def train_config(algo: str, config: Config, out: Path, seed: int, nav: NavConfig,
                 on_progress: Callable[[int, float | None], None] | None = None) -> Path:
    """Write ``config`` to ``out/config.yaml`` and train from it (``geomagnav train --config``); returns
    the model card."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "config.yaml"
    config.to_yaml(path)
    if algo == "ppo-lstm":
        from geomagnav.experiments.train import train_ppo_lstm

        return train_ppo_lstm(out, path, config.total_timesteps, seed, nav=nav, progress=False,
                              on_progress=on_progress)
    from geomagnav.experiments.train_ppo import train_ppo

    return train_ppo(out, config.total_timesteps, seed, False, nav, progress=False, config_path=path,
                     on_progress=on_progress)


def _train_trial(trial: optuna.Trial, spec: StudySpec, config: Config, seed: int, prune: bool) -> float:
    interval = max(1, spec.timesteps // REPORTS_PER_TRIAL)
    next_report = [interval]

    def on_progress(timesteps: int, sr: float | None) -> None:
        if timesteps < next_report[0]:
            return
        next_report[0] = (timesteps // interval + 1) * interval
        trial.report(0.0 if sr is None else sr, timesteps)
        if prune and trial.should_prune():
            raise optuna.TrialPruned(f"training SR {sr} at {timesteps} steps is below the median")

    started = time.time()
    config = config.replace(total_timesteps=spec.timesteps, seed=seed)
    card = train_config(spec.algo, config, spec.out / f"trial-{trial.number:04d}", seed, spec.evaluation.nav,
                        on_progress)
    result = spec.evaluation.run(spec.algo, card)
    for key, value in {**result, "card": str(card), "seed": seed, "wall_s": round(time.time() - started, 1)}.items():
        trial.set_user_attr(key, value)
    return result["sr"]


# ---------------------------------------------------------------------------------------- storage
def open_storage(url: str | None = None, heartbeat: int = HEARTBEAT_S) -> optuna.storages.RDBStorage:
    """An RDB storage with heartbeats: a trial silent for ``2 * heartbeat`` s is failed and re-queued."""
    url = url or DEFAULT_STORAGE
    if url.startswith(("postgresql://", "postgres://")):  # the driver we install: psycopg 3
        url = "postgresql+psycopg://" + url.split("://", 1)[1]
    if heartbeat < 1:
        raise ValueError(f"--heartbeat must be a positive number of seconds, got {heartbeat}")
    engine: dict[str, Any] = {}
    if url.startswith("sqlite:///"):
        db = url[len("sqlite:///"):]
        if db and db != ":memory:":
            Path(db).parent.mkdir(parents=True, exist_ok=True)
        engine = {"connect_args": {"timeout": 60}}  # workers wait for each other's writes
    for attempt in range(3):  # workers starting together may race to create the tables
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            try:
                return optuna.storages.RDBStorage(
                    url, engine_kwargs=engine, heartbeat_interval=int(heartbeat),
                    heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3))
            except Exception as exc:  # SQLAlchemy's errors: bad URL, missing driver, server down
                error = exc
                if isinstance(exc, ImportError) or "Could not parse" in str(exc):
                    break
                time.sleep(0.5 + attempt)
    message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    raise ValueError(f"cannot open storage {url!r}: {message}") from None


class SurplusTrial(Exception):
    """A trial that other workers' trials made unnecessary (the study already has N)."""


@dataclass
class StudySpec:
    """What every worker of a study must agree on (stored in the study's user attributes)."""

    kind: str  # "tune" or "sweep"
    algo: str
    timesteps: int
    seed: int
    evaluation: Evaluation
    out: Path
    config_text: str
    seeds: list[int] = field(default_factory=list)  # a sweep's training seeds

    def attrs(self) -> dict[str, Any]:
        return {"kind": self.kind, "algo": self.algo, "timesteps": self.timesteps, "seed": self.seed,
                **({"seeds": self.seeds} if self.seeds else {}),
                "eval_tasks": self.evaluation.tasks, "eval_seed": self.evaluation.seed,
                "env": self.evaluation.nav.as_dict(), "config": self.config_text}


SETTINGS_WAIT_S = 30.0
"""How long a joining worker waits for the creating worker to finish writing the study's settings."""


def open_study(storage: optuna.storages.BaseStorage, name: str, spec: StudySpec,
               sampler: optuna.samplers.BaseSampler, pruner: optuna.pruners.BasePruner) -> optuna.Study:
    """Create the study or join it (``load_if_exists``); a study made with other settings is an error."""
    study = optuna.create_study(storage=storage, study_name=name, direction="maximize", sampler=sampler,
                                pruner=pruner, load_if_exists=True)
    ours = json.loads(json.dumps(spec.attrs()))
    theirs = study.user_attrs
    # A worker that created the study a moment ago may still be writing its settings, one key at a
    # time: wait for them rather than read a half-written study as a different one.
    deadline = time.monotonic() + SETTINGS_WAIT_S
    while theirs and any(k not in theirs for k in ours) and time.monotonic() < deadline:
        time.sleep(0.2)
        theirs = study.user_attrs
    if not theirs:
        for key, value in ours.items():
            study.set_user_attr(key, value)
        return study
    differ = [k for k in ours if theirs.get(k) != ours[k]]
    if differ:
        k = differ[0]
        raise ValueError(f"study {name!r} was made with {k}={_short(theirs.get(k))}, not {_short(ours[k])}; "
                         f"give another --study or the same settings")
    return study


def _short(v: Any) -> str:
    text = json.dumps(v)
    return text if len(text) < 60 else text[:57] + "..."


def _fail_stale(study: optuna.Study) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


def _start_key(t: FrozenTrial) -> tuple[datetime, int]:
    return (t.datetime_start or datetime.max, t.number)


def count_finished(trials: Sequence[FrozenTrial]) -> int:
    return sum(t.state in FINISHED for t in trials)


def run_study(study: optuna.Study, objective: Callable[[optuna.Trial], float], n_trials: int,
              timeout: float | None = None, poll_s: float | None = None,
              log: Callable[[str], None] | None = None) -> bool:
    """Work on ``study`` until it holds ``n_trials`` COMPLETE or PRUNED trials (True) or ``timeout``
    seconds have passed (False). Safe to run in any number of processes on the same storage."""
    if n_trials < 1:
        raise ValueError(f"--trials must be positive, got {n_trials}")
    heartbeat = study._storage.get_heartbeat_interval() if hasattr(study._storage, "get_heartbeat_interval") else None
    poll = poll_s if poll_s is not None else float(heartbeat or 5)
    deadline = None if timeout is None else time.monotonic() + timeout
    stop = MaxTrialsCallback(n_trials, states=FINISHED)

    def guarded(trial: optuna.Trial) -> float:
        # Two workers may ask for a trial at the same moment when one is missing: the later one
        # (by start time, then number) gives way.
        trials = study.get_trials(deepcopy=False)
        me = next(t for t in trials if t.number == trial.number)
        ahead = sum(t.state == TrialState.RUNNING and t.number != trial.number and _start_key(t) < _start_key(me)
                    for t in trials)
        if count_finished(trials) + ahead >= n_trials:
            trial.set_user_attr("surplus", True)
            raise SurplusTrial(f"trial {trial.number} not needed: the study has its {n_trials} trials")
        return objective(trial)

    def report(_: optuna.Study, t: FrozenTrial) -> None:
        if log is not None and not t.user_attrs.get("surplus"):
            detail = ", ".join(f"{k} {v:.3f}" for k, v in ((k, t.user_attrs.get(k)) for k in ("sr", "spl"))
                               if v is not None)
            log(f"trial {t.number} {t.state.name.lower()}" + (f": {detail}" if detail else "")
                + (f" ({t.user_attrs['wall_s']} s)" if "wall_s" in t.user_attrs else ""))

    waiting_said = False
    while True:
        _fail_stale(study)
        trials = study.get_trials(deepcopy=False)
        finished = count_finished(trials)
        running = sum(t.state == TrialState.RUNNING for t in trials)
        if finished >= n_trials:
            return True
        left = None if deadline is None else deadline - time.monotonic()
        if left is not None and left <= 0:
            return False
        if finished + running >= n_trials:
            if log is not None and not waiting_said:
                log(f"{finished} of {n_trials} trials finished; waiting for the {running} running elsewhere")
                waiting_said = True
            time.sleep(poll if left is None else max(0.0, min(poll, left)))
            continue
        waiting_said = False
        study.optimize(guarded, n_trials=1, catch=(SurplusTrial,), callbacks=[stop, report], gc_after_trial=True)


# ---------------------------------------------------------------------------------------- tune
def _quiet_optuna() -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _spec(kind: str, algo: str, config: Config, timesteps: int | None, seed: int, out: Path,
          nav: NavConfig | None, eval_tasks: int, eval_seed: int, seeds: Sequence[int] = ()) -> StudySpec:
    if timesteps is not None and timesteps < 1:
        raise ValueError(f"--timesteps must be positive, got {timesteps}")
    if eval_tasks < 1:
        raise ValueError(f"--eval-tasks must be positive, got {eval_tasks}")
    if eval_seed == seed or eval_seed in seeds:
        raise ValueError(f"the evaluation seed {eval_seed} must differ from the training seeds")
    from geomagnav.envs import NavConfig

    steps = int(timesteps or config.total_timesteps)
    return StudySpec(kind, algo, steps, seed, Evaluation(nav or NavConfig(), eval_tasks, eval_seed), out,
                     config.to_yaml(), list(seeds))


def tune(algo: str, trials: int, storage: str | None = None, study_name: str | None = None,
         timeout: float | None = None, timesteps: int | None = None, seed: int = 0, out: str | Path | None = None,
         config: str | Path | None = None, nav: NavConfig | None = None, eval_tasks: int = EVAL_TASKS,
         eval_seed: int = EVAL_SEED, heartbeat: int = HEARTBEAT_S, sampler_seed: int | None = None,
         log: Callable[[str], None] | None = _stderr) -> dict[str, Any]:
    """Run (or join) a tuning study; when it is complete, export the best trial's config as
    ``OUT/best.yaml``. Returns a summary (the ``--json`` document)."""
    if algo not in SAMPLERS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(SAMPLERS)}")
    if trials < 1:
        raise ValueError(f"--trials must be positive, got {trials}")
    if timeout is not None and timeout <= 0:
        raise ValueError(f"--timeout must be positive, got {timeout}")
    _quiet_optuna()
    name = study_name or f"tune-{algo}"
    base = load_config(algo, config)
    if algo == "ppo-lstm":
        base = base.replace(checkpoint_every=0)
    spec = _spec("tune", algo, base, timesteps, seed, Path(out or f"results/tune/{name}"), nav, eval_tasks, eval_seed)
    sampler = optuna.samplers.TPESampler(n_startup_trials=min(10, max(2, trials // 3)), multivariate=True,
                                         constant_liar=True, seed=sampler_seed)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=spec.timesteps // 3)
    study = open_study(open_storage(storage, heartbeat), name, spec, sampler, pruner)

    def objective(trial: optuna.Trial) -> float:
        overrides = SAMPLERS[algo](trial)
        trial.set_user_attr("config", overrides)
        try:
            return _train_trial(trial, spec, base.replace(**overrides), seed, prune=True)
        except (ValueError, RuntimeError, FloatingPointError) as exc:  # a diverging or invalid sample
            trial.set_user_attr("error", str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__)
            raise optuna.TrialPruned(str(exc)) from exc

    if log is not None:
        log(f"study {name!r}: {trials} trials of {algo}, {spec.timesteps} steps each, objective = SR on "
            f"{eval_tasks} held-out tasks (seed {eval_seed}); trial runs under {spec.out}")
    done = run_study(study, objective, trials, timeout, log=log)
    summary = study_summary(study, trials, done)
    best = best_trial(study)
    if best is not None:
        path = export_best(study, best, algo, load_config(algo, config), spec, spec.out / "best.yaml")
        summary["best_config"] = str(path)
    return summary


def best_trial(study: optuna.Study) -> FrozenTrial | None:
    """The COMPLETE trial of the highest SR, ties broken by SPL, then by the lower number."""
    complete = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if t.value is not None]
    if not complete:
        return None
    return max(complete, key=lambda t: (t.value, t.user_attrs.get("spl", 0.0), -t.number))


def export_best(study: optuna.Study, best: FrozenTrial, algo: str, base: Config, spec: StudySpec,
                path: Path) -> Path:
    """The best trial's config as a YAML file for ``geomagnav train --algo ALGO --config PATH``."""
    config = base.replace(**best.user_attrs["config"], total_timesteps=spec.timesteps, seed=spec.seed)
    finished = count_finished(study.get_trials(deepcopy=False))
    header = (f"# {algo} hyperparameters tuned by `geomagnav tune` (Optuna study {study.study_name!r}): best of "
              f"{finished} finished trials,\n# trial {best.number}: held-out SR {best.value:.3f}, SPL "
              f"{best.user_attrs.get('spl', float('nan')):.3f} on {spec.evaluation.tasks} random tasks (seed "
              f"{spec.evaluation.seed}) after {spec.timesteps} training steps (seed {spec.seed}).\n"
              f"# Train it: geomagnav train --algo {algo} --config {path}\n")
    write_text_atomic(path, header + config.to_yaml())
    return path


def study_summary(study: optuna.Study, n_trials: int, done: bool) -> dict[str, Any]:
    trials = study.get_trials(deepcopy=False)
    best = best_trial(study)
    return {
        "study": study.study_name, "n_trials": n_trials, "done": done, "finished": count_finished(trials),
        **study.user_attrs,
        "best": None if best is None else {"number": best.number, "sr": best.value, "params": best.params,
                                           "user_attrs": best.user_attrs},
        "trials": [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
                    "sr": t.user_attrs.get("sr"), "spl": t.user_attrs.get("spl"),
                    "retry_of": t.system_attrs.get("failed_trial"), "surplus": bool(t.user_attrs.get("surplus"))}
                   for t in trials],
    }


def describe_tune(summary: dict[str, Any]) -> list[str]:
    lines = [f"study {summary['study']!r}: {summary['finished']} of {summary['n_trials']} trials finished"
             + ("" if summary["done"] else " (stopped by --timeout)")]
    best = summary["best"]
    if best is not None:
        lines.append(f"best trial {best['number']}: held-out SR {best['sr']:.3f}, SPL {best['user_attrs']['spl']:.3f}")
    if "best_config" in summary:
        lines.append(f"wrote {summary['best_config']}")
    return lines


# ---------------------------------------------------------------------------------------- sweep
def mean_ci(values: Sequence[float]) -> dict[str, Any]:
    """Mean, sample standard deviation and the Student-t 95 % interval of the mean
    (``mean ± t_{0.975, n-1} · s / sqrt(n)``, :func:`~geomagnav.experiments.stats.t_interval`;
    no interval for fewer than 2 values)."""
    iv = t_interval(values)
    if iv.n < 2:
        return {"n": iv.n, "mean": iv.value, "std": None, "half_width": None, "ci": None, "level": 0.95}
    std = float(np.std(np.asarray(values, dtype=float), ddof=1))
    return {"n": iv.n, "mean": iv.value, "std": std, "half_width": iv.half_width, "ci": [iv.low, iv.high],
            "level": 0.95}


def sweep(algo: str, seeds: int, config: str | Path | None = None, timesteps: int | None = None,
          storage: str | None = None, study_name: str | None = None, first_seed: int = 0,
          out: str | Path | None = None, nav: NavConfig | None = None, eval_tasks: int = EVAL_TASKS,
          eval_seed: int = EVAL_SEED, heartbeat: int = HEARTBEAT_S, timeout: float | None = None,
          log: Callable[[str], None] | None = _stderr) -> dict[str, Any]:
    """Train ``config`` with seeds ``first_seed .. first_seed + seeds - 1`` (one trial each, shared by
    any number of workers) and report mean and 95 % CI of the held-out SR and SPL."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}")
    if seeds < 1:
        raise ValueError(f"--seeds must be positive, got {seeds}")
    _quiet_optuna()
    seed_list = list(range(first_seed, first_seed + seeds))
    name = study_name or f"sweep-{algo}"
    base = load_config(algo, config)
    spec = _spec("sweep", algo, base, timesteps, first_seed, Path(out or f"results/sweep/{name}"), nav, eval_tasks,
                 eval_seed, seed_list)
    sampler = optuna.samplers.GridSampler({"seed": seed_list})
    study = open_study(open_storage(storage, heartbeat), name, spec, sampler, optuna.pruners.NopPruner())

    def objective(trial: optuna.Trial) -> float:
        seed = int(trial.suggest_categorical("seed", seed_list))
        return _train_trial(trial, spec, base, seed, prune=False)

    if log is not None:
        log(f"study {name!r}: {algo} with seeds {seed_list[0]}..{seed_list[-1]}, {spec.timesteps} steps each, "
            f"evaluated on {eval_tasks} held-out tasks (seed {eval_seed})")
    done = run_study(study, objective, seeds, timeout, log=log)
    runs: dict[int, dict[str, Any]] = {}
    for t in sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number):
        runs.setdefault(int(t.params["seed"]), {"seed": int(t.params["seed"]), "trial": t.number,
                                                **{k: t.user_attrs[k] for k in ("sr", "spl", "card")}})
    result: dict[str, Any] = {"study": name, "algo": algo, "done": done, "timesteps": spec.timesteps,
                              "seeds": seed_list, "eval_tasks": eval_tasks, "eval_seed": eval_seed,
                              "config": str(config) if config else None, "runs": sorted(runs.values(),
                                                                                         key=lambda r: r["seed"])}
    for key in ("sr", "spl"):
        values = [r[key] for r in result["runs"]]
        result[key] = mean_ci(values) if values else None
    return result


def describe_sweep(result: dict[str, Any]) -> list[str]:
    lines = [f"sweep {result['study']!r}: {len(result['runs'])} of {len(result['seeds'])} seeds finished, "
             f"{result['timesteps']} steps each, {result['eval_tasks']} held-out tasks"]
    for run in result["runs"]:
        lines.append(f"  seed {run['seed']}: SR {100 * run['sr']:.1f} %  SPL {100 * run['spl']:.1f} %")
    for key in ("sr", "spl"):
        s = result[key]
        if s is None:
            continue
        ci = "" if s["ci"] is None else f" ± {100 * s['half_width']:.1f} (95 % CI {100 * s['ci'][0]:.1f}.." \
                                        f"{100 * s['ci'][1]:.1f}, Student t, n = {s['n']})"
        lines.append(f"{key.upper()} {100 * s['mean']:.1f} %{ci}")
    return lines
