"""Where geomagnav keeps what it computes once: field grids, and numba's compiled kernels.

numba's own cache (``cache=True``) tells a stale entry by the stamp of the one file that defines a
kernel. A kernel that inlines a kernel of another module, or reads one of its constants, keeps its old
machine code when only that other module changes, and so can run inputs that the source no longer
describes. So the kernels are cached in a folder of their own per digest of the package's source
(:func:`kernel_cache_dir`): after any change every kernel compiles afresh once (~15–30 s here), and no
compiled code outlives the source it came from. :func:`use_kernel_cache` points numba there; the package
calls it on import, before any kernel is defined.

| variable | default | what it moves |
|---|---|---|
| ``GEOMAGNAV_CACHE_DIR`` | ``~/.cache/geomagnav`` | field grids, and the kernels under ``numba/`` |
| ``NUMBA_CACHE_DIR`` | unset | the kernels instead (numba's own variable), still one folder per digest |

Each folder is ~10 MB, and every edit of the source makes a new one: :func:`prune_kernel_caches` keeps the
:data:`KEEP_FOLDERS` most recently used (an import marks its folder used) and any used within
:data:`IN_USE_S`, and deletes the rest. A deleted folder only costs its user one fresh compile, and deleting
``numba/`` by hand is always safe.

**Who may write the folder.** numba's index and data files are pickles, and loading a pickle can run any
code: whoever can write the kernel folder can run code as its user. So the folder is created with mode
0700 and used only while it is a folder owned by the current user that neither group nor others can write
(:func:`folder_problem`; its contents are then out of everyone else's reach whatever their own modes).
Otherwise, or when it cannot be created, the kernels compile into a fresh private folder
(``tempfile.mkdtemp``, deleted at exit) and one :class:`KernelCacheWarning` says why. numba itself would
fall back to ``__pycache__`` beside the source, which neither follows the digest nor is checked.

**A damaged cache is discarded, never fatal.** numba reads an index (``*.nbi``) or data file (``*.nbc``)
with ``pickle`` and lets any error through, so an empty or truncated file failed every import that ran a
kernel until the folder was deleted by hand. On import, :func:`discard_damaged_entries` deletes every
entry that is not a regular file and every index that numba's own header check would not accept or whose
body is not one complete pickle (judged by its opcodes alone: nothing is unpickled). Past that, a load from
a geomagnav kernel folder that raises anything (a damaged data file, a file damaged after import) deletes
that kernel's entries and compiles it, and a save that fails leaves the kernel compiled, uncached, with one
warning. What this cannot catch is damage that still unpickles, such as a flipped byte inside the machine
code of a data file.
"""

from __future__ import annotations

import atexit
import hashlib
import io
import os
import pickle
import pickletools
import re
import shutil
import stat
import tempfile
import time
import warnings
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
from numba.core import caching

PACKAGE_DIR = Path(__file__).resolve().parent
DIGEST_CHARS = 16
FOLDER = re.compile(rf"geomagnav-[0-9a-f]{{{DIGEST_CHARS}}}")
KEEP_FOLDERS = 4
"""Kernel folders kept whatever their age: this source's and those of other checkouts or installs in use."""
IN_USE_S = 3600.0
"""A kernel folder used this recently is kept too: another process may be compiling into it."""


def default_cache_dir() -> Path:
    """The root of geomagnav's caches (``GEOMAGNAV_CACHE_DIR``, default ``~/.cache/geomagnav``)."""
    return Path(os.environ.get("GEOMAGNAV_CACHE_DIR", Path.home() / ".cache" / "geomagnav"))


def source_digest(root: Path = PACKAGE_DIR) -> str:
    """A digest of every Python source file under ``root``, by relative path and content.

    Every file counts, not only those that import numba: a kernel may read a constant from any module.
    """
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:DIGEST_CHARS]


def kernel_cache_dir(root: Path = PACKAGE_DIR) -> Path:
    """The folder numba caches this source's kernels in: ``$NUMBA_CACHE_DIR`` if set, else
    ``default_cache_dir() / "numba"``, then one folder per :func:`source_digest`."""
    base = os.environ.get("NUMBA_CACHE_DIR") or default_cache_dir() / "numba"
    return Path(base) / f"geomagnav-{source_digest(root)}"


