"""Two evaluations paired task by task: the SPL terms and their difference by hand, and a refusal of unpaired ones."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from analysis.compare_runs import load_tasks, main


def _result(path: Path, runs: list[tuple[bool, float, float]]) -> None:
    """An evaluate --json result of tasks (success, straight km, path km), task k from (k, 0) to (k, 1)."""
    episodes = [{"start": [float(k), 0.0], "target": [float(k), 1.0], "success": ok, "straight_km": straight,
                 "path_km": flown} for k, (ok, straight, flown) in enumerate(runs)]
    path.write_text(json.dumps({"episodes": episodes}))


def test_spl_terms_and_the_paired_difference_by_hand(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _result(tmp_path / "a" / "r.json", [(True, 100.0, 200.0), (True, 300.0, 300.0), (False, 100.0, 50.0)])
    _result(tmp_path / "b" / "r.json", [(True, 100.0, 100.0), (True, 300.0, 600.0), (True, 100.0, 400.0)])
    a = load_tasks(tmp_path / "a" / "r.json")
    assert a.spl.tolist() == pytest.approx([0.5, 1.0, 0.0], abs=1e-12)  # l / max(p, l), 0 where it did not arrive
    main([str(tmp_path / "a"), str(tmp_path / "b")])
    out = capsys.readouterr().out
    # A: SR 2/3, SPL (0.5 + 1 + 0) / 3 = 50 %; B: SR 1, SPL (1 + 0.5 + 0.25) / 3 = 58.3 %; A − B = −8.3 points
    assert "| r | 3 | 66.7 / 50.0 | 100.0 / 58.3 | -8.3 [" in out
    assert "| **pooled** | 3 |" in out


def test_results_of_other_tasks_are_refused_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _result(tmp_path / "a" / "r.json", [(True, 100.0, 200.0)])
    _result(tmp_path / "b" / "r.json", [(True, 100.0, 200.0), (True, 50.0, 60.0)])
    with pytest.raises(SystemExit, match="not of the same tasks"):
        main([str(tmp_path / "a"), str(tmp_path / "b")])
