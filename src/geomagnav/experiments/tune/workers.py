"""Many workers on one study: joining a study whose settings they must share (:mod:`.spec`) and the loop
that works on it until it holds N finished trials (:func:`run_study`)."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import optuna
from optuna.study import MaxTrialsCallback
from optuna.trial import FrozenTrial, TrialState

from .spec import Evaluation, StudySpec
from .storage import fail_stale

if TYPE_CHECKING:  # torch, SB3 and the field load only where a trial trains (workers start fast)
    from geomagnav.agents.ppo_lstm import PPOLSTMConfig
    from geomagnav.agents.sb3_ppo import PPOConfig
    from geomagnav.envs import NavConfig

    Config = PPOLSTMConfig | PPOConfig

FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)

SETTINGS_WAIT_S = 30.0
"""How long a joining worker waits for the creating worker to finish writing the study's settings."""


class SurplusTrial(Exception):
    """A trial that other workers' trials made unnecessary (the study already has N)."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped this worker; its running trial is FAIL and the study stays in the storage."""


def make_spec(kind: str, algo: str, config: Config, timesteps: int | None, seed: int, out: Path,
              nav: NavConfig | None, eval_tasks: int, eval_seed: int, seeds: Sequence[int] = ()) -> StudySpec:
    """The :class:`StudySpec` of a ``tune`` or ``sweep`` command, its numbers checked."""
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


def _start_key(t: FrozenTrial) -> tuple[datetime, int]:
    return (t.datetime_start or datetime.max, t.number)


def count_finished(trials: Sequence[FrozenTrial]) -> int:
    return sum(t.state in FINISHED for t in trials)


def gives_way(trials: Sequence[FrozenTrial], number: int, n_trials: int) -> bool:
    """Whether trial ``number``, just started, is one too many for a study of ``n_trials``.

    Two workers may each see a slot free and start a trial at the same instant (Optuna has no
    conditional create, so the check and the start cannot be one step): the later of them (by start
    time, then number) gives way, so that the study never holds more than ``n_trials`` finished.
    """
    me = next(t for t in trials if t.number == number)
    ahead = sum(t.state == TrialState.RUNNING and t.number != number and _start_key(t) < _start_key(me)
                for t in trials)
    return count_finished(trials) + ahead >= n_trials


def quiet_optuna() -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)


def stderr_log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _reporter(log: Callable[[str], None] | None) -> Callable[[optuna.Study, FrozenTrial], None]:
    """The Optuna callback that ``log``s each finished trial of this worker's (its state, SR and SPL, wall
    time); surplus trials, which never ran, go unreported."""
    def report(_: optuna.Study, t: FrozenTrial) -> None:
        if log is not None and not t.user_attrs.get("surplus"):
            detail = ", ".join(f"{k} {v:.3f}" for k, v in ((k, t.user_attrs.get(k)) for k in ("sr", "spl"))
                               if v is not None)
            log(f"trial {t.number} {t.state.name.lower()}" + (f": {detail}" if detail else "")
                + (f" ({t.user_attrs['wall_s']} s)" if "wall_s" in t.user_attrs else ""))

    return report


def run_study(study: optuna.Study, objective: Callable[[optuna.Trial], float], n_trials: int,
              timeout: float | None = None, poll_s: float | None = None,
              log: Callable[[str], None] | None = None) -> bool:
    """Work on ``study`` until it holds ``n_trials`` COMPLETE or PRUNED trials (True) or ``timeout``
    seconds have passed (False). Safe to run in any number of processes on the same storage.

    Ctrl-C raises :class:`StudyInterrupted` (after one ``log`` line), without Optuna's report of the
    interrupted trial as a failure with its traceback; that trial is FAIL, the study is kept.
    """
    if n_trials < 1:
        raise ValueError(f"--trials must be positive, got {n_trials}")
    heartbeat = study._storage.get_heartbeat_interval() if hasattr(study._storage, "get_heartbeat_interval") else None
    poll = poll_s if poll_s is not None else float(heartbeat or 5)
    deadline = None if timeout is None else time.monotonic() + timeout
    callbacks = [MaxTrialsCallback(n_trials, states=FINISHED), _reporter(log)]
    verbosity = optuna.logging.get_verbosity()

    def guarded(trial: optuna.Trial) -> float:
        if gives_way(study.get_trials(deepcopy=False), trial.number, n_trials):
            trial.set_user_attr("surplus", True)
            raise SurplusTrial(f"trial {trial.number} not needed: the study has its {n_trials} trials")
        try:
            return objective(trial)
        except KeyboardInterrupt:
            # Optuna marks the trial FAIL and logs it with the traceback as a warning: not a failure
            # of the trial's settings, and no traceback for a Ctrl-C.
            optuna.logging.set_verbosity(optuna.logging.ERROR)
            raise

    waiting_said = False
    try:
        while True:
            fail_stale(study)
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
            study.optimize(guarded, n_trials=1, catch=(SurplusTrial,), callbacks=callbacks, gc_after_trial=True)
    except KeyboardInterrupt:
        optuna.logging.set_verbosity(verbosity)
        if log is not None:
            log(f"study {study.study_name!r} interrupted; its trials stay in the storage and the same command "
                "continues it")
        raise StudyInterrupted from None
