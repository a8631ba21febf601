"""`geomagnav sweep`: one config trained with K seeds (a grid over the seeds, shared by any number of
workers); the mean and Student-t 95 % interval of the held-out SR and SPL."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import optuna
from optuna.trial import TrialState

from geomagnav.experiments.stats import t_interval

from .defaults import ALGOS, DEFAULT_STORAGE, EVAL_SEED, EVAL_TASKS, HEARTBEAT_S
from .storage import mask_url, open_storage
from .trials import load_config, train_trial
from .workers import make_spec, open_study, quiet_optuna, run_study, stderr_log

if TYPE_CHECKING:
    from geomagnav.envs import NavConfig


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
          log: Callable[[str], None] | None = stderr_log) -> dict[str, Any]:
    """Train ``config`` with seeds ``first_seed .. first_seed + seeds - 1`` (one trial each, shared by
    any number of workers) and report mean and 95 % CI of the held-out SR and SPL."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}")
    if seeds < 1:
        raise ValueError(f"--seeds must be positive, got {seeds}")
    quiet_optuna()
    seed_list = list(range(first_seed, first_seed + seeds))
    name = study_name or f"sweep-{algo}"
    base = load_config(algo, config)
    spec = make_spec("sweep", algo, base, timesteps, first_seed, Path(out or f"results/sweep/{name}"), nav, eval_tasks,
                 eval_seed, seed_list)
    sampler = optuna.samplers.GridSampler({"seed": seed_list})
    study = open_study(open_storage(storage, heartbeat), name, spec, sampler, optuna.pruners.NopPruner())

    def objective(trial: optuna.Trial) -> float:
        seed = int(trial.suggest_categorical("seed", seed_list))
        return train_trial(trial, spec, base, seed, prune=False)

    if log is not None:
        log(f"study {name!r} in {mask_url(storage or DEFAULT_STORAGE)}: {algo} with seeds "
            f"{seed_list[0]}..{seed_list[-1]}, {spec.timesteps} steps each, evaluated on {eval_tasks} held-out "
            f"tasks (seed {eval_seed})")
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
