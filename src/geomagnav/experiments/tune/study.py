"""`geomagnav tune`: a hyperparameter study (TPE sampler, median pruner) whose objective is the
held-out SR of each trial's trained model; the best trial exported as a config ``geomagnav train``
takes. See :mod:`geomagnav.experiments.tune` for how workers share a study."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from geomagnav.atomic import write_text_atomic

from .defaults import DEFAULT_STORAGE, EVAL_SEED, EVAL_TASKS, HEARTBEAT_S
from .samplers import SAMPLERS
from .spec import StudySpec
from .storage import mask_url, open_storage
from .trials import load_config, train_trial
from .workers import count_finished, make_spec, open_study, quiet_optuna, run_study, stderr_log

if TYPE_CHECKING:
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.agents.sb3_ppo import PPOConfig
    from geomagnav.envs import NavConfig

    Config = PPOLSTMConfig | PPOConfig


def tune(algo: str, trials: int, storage: str | None = None, study_name: str | None = None,
         timeout: float | None = None, timesteps: int | None = None, seed: int = 0, out: str | Path | None = None,
         config: str | Path | None = None, nav: NavConfig | None = None, eval_tasks: int = EVAL_TASKS,
         eval_seed: int = EVAL_SEED, heartbeat: int = HEARTBEAT_S, sampler_seed: int | None = None,
         log: Callable[[str], None] | None = stderr_log) -> dict[str, Any]:
    """Run (or join) a tuning study; when it is complete, export the best trial's config as
    ``OUT/best.yaml``. Returns a summary (the ``--json`` document)."""
    if algo not in SAMPLERS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(SAMPLERS)}")
    if trials < 1:
        raise ValueError(f"--trials must be positive, got {trials}")
    if timeout is not None and timeout <= 0:
        raise ValueError(f"--timeout must be positive, got {timeout}")
    quiet_optuna()
    name = study_name or f"tune-{algo}"
    base = load_config(algo, config)
    if algo == "ppo-lstm":
        base = base.replace(checkpoint_every=0)
    spec = make_spec("tune", algo, base, timesteps, seed, Path(out or f"results/tune/{name}"), nav, eval_tasks,
                     eval_seed)
    sampler = optuna.samplers.TPESampler(n_startup_trials=min(10, max(2, trials // 3)), multivariate=True,
                                         constant_liar=True, seed=sampler_seed)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=spec.timesteps // 3)
    study = open_study(open_storage(storage, heartbeat), name, spec, sampler, pruner)

    def objective(trial: optuna.Trial) -> float:
        overrides = SAMPLERS[algo](trial)
        trial.set_user_attr("config", overrides)
        try:
            return train_trial(trial, spec, base.replace(**overrides), seed, prune=True)
        except (ValueError, RuntimeError, FloatingPointError) as exc:  # a diverging or invalid sample
            trial.set_user_attr("error", str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__)
            raise optuna.TrialPruned(str(exc)) from exc

    if log is not None:
        log(f"study {name!r} in {mask_url(storage or DEFAULT_STORAGE)}: {trials} trials of {algo}, "
            f"{spec.timesteps} steps each, objective = SR on {eval_tasks} held-out tasks (seed {eval_seed}); "
            f"trial runs under {spec.out}")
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
