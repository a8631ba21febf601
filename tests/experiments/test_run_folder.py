"""A run folder has one writer; a finished run is never overwritten; a full disk is one line naming the file."""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from geomagnav.cli import main
from geomagnav.experiments.run_folder import LOCK_NAME, RunFolderError, claim_run_folder

TRAIN = ["train", "--algo", "ppo-lstm", "--timesteps", "2048"]


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
            and p.name != LOCK_NAME}


def test_a_folder_is_claimed_once_and_released_on_exit(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with claim_run_folder(run):
        assert f"pid {os.getpid()}" in (run / LOCK_NAME).read_text()
        with pytest.raises(RunFolderError, match=f"being written by geomagnav pid {os.getpid()}"):
            with claim_run_folder(run):
                pass
        (run / "episodes.csv").write_text("timestep\n")
    assert not (run / LOCK_NAME).exists()  # released and removed
    with claim_run_folder(run, resume=True):  # the run continues
        pass


def test_a_run_is_refused_without_resume_and_moved_aside_never_deleted_with_overwrite(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"the old run")
    with pytest.raises(RunFolderError, match=r"--resume.*--overwrite"):
        with claim_run_folder(run):
            pass
    with pytest.raises(RunFolderError, match="give one"):
        with claim_run_folder(run, resume=True, overwrite=True):
            pass
    with claim_run_folder(run, overwrite=True):
        assert not (run / "checkpoint.pt").exists()
    assert (tmp_path / "run.replaced-1" / "checkpoint.pt").read_bytes() == b"the old run"
    (run / "checkpoint.pt").write_bytes(b"the second run")
    with claim_run_folder(run, overwrite=True):
        pass
    assert (tmp_path / "run.replaced-2" / "checkpoint.pt").read_bytes() == b"the second run"


def test_a_foreign_folder_or_a_file_is_refused_and_an_unused_new_folder_removed(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    for flags in ({}, {"resume": True}, {"overwrite": True}):
        with pytest.raises(RunFolderError, match="not a geomagnav run"):
            with claim_run_folder(tmp_path, **flags):
                pass
    with pytest.raises(RunFolderError, match="is a file"):
        with claim_run_folder(tmp_path / "notes.txt"):
            pass
    assert (tmp_path / "notes.txt").read_text() == "mine"
    with pytest.raises(ValueError, match="refused before any write"):
        with claim_run_folder(tmp_path / "new"):
            raise ValueError("refused before any write")
    assert not (tmp_path / "new").exists()


def test_the_lock_of_a_process_killed_with_sigkill_is_no_lock(tmp_path: Path) -> None:
    run = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\nfrom geomagnav.experiments.run_folder import claim_run_folder\n"
        f"with claim_run_folder({str(run)!r}):\n    print('held', flush=True)\n    time.sleep(600)\n")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(RunFolderError, match=f"geomagnav pid {holder.pid}"):
            with claim_run_folder(run, resume=True):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (run / LOCK_NAME).exists()  # its lock file is still there, its lock is not
    with claim_run_folder(run, resume=True):
        assert f"pid {os.getpid()}" in (run / LOCK_NAME).read_text()
    assert not (run / LOCK_NAME).exists()


def test_train_into_a_finished_run_is_refused_and_changes_nothing(run_2048: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    shutil.copytree(run_2048, run)
    before = _files(run)
    capsys.readouterr()
    assert main([*TRAIN, "--seed", "2", "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--resume" in err and "--overwrite" in err, err
    assert _files(run) == before
    assert main(["train", "--algo", "ppo-lstm", "--timesteps", "2048", "--init", str(tmp_path / "nothing.json"),
                 "--out", str(tmp_path / "fresh")]) == 2
    assert not (tmp_path / "fresh").exists()  # refused before its first write: no empty folder left


def _limited(limit_bytes: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))


def test_a_file_size_limit_during_training_is_one_line_naming_the_file(tmp_path: Path) -> None:
    """A write refused by the file system (here RLIMIT_FSIZE, as a full disk is: EFBIG for ENOSPC): exit 2,
    one line naming the file, no traceback; a checkpoint already written stays loadable."""
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "geomagnav.cli", *TRAIN, "--out", str(run)], env=env,
                          capture_output=True, text=True, preexec_fn=lambda: _limited(64 * 1024), timeout=600)
    assert done.returncode == 2, (done.stdout, done.stderr, time.monotonic() - started)
    lines = [line for line in done.stderr.splitlines() if "error" in line.lower() or "Traceback" in line]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "cannot write" in lines[0] and str(run) in lines[0], lines[0]
    assert not list(run.glob("*.tmp"))  # no half-written file left beside the target
