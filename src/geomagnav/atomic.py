"""Atomic file writes: readers see the old file or the new one, never half of either.

A write may create a new file or replace a regular one, nothing else: a device, a fifo, a socket or
a directory at the path is refused (``os.replace`` would silently swap ``/dev/full`` for a regular
file). A symlink is written **through**: the file it points to is replaced and the link stays, as a
shell's ``>`` would do; a symlink to anything but a regular file, or a dangling one, is refused.
:func:`check_output` runs the same test before any work, so a command refuses a bad output path
in one line instead of failing after the run.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


class OutputPathError(ValueError):
    """An output path that cannot be written (or must not be: it is an input)."""


class WriteError(OSError):
    """A write that the file system refused (full disk, quota, file-size limit): one line naming the file.
    The previous file at the path, if any, is intact."""

    def __str__(self) -> str:
        return str(self.strerror)


#: What a full disk, a quota or a file-size limit (RLIMIT_FSIZE) makes a write fail with.
NO_ROOM = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
           errno.EFBIG: "the file is larger than this process may write"}


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a fifo"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def resolve_output(path: str | Path) -> Path:
    """The file a write to ``path`` replaces or creates: ``path`` itself, or the regular file a
    symlink at ``path`` points to. OutputPathError for anything else existing there."""
    path = Path(path)
    target = path
    if path.is_symlink():
        target = Path(os.path.realpath(path))
        if not target.exists():
            raise OutputPathError(f"{path} is a symlink to {target}, which does not exist")
    try:
        mode = target.stat().st_mode
    except FileNotFoundError:
        return target
    except NotADirectoryError:
        raise OutputPathError(f"{path} lies under a file, not a folder") from None
    except OSError as exc:
        raise OutputPathError(f"{path} cannot be checked: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        via = f" (the target of the symlink, {target})" if target != path else ""
        raise OutputPathError(f"{path}{via} is {_kind(mode)}; only a regular file may be replaced")
    return target


def _first_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (the folder a new path would be created in)."""
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _check_folder(folder: Path, path: Path) -> None:
    """``folder`` (the nearest existing ancestor of what ``path`` creates) must be a writable directory."""
    existing = _first_existing(folder.absolute())
    if not existing.is_dir():
        raise OutputPathError(f"{path} lies under {existing}, which is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write {path}: the folder {existing} is not writable")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def check_output(path: str | Path, inputs: Iterable[str | Path] = (), what: str = "output") -> Path:
    """Check, before any work, that a file can be written at ``path``; returns the file written.

    Refused (OutputPathError, one line): a directory, device, fifo or socket at the path, a symlink
    to one of those or a dangling one, a path under a file, an unwritable folder, an existing file
    that is not writable, and a path that is one of ``inputs`` (the command would destroy its input).
    """
    path = Path(path)
    if str(path) == "":
        raise OutputPathError(f"the {what} path is empty")
    target = resolve_output(path)
    for source in inputs:
        if _same_file(target, Path(source)):
            via = "" if str(source) == str(path) else f" ({source})"
            raise OutputPathError(f"the {what} {path} is also an input of this command{via}; "
                                  "writing it would destroy the input")
    if target.exists():
        if not os.access(target, os.W_OK) or not os.access(target.parent, os.W_OK | os.X_OK):
            raise OutputPathError(f"cannot write {path}: permission denied")
    else:
        _check_folder(target.parent, path)
    return target


def check_output_dir(path: str | Path, inputs: Iterable[str | Path] = ()) -> Path:
    """Check, before any work, that ``path`` is (or can be created as) a writable folder."""
    path = Path(path)
    if str(path) == "":
        raise OutputPathError("the output folder path is empty")
    if os.path.lexists(path):
        if not path.is_dir():
            raise OutputPathError(f"the output folder {path} is a file, not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputPathError(f"cannot write into {path}: the folder is not writable")
    else:
        _check_folder(path.parent, path)
    for source in inputs:
        if _same_file(path, Path(source)):
            raise OutputPathError(f"the output folder {path} is also an input of this command ({source})")
    return path


@contextmanager
def reporting_no_room(path: str | Path) -> Iterator[None]:
    """Turn a full disk, quota or file-size limit met inside the block into a :class:`WriteError` naming
    ``path`` (for files written in place, such as a log appended to)."""
    try:
        yield
    except OSError as exc:
        if exc.errno in NO_ROOM and not isinstance(exc, WriteError):
            raise WriteError(exc.errno, f"cannot write {path}: {NO_ROOM[exc.errno]}") from None
        raise


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], object]) -> None:
    """Call ``write(fh)`` on a temporary file beside the target, then rename it over the target.

    The target is ``path``, or the regular file a symlink at ``path`` names (written through);
    OutputPathError when ``path`` names anything else (see the module docstring).
    """
    path = resolve_output(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; a result file is not
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        resolve_output(path)  # something other than a regular file may have appeared meanwhile
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        if exc.errno in NO_ROOM:
            before = "; the previous file is intact" if path.exists() else ""
            raise WriteError(exc.errno, f"cannot write {path}: {NO_ROOM[exc.errno]}{before}") from None
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    write_atomic(path, lambda fh: fh.write(text.encode()))
