"""Fixtures of the experiments' tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from geomagnav.cli import main


@pytest.fixture(scope="session")
def run_2048(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished `geomagnav train --algo ppo-lstm --timesteps 2048` run (default options); tests copy it
    before they change it."""
    out = tmp_path_factory.mktemp("run") / "A"
    assert main(["train", "--algo", "ppo-lstm", "--timesteps", "2048", "--out", str(out)]) == 0
    return out
