"""The kernel cache follows the whole source: a changed constant in another module is compiled afresh."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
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
