"""`geomagnav tune` (experiments.tune.study, .workers): studies shared by workers (SQLite, PostgreSQL), killed
workers, a study's settings, the exported best config."""

from __future__ import annotations

import contextlib
import glob
import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from datetime import datetime, timedelta
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.cli import main
from geomagnav.envs import NavConfig
from geomagnav.experiments.tune.spec import Evaluation, StudySpec
from geomagnav.experiments.tune.storage import open_storage
from geomagnav.experiments.tune.workers import FINISHED, count_finished, gives_way, open_study

GEOMAGNAV = [sys.executable, "-m", "geomagnav.cli"]
#: A tiny real budget: one or two updates per trial, a few held-out tasks.
TINY = ["--timesteps", "2048", "--eval-tasks", "8", "--heartbeat", "2"]

# A worker on the real study loop (run_study, heartbeats, retries) with a fast stand-in objective:
# the real sampler draws the parameters, the "training" sleeps and reports like the real one.
FAKE_WORKER = '''
import os, sys, time
import optuna
from geomagnav.experiments.tune.samplers import SAMPLERS
from geomagnav.experiments.tune.storage import open_storage
from geomagnav.experiments.tune.workers import run_study
url, name, n, sleep_s, heartbeat = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
optuna.logging.set_verbosity(optuna.logging.WARNING)
storage = open_storage(url, heartbeat=heartbeat)
study = optuna.create_study(storage=storage, study_name=name, direction="maximize", load_if_exists=True,
                            sampler=optuna.samplers.TPESampler(constant_liar=True))
def objective(trial):
    params = SAMPLERS["ppo-lstm"](trial)
    trial.set_user_attr("pid", os.getpid())
    for step in (1, 2, 3):
        time.sleep(sleep_s / 3)
        trial.report(params["learning_rate"] * step, step)
    return params["learning_rate"]
run_study(study, objective, n, poll_s=0.2)
'''


def _env() -> dict[str, str]:
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[3] / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _fake_worker(tmp: Path, url: str, name: str, n: int, sleep_s: float,
                 heartbeat: int = 10) -> subprocess.Popen[bytes]:
    """A worker whose trials sleep ``sleep_s``. Its heartbeat is long unless a test kills a worker: a
    worker starved of the CPU for twice the heartbeat would have its live trial failed and retried."""
    script = tmp / "fake_worker.py"
    script.write_text(FAKE_WORKER)
    return subprocess.Popen([sys.executable, str(script), url, name, str(n), str(sleep_s), str(heartbeat)],
                            env=_env(), stderr=subprocess.PIPE)


def _wait(procs: list[subprocess.Popen[bytes]], limit_s: float = 100) -> None:
    for p in procs:
        _, err = p.communicate(timeout=limit_s)
        assert p.returncode == 0, err.decode()[-3000:]


def _trials(url: str, name: str) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=name, storage=open_storage(url, heartbeat=1)).get_trials()


def _assert_shared(trials: list[optuna.trial.FrozenTrial], n: int) -> None:
    """Exactly n finished trials; any other is one that gave way to a worker asking at the same instant
    (docs/tuning.md): FAIL, marked surplus, and never started its objective (no step reported)."""
    numbers = [t.number for t in trials]
    assert len(numbers) == len(set(numbers))
    assert count_finished(trials) == n
    for t in trials:
        if t.state not in FINISHED:
            assert t.state == TrialState.FAIL and t.user_attrs == {"surplus": True}, (t.number, t.state, t.user_attrs)
            assert not t.intermediate_values


def _finished(trials: list[optuna.trial.FrozenTrial]) -> list[optuna.trial.FrozenTrial]:
    return [t for t in trials if t.state in FINISHED]


# ------------------------------------------------------------------------------------ SQLite, real path
@pytest.fixture(scope="module")
def sqlite_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """Two `geomagnav tune` workers (real training and evaluation) on one SQLite study of 4 trials."""
    tmp = tmp_path_factory.mktemp("tune")
    url = f"sqlite:///{tmp / 'optuna.db'}"
    cmd = [*GEOMAGNAV, "tune", "--algo", "ppo-lstm", "--trials", "4", "--storage", url, "--study", "s",
           "--out", str(tmp / "out"), *TINY]
    first = subprocess.Popen([*cmd, "--json", str(tmp / "a.json")], env=_env(), stderr=subprocess.PIPE)
    second = subprocess.Popen([*cmd, "--json", str(tmp / "b.json")], env=_env(), stderr=subprocess.PIPE)
    _wait([first, second], limit_s=300)
    return url, tmp


