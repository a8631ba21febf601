"""`geomagnav sweep` (experiments.tune.sweep): the mean and its Student-t interval, a tiny real sweep."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from geomagnav.cli import main
from geomagnav.experiments.tune.sweep import mean_ci

#: A tiny real budget: one update per trial, a few held-out tasks.
TINY = ["--timesteps", "2048", "--eval-tasks", "8", "--heartbeat", "2"]


def test_mean_ci_matches_a_hand_computed_example() -> None:
    # SR of 4 seeds: 0.50, 0.60, 0.70, 0.80. mean 0.65; s^2 = (0.0225+0.0025+0.0025+0.0225)/3 = 0.05/3,
    # s = 0.129099; t_{0.975, 3} = 3.182446; half width = 3.182446 * 0.129099 / 2 = 0.205426.
    ci = mean_ci([0.5, 0.6, 0.7, 0.8])
    assert ci["n"] == 4 and math.isclose(ci["mean"], 0.65)
    assert math.isclose(ci["std"], 0.129099, abs_tol=1e-6)
    assert math.isclose(ci["half_width"], 0.205426, abs_tol=1e-6)
    assert math.isclose(ci["ci"][0], 0.444574, abs_tol=1e-6) and math.isclose(ci["ci"][1], 0.855426, abs_tol=1e-6)
    one = mean_ci([0.3])
    assert one["mean"] == 0.3 and one["ci"] is None


def test_a_tiny_real_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep.json"
    assert main(["sweep", "--algo", "ppo-lstm", "--seeds", "2", "--storage", f"sqlite:///{tmp_path / 'o.db'}",
                 "--out", str(tmp_path / "runs"), "--json", str(out), *TINY]) == 0
    result = json.loads(out.read_text())
    assert [r["seed"] for r in result["runs"]] == [0, 1] and result["done"]
    srs = [r["sr"] for r in result["runs"]]
    assert result["sr"]["n"] == 2 and math.isclose(result["sr"]["mean"], sum(srs) / 2)
    assert result["sr"] == mean_ci(srs)
    assert "SR " in capsys.readouterr().out
