"""Checkpoint files (geomagnav.agents.ppo_lstm.checkpoint): damaged ones are one-line errors naming the
file, never tracebacks or silently wrong weights; they are written with the mode of every result file."""

from __future__ import annotations

import os
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from geomagnav.agents.ppo_lstm import PPOLSTMTrainer
from geomagnav.agents.ppo_lstm.checkpoint import CHECKPOINT_FORMAT, read_checkpoint
from geomagnav.agents.ppo_lstm.toy_envs import PointNavEnv, toy_config

torch.set_num_threads(1)


class _Code:
    """Unpickling this would run ``os.getcwd`` (as a payload would run anything)."""

    def __reduce__(self) -> tuple[Callable[[], str], tuple[()]]:
        return os.getcwd, ()


def _member_offset(path: Path, suffix: str) -> int:
    """Byte offset in ``path`` of the data of the zip member whose name ends with ``suffix``."""
    with zipfile.ZipFile(path) as z:
        info = next(i for i in z.infolist() if i.filename.endswith(suffix))
    raw = path.read_bytes()
    name_len = int.from_bytes(raw[info.header_offset + 26:info.header_offset + 28], "little")
    extra_len = int.from_bytes(raw[info.header_offset + 28:info.header_offset + 30], "little")
    return info.header_offset + 30 + name_len + extra_len


def _flip(path: Path, offset: int) -> None:
    raw = bytearray(path.read_bytes())
    raw[offset] ^= 0x04
    path.write_bytes(bytes(raw))


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _dir(p: Path) -> None:
    p.unlink()
    p.mkdir()


DAMAGE: dict[str, Callable[[Path], None]] = {
    "truncated": _truncate,
    "empty": lambda p: p.write_bytes(b""),
    "pickle payload": lambda p: p.write_bytes(pickle.dumps(_Code())),
    "pickled code in a torch archive": lambda p: torch.save({"format": CHECKPOINT_FORMAT, "x": _Code()}, p),
    "missing key": lambda p: torch.save({"format": CHECKPOINT_FORMAT, "config": {}}, p),
    "not a checkpoint": lambda p: torch.save([1, 2, 3], p),
    "a directory in its place": _dir,
    "flipped bit in a tensor": lambda p: _flip(p, _member_offset(p, "/data/0") + 3),
    "flipped bit in the pickle": lambda p: _flip(p, _member_offset(p, "/data.pkl") + 40),
}


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tr = PPOLSTMTrainer(PointNavEnv(8, max_steps=20, seed=7), toy_config()).train(256)
    return tr.save_checkpoint(tmp_path_factory.mktemp("ck") / "checkpoint.pt")


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_checkpoint_is_a_one_line_error_naming_it(saved: Path, tmp_path: Path, damage: str) -> None:
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(saved.read_bytes())
    DAMAGE[damage](path)
    with pytest.raises(ValueError) as info:
        PPOLSTMTrainer.resume(path, PointNavEnv(8, max_steps=20, seed=7))
    message = str(info.value)
    assert str(path) in message and "\n" not in message, message


def test_an_intact_checkpoint_reads_back(saved: Path) -> None:
    ck = read_checkpoint(saved)
    assert ck["format"] == CHECKPOINT_FORMAT and ck["num_timesteps"] == 256


def test_checkpoints_have_the_mode_of_every_result_file(saved: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    assert saved.stat().st_mode & 0o777 == 0o666 & ~umask  # 0644 under umask 022, as the model cards
    assert not list(saved.parent.glob("*.tmp"))