class KernelCacheWarning(UserWarning):
    """The kernel cache folder is not used (not private, or not usable) or a compiled kernel was not saved."""


def _warn(message: str) -> None:
    """A :class:`KernelCacheWarning` printed as one line: attributed to line 0 of this module, which has no
    source line to echo (filters by category or by module ``geomagnav.cache`` apply)."""
    warnings.warn_explicit(message, KernelCacheWarning, __file__, 0, module=__name__)


def folder_problem(path: Path) -> str | None:
    """Why the kernel folder ``path`` must not be used, or None: it must be a folder (links followed) owned by
    the current user, writable by neither its group nor others."""
    st = path.stat()
    if not stat.S_ISDIR(st.st_mode):
        return "not a folder"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return f"owned by another user (uid {st.st_uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def _private_folder(path: Path) -> str | None:
    """Create the kernel folder ``path`` with mode 0700 if missing; why it must not be used, or None."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            path.mkdir(mode=0o700)
            path.chmod(0o700)  # the umask may have taken the owner's bits too
        except FileExistsError:
            pass
        return folder_problem(path)
    except OSError as exc:
        return f"not usable ({exc.strerror or exc})"


def use_kernel_cache(root: Path = PACKAGE_DIR) -> Path:
    """Point numba's cache at :func:`kernel_cache_dir` of the package at ``root`` and return the folder used.

    Set in ``numba.config`` rather than the environment, so that a child process (which imports the
    package again) derives the same folder instead of nesting a second digest under the first. It takes
    effect for kernels defined afterwards: numba reads it when a ``cache=True`` kernel is decorated.
    A folder that is not private to this user is bypassed for a fresh private one, and damaged entries
    are discarded (the module docstring says why and how). Where not even a private temporary folder can
    be made, the package's kernels are not cached at all and the unusable folder is returned.
    """
    _guard_numba_cache()
    path = kernel_cache_dir(root)
    problem = _private_folder(path)
    if problem is None:
        discard_damaged_entries(path)
        try:  # mark it used (its mtime), then prune its old siblings
            os.utime(path)
            prune_kernel_caches(path.parent)
        except OSError:
            pass
    else:
        why = f"geomagnav: kernel cache {path} is {problem}"
        try:
            fresh = Path(tempfile.mkdtemp(prefix="geomagnav-kernels-"))  # mode 0700, this user's
        except OSError as exc:  # no private folder at all: this package's kernels are not cached
            _UNCACHED.add(root.name)
            _warn(f"{why}, and no temporary folder can be made ({exc.strerror or exc}): kernels are not cached")
            return path
        atexit.register(shutil.rmtree, fresh, ignore_errors=True)
        _warn(f"{why}, so kernels compile into {fresh} for this process "
              "(numba's cache is a pickle: a folder others can write could run code as you)")
        path = fresh
    numba.config.CACHE_DIR = str(path)
    _GUARDED.add(str(path))
    return path


def _whole_pickle(data: bytes) -> bool:
    """Whether ``data`` is exactly one complete pickle, judged by parsing its opcodes (nothing is unpickled)."""
    stream = io.BytesIO(data)
    try:
        last = deque(pickletools.genops(stream), maxlen=1)  # genops stops after STOP or raises
    except Exception:  # pickletools reports a damaged stream as ValueError, some as other errors
        return False
    return bool(last) and last[0][0].name == "STOP" and stream.tell() == len(data)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def discard_damaged_entries(folder: Path) -> list[Path]:
    """Delete the numba cache entries under ``folder`` that numba could not load, and return them: an index
    or data file that is not a regular file (a folder, a link), an index that does not begin with this
    numba's version header (numba would ignore it and write a new one) or whose body is not one complete
    pickle. A data file's content is checked when it is loaded (:func:`_guard_numba_cache`)."""
    header = pickle.dumps(numba.__version__, protocol=-1)  # as numba's IndexDataCacheFile writes it
    bad = []
    for path in sorted(folder.rglob("*.nb[ic]")):
        try:
            if path.is_symlink() or not path.is_file():
                bad.append(path)
            elif path.suffix == ".nbi":
                raw = path.read_bytes()
                if not raw.startswith(header) or not _whole_pickle(raw[len(header):]):
                    bad.append(path)
        except OSError:
            bad.append(path)
    for path in bad:
        _remove(path)
    return bad


