"""Reading the files a user hands in (task files, model cards, configs) without hanging or crashing.

``open(path).read()`` on ``/dev/zero`` never returns and a JSON document of 100,000 nested brackets
overflows the parser's recursion; both must end as a one-line ValueError naming the file instead.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

MiB = 1 << 20


def read_input(path: str | Path, what: str, max_bytes: int) -> str:
    """The text of ``path`` (UTF-8), at most ``max_bytes`` long.

    Raises FileNotFoundError when it is missing and ValueError (naming ``what`` and the path) when
    it is a directory or a device, longer than ``max_bytes`` or not UTF-8 text. A fifo is read, up to
    the limit, so ``--tasks-file <(...)`` works.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} {path} not found") from None
    except OSError as exc:
        raise ValueError(f"{what} {path} cannot be read: {exc.strerror}") from None
    if stat.S_ISDIR(mode):
        raise ValueError(f"{what} {path} is a directory, not a file")
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) or stat.S_ISSOCK(mode):
        raise ValueError(f"{what} {path} is a device or socket, not a file")
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ValueError(f"{what} {path} cannot be read: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise ValueError(f"{what} {path} is larger than {max_bytes / MiB:g} MiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{what} {path} is not UTF-8 text") from None


def parse_json(text: str, what: str) -> Any:
    """``json.loads(text)``; ValueError (a ``json.JSONDecodeError`` or one naming ``what``) when the
    text is not JSON or nested too deeply for the parser."""
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError(f"{what} is nested too deeply to be parsed") from None