def test_two_workers_share_one_sqlite_study(sqlite_study: tuple[str, Path]) -> None:
    url, tmp = sqlite_study
    trials = _trials(url, "s")
    _assert_shared(trials, 4)
    for t in _finished(trials):  # every finished trial trained and was scored on the held-out tasks
        assert t.state == TrialState.PRUNED or 0.0 <= t.user_attrs["sr"] <= 1.0
    summary = json.loads((tmp / "a.json").read_text())
    assert summary["done"] and summary["finished"] == 4 and summary["eval_seed"] != summary["seed"]


def test_best_trial_exports_a_config_that_trains(sqlite_study: tuple[str, Path]) -> None:
    _, tmp = sqlite_study
    best = tmp / "out" / "best.yaml"
    config = PPOLSTMConfig.from_yaml(best)
    summary = json.loads((tmp / "a.json").read_text())
    for key, value in summary["best"]["user_attrs"]["config"].items():
        assert getattr(config, key) == value
    assert config.total_timesteps == 2048
    assert main(["train", "--algo", "ppo-lstm", "--config", str(best), "--timesteps", "1024",
                 "--out", str(tmp / "train")]) == 0
    card = json.loads((tmp / "train" / "ppo-lstm.json").read_text())
    assert card["recipe"]["hyperparameters"]["learning_rate"] == config.learning_rate


