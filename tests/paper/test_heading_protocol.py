"""The heading-reference protocol (reproduce --heading) on a few tasks: rows, table, figure, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from geomagnav.cli import main
from geomagnav.paper import heading
from geomagnav.paper.heading import heading_markdown, plot_heading, run_heading


def test_rows_cover_every_navigator_noise_and_error_on_the_same_tasks(tmp_path: Path) -> None:
    rows = run_heading(tasks=4, navigators=("mpsc", "filter-oracle"), errors_deg=(0.0, 1.0), noises=("none",))
    assert [(r.agent, r.noise, r.error_deg) for r in rows] == [
        ("mpsc", "none", 0.0), ("filter-oracle", "none", 0.0), ("mpsc", "none", 1.0), ("filter-oracle", "none", 1.0)]
    oracle = [r for r in rows if r.agent == "filter-oracle"]
    # privileged, it reads through the error: the same arrivals, paths within float32 rounding of the reading
    assert oracle[0].sr == oracle[1].sr and oracle[0].spl == pytest.approx(oracle[1].spl, abs=0.01)
    for r in rows:
        assert r.n_tasks == 4 and r.sr_ci[0] <= r.sr <= r.sr_ci[1]
    table = heading_markdown(rows)
    assert "| navigator | 0° | 1° |" in table and "### noise none" in table and "`filter-oracle`" in table
    assert plot_heading(rows, tmp_path / "h.png").stat().st_size > 10_000


def test_reproduce_heading_writes_the_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(heading, "run_heading", lambda tasks, seed, on_row=None: run_heading(
        tasks, seed, navigators=("mpsc",), errors_deg=(0.0, 0.3), noises=("none", "100"), on_row=on_row))
    assert main(["reproduce", "--heading", "--tasks", "2", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "HEADING.md").read_text()
    assert "Written by `geomagnav reproduce --heading --tasks 2`" in report and "![heading error]" in report
    rows = json.loads((tmp_path / "heading.json").read_text())
    assert {(r["noise"], r["heading_error_deg"]) for r in rows} == {("none", 0.0), ("none", 0.3), ("100", 0.0),
                                                                     ("100", 0.3)}
    assert all(r["sensor"] == "heading-ref" for r in rows)
    assert main(["reproduce", "--heading", "--world", "--out", str(tmp_path / "x")]) == 2
    assert "three protocols; run them one at a time" in capsys.readouterr().err
