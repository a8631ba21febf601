"""The heading-reference protocol (reproduce --heading) on a few tasks: rows, table, figure, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geomagnav.cli import main
from geomagnav.envs import NavConfig
from geomagnav.envs.sensor import body_from_ned
from geomagnav.envs.sensor.heading_reference import DRIFT_FRACTION
from geomagnav.envs.tasks import TaskSampler
from geomagnav.field import FieldGrid
from geomagnav.paper import heading
from geomagnav.paper.heading import heading_markdown, matched_point_share, plot_heading, run_heading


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
    written = json.loads((tmp_path / "heading.json").read_text())
    rows = written["rows"]
    assert {(r["noise"], r["heading_error_deg"]) for r in rows} == {("none", 0.0), ("none", 0.3), ("100", 0.0),
                                                                     ("100", 0.3)}
    assert all(r["sensor"] == "heading-ref" for r in rows)
    assert written["matched_point_share"]["0"] == 1.0 and "| matched point passes, % | 100.0 |" in report
    assert main(["reproduce", "--heading", "--world", "--out", str(tmp_path / "x")]) == 2
    assert "three protocols; run them one at a time" in capsys.readouterr().err


def test_matched_point_share_equals_a_monte_carlo_of_the_success_test(grid: FieldGrid) -> None:
    """The quadrature against 20,000 drawn errors per task, the matched field turned by body_from_ned and eq. (6)
    written out: tolerance 0.01, ~3 Monte Carlo standard errors of a share near 0.1 (√(0.09 / 20000) per task,
    averaged over 30 tasks, is far smaller; 0.01 also covers the quadrature's ±6σ grid)."""
    cfg = NavConfig()
    starts, targets = TaskSampler(grid, *cfg.task_km).sample(np.random.default_rng(5), 30)
    b0, bt = grid.values(*starts.T), grid.values(*targets.T)
    inv_d = 1 / np.maximum(np.abs(bt - b0), cfg.denominator_floor_nT)
    rng = np.random.default_rng(0)
    for error in (0.01, 0.1):
        eps = rng.normal(0.0, np.radians(error) * np.hypot(1, DRIFT_FRACTION), 20_000)
        passes = [np.mean(np.linalg.norm((t - body_from_ned(np.tile(t, (len(eps), 1)), eps)) * w, axis=1) < cfg.zeta)
                  for t, w in zip(bt, inv_d, strict=True)]
        assert matched_point_share(grid, 30, 5, (error,))[error] == pytest.approx(np.mean(passes), abs=0.01)
    shares = matched_point_share(grid, 30, 5, (0.0, 0.03, 0.3, 3.0))
    assert shares[0.0] == 1.0 and shares[0.03] > shares[0.3] > shares[3.0]
