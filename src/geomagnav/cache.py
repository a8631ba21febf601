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

Folders of former digests are left in place (a few MB each); deleting ``numba/`` is always safe.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

PACKAGE_DIR = Path(__file__).resolve().parent
DIGEST_CHARS = 16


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
    return path
