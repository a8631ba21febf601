"""The kernel cache follows the whole source, survives damaged files, and is used only while it is private."""

from __future__ import annotations

import importlib.util
import os
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import numba
import numpy as np
import pytest
from numba.core import caching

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


# ---------------------------------------------------------------------- damaged and unsafe kernel caches
_KERNEL_RUN = ("import numba, numpy as np\n"
               "from geomagnav.inputs import tracker\n"
               "state = tracker.empty_track(1)\n"
               "tracker.track(state, np.ones((1, 2)), np.zeros((1, 2)), np.ones(1, dtype=bool))\n"
               "print(numba.config.CACHE_DIR)\n")


def _run_kernel(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """A fresh process that imports geomagnav and runs one kernel, printing the kernel folder it used."""
    return subprocess.run([sys.executable, "-c", _KERNEL_RUN], env=env, capture_output=True, text=True)


def _damage(path: Path, how: str) -> None:
    raw = path.read_bytes()
    if how == "empty":
        path.write_bytes(b"")
    elif how == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif how == "garbage":
        path.write_bytes(b"\x80\x05not a pickle at all" * 7)
    else:
        path.unlink()
        path.mkdir()


@pytest.mark.parametrize(("suffix", "how"), [(".nbi", "empty"), (".nbi", "truncated"), (".nbi", "garbage"),
                                             (".nbi", "a folder"), (".nbc", "truncated"), (".nbc", "garbage"),
                                             (".nbc", "a folder")])
def test_a_damaged_kernel_cache_is_discarded_and_the_kernel_recompiled(tmp_path: Path, suffix: str,
                                                                        how: str) -> None:
    """numba let ``EOFError: Ran out of input`` / ``UnpicklingError`` through on every run until the folder
    was deleted by hand."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONWARNINGS": "error"}
    for _ in range(3):  # again if the source (so the folder) changed under the test: the damage went unread
        first = _run_kernel(env)
        assert first.returncode == 0, first.stderr
        folder = Path(first.stdout.strip())
        files = list(folder.rglob(f"tracker.track_kernel-*{suffix}"))
        assert files
        for path in files:
            _damage(path, how)
        runs = [_run_kernel(env) for _ in range(2)]  # the damaged run recompiles and caches; the next is fine too
        for run in runs:
            assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
        if all(Path(run.stdout.strip()) == folder for run in runs):
            break
    assert all(Path(run.stdout.strip()) == folder for run in runs)
    assert all(path.is_file() for path in files)
    index = next(folder.rglob("tracker.track_kernel-*.nbi"))
    assert not cache.discard_damaged_entries(folder) and index.is_file()


def test_a_kernel_folder_others_can_write_is_not_used(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    for _ in range(3):  # again if the source (so the folder) changed under the test
        shared = tmp_path / f"geomagnav-{cache.source_digest()}"
        shared.mkdir(exist_ok=True)
        shared.chmod(0o777)
        run = _run_kernel(env)
        assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
        used = Path(run.stdout.strip())
        if str(shared) in run.stderr:
            break
    assert used != shared and not any(shared.iterdir())  # nothing compiled into it, nothing read from it
    warned = [line for line in run.stderr.splitlines() if "KernelCacheWarning" in line]
    assert len(warned) == 1 and "writable by group or others (mode 0777)" in warned[0]
    assert not used.exists()  # the private stand-in is deleted at exit


def test_use_kernel_cache_bypasses_unsafe_folders_and_makes_new_ones_private(tmp_path: Path,
                                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    saved, umask = numba.config.CACHE_DIR, os.umask(0)
    try:
        path = cache.use_kernel_cache()  # created under umask 0: still 0700
        assert path == cache.kernel_cache_dir() and stat.S_IMODE(path.stat().st_mode) == 0o700
        for mode in (0o770, 0o757):
            path.chmod(mode)
            with pytest.warns(cache.KernelCacheWarning, match=f"writable by group or others \\(mode 0{mode:o}\\)"):
                fresh = cache.use_kernel_cache()
            assert fresh != path and numba.config.CACHE_DIR == str(fresh)
            assert stat.S_IMODE(fresh.stat().st_mode) == 0o700 and fresh.stat().st_uid == os.getuid()
        path.rmdir()
        path.write_text("")
        with pytest.warns(cache.KernelCacheWarning, match="is not a folder"):
            assert cache.use_kernel_cache() != path
    finally:
        os.umask(umask)
        numba.config.CACHE_DIR = saved


def test_without_any_private_folder_the_kernels_are_not_cached(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(cache, "_UNCACHED", set())

    def no_temporary_folder(prefix: str) -> str:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(cache.tempfile, "mkdtemp", no_temporary_folder)
    folder = cache.kernel_cache_dir()
    folder.mkdir(mode=0o777)
    folder.chmod(0o777)
    saved = numba.config.CACHE_DIR
    try:
        with pytest.warns(cache.KernelCacheWarning, match="no temporary folder can be made .*: kernels are not cached"):
            assert cache.use_kernel_cache() == folder
        assert numba.config.CACHE_DIR == saved and cache._UNCACHED == {"geomagnav"}
    finally:
        numba.config.CACHE_DIR = saved

    # what the guard reads of a numba cache: its folder and its function's module
    ours = SimpleNamespace(cache_path=str(folder / "sub"), _py_func=SimpleNamespace(__module__="geomagnav.inputs"))
    theirs = SimpleNamespace(cache_path=str(folder / "sub"), _py_func=SimpleNamespace(__module__="elsewhere.kern"))
    assert caching.Cache.load_overload(ours, (), None) is None  # not read: never reaches numba's loader
    assert caching.Cache.save_overload(ours, (), None) is None
    assert cache._uncached(ours) and not cache._uncached(theirs)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="needs root to give a folder away")
def test_a_kernel_folder_of_another_user_is_not_used(tmp_path: Path) -> None:
    folder = tmp_path / "geomagnav-0123456789abcdef"
    folder.mkdir(mode=0o700)
    assert cache.folder_problem(folder) is None
    os.chown(folder, 65534, -1)
    assert cache.folder_problem(folder) == "owned by another user (uid 65534)"


def _index_file(folder: Path, name: str) -> caching.IndexDataCacheFile:
    """numba's own index and data writer for a kernel ``name`` in ``folder``: one entry saved."""
    files = caching.IndexDataCacheFile(str(folder), name, source_stamp=(1.0, 2))
    files.save(("sig", "arch"), ("payload", b"\x00" * 64))
    return files


def test_discard_damaged_entries_removes_what_numba_cannot_load_and_keeps_the_rest(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    for name in ("good", "empty", "truncated", "garbage", "a folder", "other numba"):
        _index_file(tmp_path / "sub", f"{name}-1.py311")
    sub = tmp_path / "sub"
    _damage(sub / "empty-1.py311.nbi", "empty")
    _damage(sub / "truncated-1.py311.nbi", "truncated")
    _damage(sub / "garbage-1.py311.nbi", "garbage")
    _damage(sub / "a folder-1.py311.1.nbc", "a folder")
    (sub / "a folder-1.py311.1.nbc" / "inside").write_text("")
    raw = (sub / "other numba-1.py311.nbi").read_bytes()
    (sub / "other numba-1.py311.nbi").write_bytes(raw.replace(numba.__version__.encode(), b"0.00.0", 1))
    removed = cache.discard_damaged_entries(tmp_path)
    assert sorted(p.name for p in removed) == ["a folder-1.py311.1.nbc", "empty-1.py311.nbi", "garbage-1.py311.nbi",
                                               "other numba-1.py311.nbi", "truncated-1.py311.nbi"]
    assert not any(p.exists() for p in removed)
    assert _index_file(tmp_path / "sub", "good-1.py311").load(("sig", "arch")) == ("payload", b"\x00" * 64)
    assert (sub / "good-1.py311.nbi").is_file() and (sub / "garbage-1.py311.1.nbc").is_file()


def test_a_failing_load_from_a_kernel_folder_compiles_afresh_and_elsewhere_is_numbas(tmp_path: Path) -> None:
    """The guard on numba's loads: inside a geomagnav kernel folder an index damaged after import (so after
    the check) is deleted and the load reports a miss; in any other folder numba's own error stands."""
    (tmp_path / "kmod.py").write_text("def f(x):\n    return x\n")
    spec = importlib.util.spec_from_file_location("kmod", tmp_path / "kmod.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    target = numba.core.registry.cpu_target.target_context
    saved = numba.config.CACHE_DIR
    try:
        for folder, guarded in ((tmp_path / "geomagnav-ours", True), (tmp_path / "someone-else", False)):
            numba.config.CACHE_DIR = str(folder)
            if guarded:
                cache._GUARDED.add(str(folder))
            function_cache = caching.FunctionCache(module.f)
            index = Path(function_cache._cache_file._index_path)
            index.write_bytes(b"")
            if guarded:
                assert function_cache.load_overload((numba.int64,), target) is None
                assert not index.exists()
            else:
                with pytest.raises(EOFError):
                    function_cache.load_overload((numba.int64,), target)
                assert index.exists()
    finally:
        numba.config.CACHE_DIR = saved
        cache._GUARDED.discard(str(tmp_path / "geomagnav-ours"))