_GUARDED: set[str] = set()
"""Kernel folders whose loads and saves :func:`_guard_numba_cache` guards."""
_UNCACHED: set[str] = set()
"""Packages whose kernels are neither loaded nor saved: no private folder could be made for them."""
_warned_save = False


def _guarded(cache: caching.Cache) -> bool:
    path = str(cache.cache_path)
    return any(path == folder or path.startswith(folder + os.sep) for folder in _GUARDED)


def _uncached(cache: caching.Cache) -> bool:
    return bool(_UNCACHED) and str(getattr(cache._py_func, "__module__", "")).split(".")[0] in _UNCACHED


def _discard_function(cache: caching.Cache) -> None:
    """Delete one kernel's index and data files (``name-line.pyXY.nbi`` and ``name-line.pyXY.*.nbc``)."""
    index = Path(cache._cache_file._index_path)
    for path in [index, *index.parent.glob(f"{index.stem}.*.nbc")]:
        try:
            _remove(path)
        except OSError:
            pass


def _guard_numba_cache() -> None:
    """Wrap numba's ``Cache.load_overload`` and ``save_overload`` (once) so that, for caches under a folder of
    :data:`_GUARDED`, any exception of a load deletes that kernel's entries and returns None (numba then
    compiles it) and any exception of a save leaves the kernel uncached with one warning; the kernels of a
    package in :data:`_UNCACHED` are never loaded nor saved. Caches elsewhere (other packages') behave as
    numba made them."""
    if getattr(caching.Cache.load_overload, "_geomagnav_guard", False):
        return
    load: Callable[..., Any] = caching.Cache.load_overload
    save: Callable[..., Any] = caching.Cache.save_overload

    def load_overload(self: caching.Cache, sig: Any, target_context: Any) -> Any:
        if _uncached(self):
            return None
        if not _guarded(self):
            return load(self, sig, target_context)
        try:
            return load(self, sig, target_context)
        except Exception:  # EOFError, UnpicklingError, IsADirectoryError...: a damaged entry, compiled afresh
            _discard_function(self)
            return None

    def save_overload(self: caching.Cache, sig: Any, data: Any) -> None:
        global _warned_save
        if _uncached(self):
            return None
        if not _guarded(self):
            return save(self, sig, data)
        try:
            save(self, sig, data)
        except Exception as exc:
            _discard_function(self)
            if not _warned_save:
                _warned_save = True
                _warn(f"geomagnav: a compiled kernel could not be cached in {self.cache_path} ({exc}); it stays "
                      "compiled for this process")

    load_overload._geomagnav_guard = True  # type: ignore[attr-defined]
    caching.Cache.load_overload = load_overload  # type: ignore[method-assign]
    caching.Cache.save_overload = save_overload  # type: ignore[method-assign]


def prune_kernel_caches(base: Path, keep: int = KEEP_FOLDERS, in_use_s: float = IN_USE_S) -> list[Path]:
    """Delete the kernel folders under ``base`` beyond the ``keep`` most recently used, except those used
    within ``in_use_s`` seconds; return them. Only folders named as :func:`kernel_cache_dir` names them are
    touched, so ``base`` may be a ``NUMBA_CACHE_DIR`` that other programs share."""
    folders = sorted((p for p in base.iterdir() if p.is_dir() and FOLDER.fullmatch(p.name)),
                     key=lambda p: p.stat().st_mtime, reverse=True)
    now = time.time()
    old = [p for p in folders[keep:] if now - p.stat().st_mtime > in_use_s]
    for p in old:
        shutil.rmtree(p, ignore_errors=True)
    return old