def test_a_study_made_with_other_settings_is_refused(sqlite_study: tuple[str, Path],
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    url, _ = sqlite_study
    assert main(["tune", "--algo", "ppo-lstm", "--trials", "4", "--storage", url, "--study", "s",
                 "--timesteps", "4096"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "timesteps=2048" in err


def test_a_worker_joining_while_the_settings_are_written_waits_for_them(tmp_path: Path) -> None:
    """The creating worker writes the study's settings one key at a time; a worker joining in
    between must not read the half-written study as one made with other settings."""
    storage = open_storage(f"sqlite:///{tmp_path / 'optuna.db'}", heartbeat=1)
    spec = StudySpec("tune", "ppo-lstm", 2048, 0, Evaluation(NavConfig()), tmp_path, "config: {}")
    study = optuna.create_study(storage=storage, study_name="race", direction="maximize")
    attrs = json.loads(json.dumps(spec.attrs()))
    keys = list(attrs)
    study.set_user_attr(keys[0], attrs[keys[0]])  # the creator has written one key so far

    def finish() -> None:
        time.sleep(0.5)
        for k in keys[1:]:
            study.set_user_attr(k, attrs[k])

    writer = threading.Thread(target=finish)
    writer.start()
    joined = open_study(storage, "race", spec, optuna.samplers.RandomSampler(), optuna.pruners.NopPruner())
    writer.join()
    assert joined.user_attrs == attrs
    other = StudySpec("tune", "ppo-lstm", 4096, 0, Evaluation(NavConfig()), tmp_path, "config: {}")
    with pytest.raises(ValueError, match="timesteps=2048"):  # a complete study with other settings
        open_study(storage, "race", other, optuna.samplers.RandomSampler(), optuna.pruners.NopPruner())


# ------------------------------------------------------------------------------------ killed worker
def test_a_killed_worker_loses_only_its_trial(tmp_path: Path) -> None:
    url, name, n = f"sqlite:///{tmp_path / 'optuna.db'}", "killed", 3
    victim = _fake_worker(tmp_path, url, name, n, sleep_s=60, heartbeat=1)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # until its first trial runs, its parameters drawn
        with contextlib.suppress(Exception):
            if any(t.state == TrialState.RUNNING and "pid" in t.user_attrs for t in _trials(url, name)):
                break
        time.sleep(0.2)
    else:
        pytest.fail("the worker never started a trial")
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    (killed,) = [t for t in _trials(url, name) if t.state == TrialState.RUNNING]
    _wait([_fake_worker(tmp_path, url, name, n, sleep_s=0.3, heartbeat=1)])
    trials = _trials(url, name)
    by_number = {t.number: t for t in trials}
    assert by_number[killed.number].state == TrialState.FAIL
    (retry,) = [t for t in trials if t.system_attrs.get("failed_trial") == killed.number]
    states = [(t.number, t.state.name, t.user_attrs, t.system_attrs) for t in trials]
    assert retry.state == TrialState.COMPLETE and retry.params == killed.params, states
    assert count_finished(trials) == n and len(trials) == n + 1


# ------------------------------------------------------------------------------------ PostgreSQL
def _postgres_bindir() -> Path | None:
    found = shutil.which("initdb")
    candidates = [Path(found).resolve().parent] if found else []
    candidates += [Path(p) for p in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True)]
    return next((d for d in candidates if (d / "initdb").exists() and (d / "pg_ctl").exists()), None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def postgres() -> Iterator[str]:
    """A throwaway PostgreSQL cluster on loopback (as user postgres when run as root); its URL."""
    bindir = _postgres_bindir()
    if bindir is None:
        pytest.skip("no PostgreSQL binaries (initdb, pg_ctl) on this machine; .ci/run installs Debian's postgresql")
    root = Path(tempfile.mkdtemp(prefix="geomagnav-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb refuses to run as root
        import pwd

        user = pwd.getpwnam("postgres")
        os.chown(root, user.pw_uid, user.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    data, port = root / "data", _free_port()

    def run(*cmd: str) -> None:
        subprocess.run([*as_user, *cmd], check=True, capture_output=True, timeout=120)

    run(str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "postgres", "--no-sync")
    run(str(bindir / "pg_ctl"), "-D", str(data), "-l", str(root / "log"), "-w", "-t", "60", "-o",
        f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off", "start")
    try:
        run(str(bindir / "createdb"), "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "geomagnav")
        yield f"postgresql://postgres@127.0.0.1:{port}/geomagnav"
    finally:
        run(str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w", "stop")
        shutil.rmtree(root, ignore_errors=True)


def test_two_workers_share_one_postgresql_study(postgres: str, tmp_path: Path) -> None:
    workers = [_fake_worker(tmp_path, postgres, "pg", 6, sleep_s=0.3) for _ in range(2)]
    _wait(workers)
    trials = _trials(postgres, "pg")
    _assert_shared(trials, 6)
    assert len({t.user_attrs["pid"] for t in _finished(trials)}) == 2  # both did some of the work


def _frozen(number: int, state: TrialState, start_s: float) -> optuna.trial.FrozenTrial:
    return optuna.trial.FrozenTrial(number=number, state=state, value=None, values=None,
                                    datetime_start=datetime(2026, 1, 1) + timedelta(seconds=start_s),
                                    datetime_complete=None, params={}, distributions={}, user_attrs={},
                                    system_attrs={}, intermediate_values={}, trial_id=number)


def test_the_later_of_two_trials_for_the_last_slot_gives_way() -> None:
    """3 of 4 trials finished and two workers start one each at the same instant: only the later runs."""
    done = [_frozen(i, TrialState.COMPLETE, i) for i in range(3)]
    first, second = _frozen(3, TrialState.RUNNING, 10.0), _frozen(4, TrialState.RUNNING, 10.5)
    trials = [*done, first, second]
    assert not gives_way(trials, 3, 4) and gives_way(trials, 4, 4)
    tie = [*done, _frozen(3, TrialState.RUNNING, 10.0), _frozen(4, TrialState.RUNNING, 10.0)]
    assert not gives_way(tie, 3, 4) and gives_way(tie, 4, 4)  # same instant: the higher number yields
    assert not gives_way(trials, 4, 5)  # two slots free: both run
    failed = [*done, _frozen(3, TrialState.FAIL, 10.0), second]  # a FAIL holds no slot
    assert not gives_way(failed, 4, 4)


# ------------------------------------------------------------------------------------ Ctrl-C
@pytest.mark.parametrize("command", ["tune", "sweep"])
def test_ctrl_c_stops_in_one_line_and_keeps_the_study(tmp_path: Path, command: str,
                                                       monkeypatch: pytest.MonkeyPatch,
                                                       capfd: pytest.CaptureFixture[str]) -> None:
    """Ctrl-C while a trial's model is scored: exit 130, no traceback (Optuna would log the trial's), the
    trial FAIL in the storage, and the same command then finishes the study."""
    from geomagnav.experiments.tune.spec import Evaluation

    url = f"sqlite:///{tmp_path / 'optuna.db'}"
    count = ["--trials", "1"] if command == "tune" else ["--seeds", "1"]
    cmd = [command, "--algo", "ppo-lstm", *count, "--storage", url, "--study", "s", "--out", str(tmp_path / "out"),
           *TINY]
    real_run = Evaluation.run

    def ctrl_c(self: Evaluation, algo: str, card: Path) -> dict[str, float]:
        raise KeyboardInterrupt

    monkeypatch.setattr(Evaluation, "run", ctrl_c)
    optuna_log: list[logging.LogRecord] = []  # Optuna's handler writes to the stderr of its import time
    handler = logging.Handler()
    handler.emit = optuna_log.append  # type: ignore[method-assign]
    logging.getLogger("optuna").addHandler(handler)
    try:
        assert main(cmd) == 130
    finally:
        logging.getLogger("optuna").removeHandler(handler)
    err = capfd.readouterr().err
    assert "Traceback" not in err, err
    assert not [r.getMessage() for r in optuna_log if r.levelno >= logging.WARNING or r.exc_info]
    assert err.splitlines()[-1] == f"geomagnav {command}: interrupted"
    assert [t.state for t in _trials(url, "s")] == [TrialState.FAIL]
    monkeypatch.setattr(Evaluation, "run", real_run)
    assert main(cmd) == 0
    assert [t.state for t in _trials(url, "s")] == [TrialState.FAIL, TrialState.COMPLETE]
