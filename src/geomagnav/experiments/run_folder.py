"""A training run folder has one writer, and a finished run is never overwritten.

:func:`claim_run_folder` is held around a training run (``geomagnav train``):

| the folder at ``--out`` | without ``--resume`` | with ``--resume`` |
|---|---|---|
| missing or empty | the run starts | refused by the trainer (no checkpoint) |
| holds a run (checkpoint, card, log) | refused, naming ``--resume`` and ``--overwrite`` | the run continues |
| holds other files | refused: not a run folder | refused: not a run folder |
| another process holds its lock | refused, naming that process | refused, naming that process |

``--overwrite`` moves the old run aside to ``DIR.replaced-N`` (the first free N) and never deletes it. The
lock is an exclusive ``flock`` on ``DIR/.geomagnav.lock``, removed when the run ends: the kernel releases the
lock when its process ends in any way (kill -9 included), so a lock file left by a dead process is no lock.
A folder that the claim created and that the run left with nothing in it (a run refused before its first
write, e.g. ``--init`` of a file that is not a model) is removed again.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

LOCK_NAME = ".geomagnav.lock"
RUN_FILES = ("checkpoint.pt", "episodes.csv", "tb", "curves.png", "imitation.pt")
"""Names whose presence makes a folder a training run (besides any model card ``*.json``)."""


class RunFolderError(ValueError):
    """A run folder that this run must not write (one line, naming the folder and what to do)."""


def is_run(folder: Path) -> bool:
    """Whether ``folder`` holds a training run of this package."""
    return any((folder / name).exists() for name in RUN_FILES) or any(folder.glob("*.json"))


def _contents(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name != LOCK_NAME] if folder.is_dir() else []


def _aside(folder: Path) -> Path:
    n = 1
    while os.path.lexists(folder.with_name(f"{folder.name}.replaced-{n}")):
        n += 1
    return folder.with_name(f"{folder.name}.replaced-{n}")


@contextmanager
def claim_run_folder(folder: str | Path, resume: bool = False, overwrite: bool = False) -> Iterator[Path]:
    """Hold ``folder`` for one run (the table of the module docstring); yields the folder."""
    folder = Path(folder)
    if resume and overwrite:
        raise RunFolderError("--resume continues the run in the folder and --overwrite moves it aside: give one")
    if os.path.lexists(folder) and not folder.is_dir():
        raise RunFolderError(f"the output folder {folder} is a file, not a folder")
    holds_run = folder.is_dir() and is_run(folder)
    if folder.is_dir() and _contents(folder) and not holds_run:
        raise RunFolderError(f"{folder} holds files that are not a geomagnav run; choose another --out")
    if holds_run and not resume and not overwrite:
        raise RunFolderError(f"{folder} holds a run already; continue it with --resume, or start afresh "
                             "with --overwrite (the old run is moved aside, not deleted)")
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    lock = _lock(folder)
    try:
        if overwrite and is_run(folder):
            aside = _aside(folder)
            _release(folder, lock)
            folder.rename(aside)
            folder.mkdir()
            lock = _lock(folder)
            print(f"moved the run in {folder} aside to {aside}", flush=True)
        yield folder
    finally:
        _release(folder, lock)
        if created and not _contents(folder):
            try:
                folder.rmdir()
            except OSError:  # something appeared meanwhile: keep it
                pass


def _lock(folder: Path) -> IO[str]:
    """The open lock file of ``folder``, its exclusive flock held (released by :func:`_release`)."""
    path = folder / LOCK_NAME
    while True:
        fh = open(path, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise RunFolderError(f"{folder} is being written by {holder}; wait for it to end or choose another "
                                 "--out") from None
        try:
            if os.stat(path).st_ino == os.fstat(fh.fileno()).st_ino:
                break
        except FileNotFoundError:
            pass
        fh.close()  # its holder released it and removed the file meanwhile: lock the one there now
    fh.seek(0)
    fh.truncate()
    fh.write(f"geomagnav pid {os.getpid()}")
    fh.flush()
    return fh


def _release(folder: Path, lock: IO[str]) -> None:
    """Remove the lock file, then let go of its lock (the order that :func:`_lock`'s inode check expects)."""
    (folder / LOCK_NAME).unlink(missing_ok=True)
    lock.close()
