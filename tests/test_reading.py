"""Reading user files: devices and oversized files refused at once, deep nesting a clear error."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from geomagnav.reading import parse_json, read_input


def test_a_device_is_refused_without_reading_it() -> None:
    with pytest.raises(ValueError, match="task file /dev/zero is a device or socket, not a file"):
        read_input("/dev/zero", "task file", 1 << 20)


def test_a_directory_a_missing_file_and_binary_data_are_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="is a directory"):
        read_input(tmp_path, "config", 100)
    with pytest.raises(FileNotFoundError, match=r"config .*missing\.yaml not found"):
        read_input(tmp_path / "missing.yaml", "config", 100)
    (tmp_path / "bin").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="is not UTF-8 text"):
        read_input(tmp_path / "bin", "config", 100)


def test_the_size_limit_is_exact(tmp_path: Path) -> None:
    path = tmp_path / "f.json"
    path.write_text("x" * 100)
    assert read_input(path, "task file", 100) == "x" * 100
    with pytest.raises(ValueError, match="larger than"):
        read_input(path, "task file", 99)


def test_a_fifo_is_read_up_to_the_limit(tmp_path: Path) -> None:
    """``--tasks-file <(cat tasks.json)`` hands in a pipe: it is read, and a pipe that never ends stops
    at the limit."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)

    def feed(data: bytes) -> None:
        with open(fifo, "wb") as fh:
            try:
                fh.write(data)
            except BrokenPipeError:  # the reader stopped at its limit
                pass

    writer = threading.Thread(target=feed, args=(b'{"tasks": []}',))
    writer.start()
    assert read_input(fifo, "task file", 1000) == '{"tasks": []}'
    writer.join()
    writer = threading.Thread(target=feed, args=(b"[" * 5000,))
    writer.start()
    with pytest.raises(ValueError, match="larger than"):
        read_input(fifo, "task file", 1000)
    writer.join()


def test_deep_nesting_is_a_value_error_not_a_recursion_error() -> None:
    with pytest.raises(ValueError, match=r"task file t\.json is nested too deeply"):
        parse_json("[" * 100_000 + "]" * 100_000, "task file t.json")
    assert parse_json("[[1]]", "x") == [[1]]
