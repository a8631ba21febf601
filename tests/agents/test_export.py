"""The ONNX export runs the same decisions as the NumPy/torch actor."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
from pair_cards import write_pair_card

from geomagnav.agents.gated import NOISY, QUIET
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.cli import main
from geomagnav.envs import NavConfig, NavCore
from geomagnav.field import FieldGrid


def test_onnx_export_of_the_default_pair_flies_as_the_navigator(tmp_path: Path, grid: FieldGrid) -> None:
    """The default is a noise-gated pair: one graph of both members. Fed the navigator's own inputs and
    the gate's choice, it gives the navigator's actions along real episodes, noise-free and at 100 nT."""
    out = tmp_path / "ppo-lstm.onnx"
    assert main(["export", "--onnx", str(out)]) == 0
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    for noise in ("none", "100"):
        pair = load_learned_navigator("ppo-lstm", None)
        n = 6
        core = NavCore(n, NavConfig().replace(noise=noise), grid, autoreset=False)
        obs, state = core.reset(seed=2), None
        h = c = np.zeros((2, n, 64), np.float32)
        for t in range(30):
            action, state = pair.predict(obs, state, np.full(n, t == 0))
            # the inputs of the member that steers each vehicle (both compute the same ones while undecided)
            features = np.where((state.choice == NOISY)[:, None], state.noisy.inputs, state.quiet.inputs)
            a_onnx, h, c = session.run(None, {"features": features, "h": h, "c": c,
                                              "noisy": (state.choice == NOISY).astype(np.float32)})
            # onnxruntime's float32 kernels against the navigator's, the rounding carried in h, c over the steps
            np.testing.assert_allclose(a_onnx, action, atol=1e-5)
            obs, *_ = core.step(action)
        assert (state.choice == (NOISY if noise == "100" else QUIET)).all()


def test_onnx_export_of_one_model_matches_its_actor(tmp_path: Path) -> None:
    out = tmp_path / "m.onnx"
    (tmp_path / "m.onnx.tmp").mkdir()  # another writer's temporary file: each write has its own
    assert main(["export", "--model", "ppo-lstm-dagger-noise", "--onnx", str(out)]) == 0
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # the mode of every result file
    actor = load_learned_navigator("ppo-lstm", "ppo-lstm-dagger-noise").policy
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    n = 5
    h = c = np.zeros((1, n, 64), np.float32)
    state = None
    dim = actor.torch_agent.obs_dim  # 49 inputs; the estimator runs outside the graph
    for _ in range(10):
        x = (rng.normal(0, 1, (n, dim)) * 300 + [[20000, -1000, -22000] * 2 + [0] * (dim - 6)]).astype(np.float32)
        a_onnx, h, c = session.run(None, {"features": x, "h": h, "c": c})
        a_ref, state = actor.predict(x, state, None, deterministic=True)
        np.testing.assert_allclose(a_onnx, a_ref, atol=1e-5)  # float32 kernels of two runtimes, as above


def test_export_refuses_a_missing_model(tmp_path: Path) -> None:
    assert main(["export", "--model", str(tmp_path / "none.json"), "--onnx", str(tmp_path / "x.onnx")]) == 2


def test_pairs_that_are_not_one_graph_are_refused_in_one_line(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    """The strapdown default's members read different inputs (its quiet one adds its teacher's aim), and a
    third (parallel) member has no place in the pair's graph either; the members export alone."""
    assert main(["export", "--onnx", str(tmp_path / "s.onnx"), "--model", "ppo-lstm-strapdown"]) == 2
    err = capsys.readouterr().err
    assert "must share their inputs" in err and err.count("\n") == 1
    trio = write_pair_card(tmp_path, {"quiet": "ppo-lstm-strapdown-dagger", "noisy": "ppo-lstm-strapdown-noise",
                                      "parallel": "ppo-lstm-strapdown-kalman"}, lead="noisy", parallel_deg=5.0)
    assert main(["export", "--onnx", str(tmp_path / "t.onnx"), "--model", str(trio)]) == 2
    err = capsys.readouterr().err
    assert "third (parallel) member" in err and err.count("\n") == 1
    assert not (tmp_path / "s.onnx").exists() and not (tmp_path / "t.onnx").exists()
    assert main(["export", "--onnx", str(tmp_path / "k.onnx"), "--model", "ppo-lstm-strapdown-kalman"]) == 0
