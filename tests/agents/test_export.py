"""The ONNX export runs the same decisions as the NumPy/torch actor."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnxruntime as ort

from geomagnav.agents.loading import load_learned_navigator
from geomagnav.cli import main


def test_onnx_export_matches_the_navigator(tmp_path: Path) -> None:
    """The default is a noise-gated pair: one graph per member, each equal to that member's actor."""
    out = tmp_path / "ppo-lstm.onnx"
    assert main(["export", "--onnx", str(out)]) == 0
    pair = load_learned_navigator("ppo-lstm", None)
    for role in ("quiet", "noisy"):
        actor = getattr(pair, role).policy
        session = ort.InferenceSession(str(tmp_path / f"ppo-lstm-{role}.onnx"), providers=["CPUExecutionProvider"])
        rng = np.random.default_rng(0)
        n = 5
        h = c = np.zeros((1, n, 64), np.float32)
        state = None
        dim = actor.torch_agent.obs_dim  # the member's inputs (here 49); the estimator runs outside the graph
        for _ in range(10):
            x = (rng.normal(0, 1, (n, dim)) * 300 + [[20000, -1000, -22000] * 2 + [0] * (dim - 6)]).astype(np.float32)
            a_onnx, h, c = session.run(None, {"features": x, "h": h, "c": c})
            a_ref, state = actor.predict(x, state, None, deterministic=True)
            np.testing.assert_allclose(a_onnx, a_ref, atol=1e-5)


def test_export_refuses_a_missing_model(tmp_path: Path) -> None:
    assert main(["export", "--model", str(tmp_path / "none.json"), "--onnx", str(tmp_path / "x.onnx")]) == 2
