"""The kernel cache follows the whole source: a changed constant in another module is compiled afresh."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numba
import numpy as np
import pytest

from geomagnav import cache
from geomagnav.inputs import tracker


def _write_package(root: Path, constant: float) -> None:
    """A package whose kernel (in ``kern.py``) reads a constant of another module (``consts.py``), and whose
    ``__init__`` uses the kernel cache as geomagnav's does. (With numba's cache alone the second run of the
    test below prints 1.0 again: numba checks the stamp of ``kern.py`` only.)"""
    pkg = root / "stalepkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("from pathlib import Path\nfrom geomagnav.cache import use_kernel_cache\n"
                                     "use_kernel_cache(Path(__file__).parent)\n")
    (pkg / "consts.py").write_text(f"K = {constant!r}\n")
    (pkg / "kern.py").write_text(textwrap.dedent("""
        import numba
        from stalepkg.consts import K

        @numba.njit(cache=True)
        def value():
            return K
    """))


def _run(root: Path, env: dict[str, str]) -> float:
    code = "from stalepkg.kern import value; print(value())"
    out = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def test_a_constant_changed_in_another_module_is_compiled_afresh(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "kernels"), "PYTHONPATH": str(tmp_path)}
    _write_package(tmp_path, 1.0)
    assert _run(tmp_path, env) == 1.0
    assert _run(tmp_path, env) == 1.0  # from the cache this time
    assert list((tmp_path / "kernels").rglob("kern.value-*.nbi"))
    _write_package(tmp_path, 2.0)  # kern.py, whose stamp numba checks, is unchanged
    assert _run(tmp_path, env) == 2.0


def test_source_digest_follows_every_file_by_path_and_content(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text("A = 1\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.py").write_text("B = 1\n")
    first = cache.source_digest(tmp_path)
    assert cache.source_digest(tmp_path) == first
    (tmp_path / "sub" / "b.py").write_text("B = 2\n")
    second = cache.source_digest(tmp_path)
    assert second != first
    (tmp_path / "sub" / "b.py").rename(tmp_path / "b.py")  # same content, another path
    assert cache.source_digest(tmp_path) not in (first, second)
    (tmp_path / "notes.txt").write_text("not source")
    assert len({cache.source_digest(tmp_path), cache.source_digest(tmp_path)}) == 1


def test_kernel_cache_dir_honours_both_variables(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    digest = cache.source_digest()
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("GEOMAGNAV_CACHE_DIR", str(tmp_path / "gm"))
    assert cache.kernel_cache_dir() == tmp_path / "gm" / "numba" / f"geomagnav-{digest}"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nb"))
    assert cache.kernel_cache_dir() == tmp_path / "nb" / f"geomagnav-{digest}"


def test_the_package_compiles_its_kernels_into_its_digest_folder() -> None:
    folder = Path(numba.config.CACHE_DIR)
    assert folder.name == f"geomagnav-{cache.source_digest()}"
    state = tracker.empty_track(1)
    tracker.track(state, np.ones((1, 2)), np.zeros((1, 2)), np.ones(1, dtype=bool))
    assert list(folder.rglob("tracker.track_kernel-*.nbi"))


def test_prune_keeps_the_recently_used_kernel_folders(tmp_path: Path) -> None:
    now = time.time()
    ages_h = {"0" * 16: 0.1, "1" * 16: 30, "2" * 16: 2, "3" * 16: 50, "4" * 16: 5, "5" * 16: 0.5, "6" * 16: 9}
    for digest, age in ages_h.items():
        folder = tmp_path / f"geomagnav-{digest}"
        folder.mkdir()
        (folder / "k.nbi").write_bytes(b"x")
        os.utime(folder, (now - 3600 * age, now - 3600 * age))
    other = tmp_path / "geomagnav-notadigest"  # not ours by name: never touched, however old
    other.mkdir()
    os.utime(other, (now - 1e7, now - 1e7))
    # by last use: 0 (0.1 h), 5 (0.5 h), 2, 4 kept as the 4 newest; of 6 (9 h), 1 (30 h), 3 (50 h) none in use
    removed = cache.prune_kernel_caches(tmp_path, keep=4, in_use_s=3600)
    assert sorted(p.name[-1] for p in removed) == ["1", "3", "6"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"geomagnav-{d * 16}" for d in "0245"] + ["geomagnav-notadigest"])
    # with keep=1, 5 (0.5 h) stays as in use and 2, 4 (2 h, 5 h) go
    assert sorted(p.name[-1] for p in cache.prune_kernel_caches(tmp_path, keep=1, in_use_s=3600)) == ["2", "4"]


def test_using_the_kernel_cache_marks_its_folder_and_prunes_the_others(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    saved = numba.config.CACHE_DIR
    old = time.time() - 86400
    for i in range(cache.KEEP_FOLDERS + 2):
        folder = tmp_path / f"geomagnav-{i:016x}"
        folder.mkdir()
        os.utime(folder, (old - i, old - i))
    try:
        path = cache.use_kernel_cache()
    finally:
        numba.config.CACHE_DIR = saved
    assert path.is_dir() and time.time() - path.stat().st_mtime < 600
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert kept == sorted([path.name] + [f"geomagnav-{i:016x}" for i in range(cache.KEEP_FOLDERS - 1)])
