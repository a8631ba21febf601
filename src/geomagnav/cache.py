"""Where geomagnav keeps what it computes once: field grids, and numba's compiled kernels.

numba's own cache (``cache=True``) tells a stale entry by the stamp of the one file that defines a
kernel. A kernel that inlines a kernel of another module, or reads one of its constants, keeps its old
machine code when only that other module changes — and so ran, on one machine, inputs that the source no
longer described (CHANGELOG, 2026-12-17). So the kernels are cached in a folder of their own per digest
of the package's source (:func:`kernel_cache_dir`): after any change every kernel compiles afresh once
(~15–30 s here), and no compiled code outlives the source it came from. :func:`use_kernel_cache` points
numba there; the package calls it on import, before any kernel is defined.

| variable | default | what it moves |
|---|---|---|
| ``GEOMAGNAV_CACHE_DIR`` | ``~/.cache/geomagnav`` | field grids, and the kernels under ``numba/`` |
| ``NUMBA_CACHE_DIR`` | unset | the kernels instead (numba's own variable), still one folder per digest |

Each folder is ~10 MB, and every edit of the source makes a new one: :func:`prune_kernel_caches` keeps the
:data:`KEEP_FOLDERS` most recently used (an import marks its folder used) and any used within
:data:`IN_USE_S`, and deletes the rest. A deleted folder only costs its user one fresh compile, and deleting
``numba/`` by hand is always safe.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import time
from pathlib import Path

import numba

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


def use_kernel_cache(root: Path = PACKAGE_DIR) -> Path:
    """Point numba's cache at :func:`kernel_cache_dir` of the package at ``root`` and return it.

    Set in ``numba.config`` rather than the environment, so that a child process (which imports the
    package again) derives the same folder instead of nesting a second digest under the first. It takes
    effect for kernels defined afterwards: numba reads it when a ``cache=True`` kernel is decorated.
    """
    path = kernel_cache_dir(root)
    numba.config.CACHE_DIR = str(path)
    try:  # mark it used (its mtime), then prune; a cache that cannot be written is numba's to report
        path.mkdir(parents=True, exist_ok=True)
        os.utime(path)
        prune_kernel_caches(path.parent)
    except OSError:
        pass
    return path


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
