"""Checkpoint files: ``torch.save`` archives that load with ``torch.load(weights_only=True)`` (no
pickled code runs), written atomically and checked on reading.

Reading a damaged file (empty, truncated, not a zip archive, a pickle payload, flipped bits, a
missing key, a directory in its place) raises ``ValueError`` with one line naming the file. torch
does not verify the zip members' CRC-32 when it loads, so flipped bits in a tensor would load
silently; :func:`read_checkpoint` checks every member's CRC first (``zipfile.ZipFile.testzip``).
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from geomagnav.atomic import write_atomic

from .records import EpisodeRecord

CHECKPOINT_FORMAT = "geomagnav.ppo_lstm.checkpoint/1"
CHECKPOINT_NAME = "checkpoint.pt"
#: Keys every PPO-LSTM checkpoint holds.
CHECKPOINT_KEYS = ("format", "config", "obs_dim", "act_dim", "policy", "optimizer", "obs_rms", "rng",
                   "num_timesteps", "num_updates", "num_episodes", "timings", "episodes", "update_history",
                   "rollout", "env_state")


def to_safe(obj: Any) -> Any:
    """Make ``obj`` loadable with ``torch.load(weights_only=True)``: NumPy -> tensors (marked)."""
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: to_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_safe(v) for v in obj)
    return obj


def from_safe(obj: Any) -> Any:
    """Inverse of :func:`to_safe`."""
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy().copy()
        return {k: from_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(from_safe(v) for v in obj)
    return obj


def episodes_to_columns(episodes: list[EpisodeRecord]) -> dict[str, torch.Tensor]:
    """The learning curve as five tensors (compact, weights_only-loadable)."""
    return {"timestep": torch.tensor([e.timestep for e in episodes], dtype=torch.int64),
            "env_index": torch.tensor([e.env_index for e in episodes], dtype=torch.int64),
            "success": torch.tensor([e.success for e in episodes], dtype=torch.bool),
            "episode_return": torch.tensor([e.episode_return for e in episodes], dtype=torch.float64),
            "episode_length": torch.tensor([e.episode_length for e in episodes], dtype=torch.int64)}


def episodes_from_columns(cols: dict[str, torch.Tensor]) -> list[EpisodeRecord]:
    """Inverse of :func:`episodes_to_columns`."""
    lists = {k: v.tolist() for k, v in cols.items()}
    return [EpisodeRecord(*row) for row in zip(lists["timestep"], lists["env_index"], lists["success"],
                                                lists["episode_return"], lists["episode_length"], strict=True)]


def write_checkpoint(obj: Any, path: str | Path) -> Path:
    """``torch.save(obj)`` to ``path`` through :func:`geomagnav.atomic.write_atomic` (fsync, rename)."""
    path = Path(path)
    # serialized in memory first: torch.save on a file reports a full disk as its own RuntimeError, naming
    # no file; a plain write of the bytes fails with the OSError that write_atomic reports in one line
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    write_atomic(path, lambda fh: fh.write(buffer.getbuffer()))
    return path


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def read_checkpoint(path: str | Path, fmt: str | None = CHECKPOINT_FORMAT,
                    keys: Iterable[str] = CHECKPOINT_KEYS) -> dict[str, Any]:
    """Load a checkpoint written by :func:`write_checkpoint`, checked: it must be a regular file, an
    intact zip archive (every member's CRC), load with ``weights_only``, be a dict of format ``fmt``
    (None: any) and hold ``keys``. Anything else is a ``ValueError`` naming ``path``."""
    path = Path(path)

    def bad(why: str) -> ValueError:
        return ValueError(f"checkpoint {path} is unusable: {why}")

    if path.is_dir():
        raise bad("a directory, not a file")
    if not path.is_file():
        raise bad("not a regular file" if path.exists() else "no such file")
    if path.stat().st_size == 0:
        raise bad("the file is empty")
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise bad(f"not an intact torch archive ({_first_line(exc)})") from None
    if damaged is not None:
        raise bad(f"its member {damaged} fails its CRC check (the file is damaged)")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError... on damaged data
        raise bad(f"torch cannot load it ({_first_line(exc)})") from None
    if not isinstance(ck, dict):
        raise bad(f"it holds a {type(ck).__name__}, not a checkpoint's dict")
    if fmt is not None and ck.get("format") != fmt:
        raise bad(f"not a {fmt} file (format {ck.get('format')!r})")
    missing = [k for k in keys if k not in ck]
    if missing:
        raise bad(f"missing key {missing[0]!r}")
    return ck


def restore_error(path: str | Path, exc: BaseException) -> ValueError:
    """The one-line error of a checkpoint that loaded but whose contents do not fit together."""
    return ValueError(f"checkpoint {path} is unusable: its contents do not fit ({type(exc).__name__}: "
                      f"{_first_line(exc)})")
