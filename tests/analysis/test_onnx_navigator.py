"""The ONNX-navigator check on a few short flights: its open-loop parity and its timing run."""

from __future__ import annotations

from pathlib import Path

from analysis.onnx_navigator import PARITY_ATOL, decision_time_us, open_loop
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.agents.onnx import export_navigator_onnx
from geomagnav.agents.onnx.runtime import OnnxNavigator
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import random_tasks
from geomagnav.field import FieldGrid


def test_open_loop_parity_and_timing_on_short_flights(tmp_path: Path, grid: FieldGrid) -> None:
    python = load_learned_navigator("ppo-lstm", None)
    path, _ = export_navigator_onnx(python, tmp_path / "nav.onnx")
    graph = OnnxNavigator(path)
    config = NavConfig(grid=grid.spec, max_steps=15).replace(noise="100")
    parity = open_loop(python, graph, random_tasks(grid, 3, seed=0), config, grid, seed=0)
    assert parity["episodes_off"] == 0 and parity["choices_off"] == 0
    assert 0.0 < parity["max_action_diff"] < PARITY_ATOL  # two runtimes' float32 policies: close, not bit for bit
    assert len(parity["observations"]) == 15
    assert decision_time_us(graph, parity["observations"], 4, repeats=3) > 0.0
