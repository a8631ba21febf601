"""Atomic writes replace only regular files (or create new ones); output paths are checked before work."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from geomagnav.atomic import OutputPathError, check_output, check_output_dir, write_text_atomic


def _device(tmp: Path) -> Path:
    path = tmp / "null"
    try:
        os.mknod(path, 0o666 | 0o020000, os.makedev(1, 3))  # the same device as /dev/null
    except PermissionError:
        pytest.skip("making a device node needs CAP_MKNOD")
    return path


def _fifo(tmp: Path) -> Path:
    os.mkfifo(tmp / "fifo")
    return tmp / "fifo"


def _directory(tmp: Path) -> Path:
    (tmp / "dir").mkdir()
    return tmp / "dir"


def _link_to_directory(tmp: Path) -> Path:
    (tmp / "link").symlink_to(_directory(tmp))
    return tmp / "link"


def _dangling_link(tmp: Path) -> Path:
    (tmp / "link").symlink_to(tmp / "nowhere")
    return tmp / "link"


NOT_REGULAR: dict[str, Callable[[Path], Path]] = {
    "device": _device, "fifo": _fifo, "directory": _directory, "link to a directory": _link_to_directory,
    "dangling link": _dangling_link,
}


def _state(tmp: Path) -> dict[str, tuple[str, int]]:
    return {str(p.relative_to(tmp)): (oct(os.lstat(p).st_mode), os.lstat(p).st_size) for p in tmp.rglob("*")}


@pytest.mark.parametrize("kind", NOT_REGULAR)
def test_write_atomic_refuses_anything_but_a_regular_file(kind: str, tmp_path: Path) -> None:
    path = NOT_REGULAR[kind](tmp_path)
    before = _state(tmp_path)
    with pytest.raises(OutputPathError, match=r"regular file|does not exist"):
        write_text_atomic(path, "x")
    with pytest.raises(OutputPathError):
        check_output(path)
    assert _state(tmp_path) == before  # the device / fifo / folder is still there, no temporary left


def test_write_atomic_writes_through_a_symlink_to_a_regular_file(tmp_path: Path) -> None:
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text_atomic(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real.json"]


def test_write_atomic_creates_and_replaces_regular_files(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b.json"
    write_text_atomic(path, "1")
    write_text_atomic(path, "2")
    assert path.read_text() == "2"


def test_check_output_refuses_a_path_under_a_file(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    for path in (tmp_path / "file" / "x.json", tmp_path / "file" / "deeper" / "x.json"):
        with pytest.raises(OutputPathError, match="under"):
            check_output(path)
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        check_output_dir(tmp_path / "file")
    with pytest.raises(OutputPathError, match="under"):
        check_output_dir(tmp_path / "file" / "run")


def test_check_output_refuses_an_input_also_through_a_symlink(tmp_path: Path) -> None:
    source = tmp_path / "tasks.json"
    source.write_text("{}")
    (tmp_path / "alias.json").symlink_to(source)
    for path in (source, tmp_path / "alias.json", tmp_path / "." / "tasks.json"):
        with pytest.raises(OutputPathError, match="also an input"):
            check_output(path, inputs=[source])
    assert check_output(tmp_path / "other.json", inputs=[source]) == tmp_path / "other.json"


UNWRITABLE = """
import os, sys
from geomagnav.atomic import OutputPathError, check_output, check_output_dir
if os.geteuid() == 0:  # as root every folder is writable: check as nobody
    os.setgid(65534)
    os.setuid(65534)
folder = sys.argv[1]
for check, path in ((check_output, folder + "/x.json"), (check_output, folder + "/new/x.json"),
                    (check_output_dir, folder + "/run"), (check_output_dir, folder)):
    try:
        check(path)
    except OutputPathError as exc:
        print("refused:", exc)
"""


def test_check_output_refuses_an_unwritable_folder() -> None:
    """In a subprocess that drops root (as root every folder is writable) and imports geomagnav.atomic
    and gymnasium, in a folder outside pytest's private (0700) tmp tree."""
    import shutil
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="geomagnav-ro-"))
    try:
        base.chmod(0o755)
        folder = base / "ro"
        folder.mkdir()
        folder.chmod(0o555)
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}

        out = subprocess.run([sys.executable, "-c", UNWRITABLE, str(folder)], env=env, capture_output=True,
                             text=True, cwd="/", check=True).stdout.splitlines()
    finally:
        shutil.rmtree(base)
    assert len(out) == 4 and all("not writable" in line for line in out), out
