"""Training for the heading reference: its input kind reads the observed heading, its card records the error."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from geomagnav.cli import main


def test_a_model_trained_with_a_heading_reference_records_it_and_flies_only_with_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["train", "--algo", "ppo-lstm", "--timesteps", "2048", "--sensor", "heading-ref",
                 "--heading-error", "0.3", "--inputs", "estimator-uncertainty-heading", "--out", str(out)]) == 0
    card = json.loads((out / "ppo-lstm.json").read_text())
    assert card["inputs"] == "estimator-uncertainty-heading"
    assert (card["env"]["sensor"], card["env"]["heading_error_deg"]) == ("heading-ref", 0.3)
    model = str(out / "ppo-lstm.json")
    assert main(["evaluate", "--agent", "ppo-lstm", "--model", model, "--sensor", "heading-ref",
                 "--heading-error", "0.3", "--tasks", "2", "--max-steps", "10"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--agent", "ppo-lstm", "--model", model, "--tasks", "2"]) == 2  # ned: no heading
    err = capsys.readouterr().err
    assert "trained with the heading-ref sensor, not ned" in err and err.count("\n") == 1


def test_inputs_that_read_the_heading_need_a_heading_reference(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--algo", "ppo-lstm", "--timesteps", "2048", "--inputs", "estimator-uncertainty-heading",
                 "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "policy inputs 'estimator-uncertainty-heading' read the heading-ref sensor, not ned" in err
    assert not (tmp_path / "run").exists()
