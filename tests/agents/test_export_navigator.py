"""The whole navigator as one ONNX graph (:mod:`geomagnav.agents.onnx`): its torch step against the numba
kernels, the exported graph in onnxruntime against the Python navigator, and ``geomagnav export``.

Along real episodes of the three sensors, noise-free and at 100 nT, with episodes that begin mid-batch (vehicles
restarted at ``RESTART_AT``) and the ill-conditioned first steps of every fit.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from geomagnav.agents.gated import NoiseGatedNavigator
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.agents.onnx.estimator import LONG_FIT_SLICE, residual_rms
from geomagnav.agents.onnx.kinds import kind_step
from geomagnav.agents.onnx.runtime import OnnxNavigator
from geomagnav.cli import main
from geomagnav.envs import NavConfig, NavCore
from geomagnav.field import FieldGrid
from geomagnav.inputs import estimator as est
from geomagnav.inputs.kinds import InputKind, InputOptions, InputState, input_kind

RESTART_AT, RESTARTED = 25, (1, 4)
"""The step at which the vehicles ``RESTARTED`` begin a new episode while the others fly on."""
FEATURE_RTOL, FEATURE_ATOL = 1e-6, 1e-8
"""Feature parity, relative with an absolute floor for the features near 0 (cos, sin). Both sides are float64:
the fits' moments subtract products of positions of hundreds of km and readings of ~2e4 nT (Σw p b / Σw − p̄ b̄),
and the solves amplify that rounding (~1e-16) by the fit's conditioning. Measured along these episodes: at most
2e-9 absolute (NED; 6e-11 to 2e-10 at 100 nT), but 2.7e-6 absolute, 3e-7 relative, in the strapdown noise-free
flights' log σ of an error ellipse ~9,500 km long (a target estimate some 10⁴ spreads from the fit's centroid,
where the Mahalanobis term is ~1e8). The relative bound is 3× that worst case, ~8 float32 units: the policy's
float32 inputs agree to a few units at the worst, bit for bit almost everywhere."""
RMS_ATOL = 1e-4
"""The gate's statistic (nT): a variance left over as var_b − explained, both up to ~1e6 nT² (the readings'
spread over the fit), so float64 rounding leaves ~1e-10 nT² in it, ~1e-5 nT in its square root where the
residual is nil (a straight track's first readings: measured up to 3e-7 nT there); the gate's thresholds are
3–30 nT."""
ACTION_ATOL = 1e-5
"""Action parity, as the policy-only graph's test (``test_export.py``): onnxruntime's float32 LSTM and MLP
against the navigator's numba / NumPy float32 ones, the rounding carried in h, c over the steps (measured
≤ 6e-7 along these episodes)."""

INF = float("inf")
KINDS = [("ned", "estimator-uncertainty", 0.1, INF), ("ned", "estimator-uncertainty", 1.0, INF),
         ("ned", "estimator-features", 0.1, INF), ("ned", "navigator-features", 0.1, INF),
         ("ned", "ned-world", 0.1, INF), ("heading-ref", "estimator-uncertainty-heading", 0.1, INF),
         ("heading-ref", "ned-world-heading", 0.1, INF), ("strapdown", "strapdown-world", 0.1, INF),
         ("strapdown", "strapdown-kalman", 0.1, INF), ("strapdown", "strapdown-kalman", 0.1, 100.0)]
"""(sensor, kind, residual floor nT, reach km)"""


def _flights(grid: FieldGrid, sensor: str, noise: str, steps: int = 60, n: int = 8,
             seed: int = 3) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(observation (N, 6), or (N, 7) with a heading, float64, episode starts (N,)) along episodes flown by the
    sensor's default navigator; a heading reference's with a stated error of 0.05° (its heading's error drifts
    along the track)."""
    navigator = load_learned_navigator("ppo-lstm", None, sensor=sensor)
    config = NavConfig(sensor=sensor).replace(noise=noise)
    core = NavCore(n, config.replace(heading_error_deg=0.05) if sensor == "heading-ref" else config, grid,
                   autoreset=True)
    obs, state = core.reset(seed=seed), None
    start = np.ones(n, dtype=bool)
    for t in range(steps):
        if t == RESTART_AT:
            start[list(RESTARTED)] = True
        yield obs.astype(np.float64), start.copy()
        action, state = navigator.predict(obs, state, start)
        obs, _, terminated, truncated, _ = core.step(action)
        start = terminated | truncated


def _kernel_step(kind: InputKind, memory: InputState, obs: np.ndarray, action: np.ndarray,
                 start: np.ndarray) -> np.ndarray:
    """:meth:`InputKind.step` without its final float32 rounding: the kernels' float64 inputs."""
    heading = obs[:, 6] if kind.reads_heading else None
    x = kind._features(memory, obs[:, :6], action, start, None, heading)
    memory.previous_obs[:] = obs[:, :6]
    memory.previous_action[:] = action
    return np.asarray(x, dtype=np.float64)


@pytest.mark.parametrize("noise", ["none", "100"])
@pytest.mark.parametrize(("sensor", "name", "floor", "reach"), KINDS, ids=lambda v: str(v))
def test_torch_kind_steps_give_the_kernels_features(grid: FieldGrid, sensor: str, name: str, floor: float,
                                                    reach: float, noise: str) -> None:
    kind = input_kind(name, sensor, InputOptions(residual_floor_nT=floor, reach_km=reach))
    step = kind_step(kind)
    rng = np.random.default_rng(0)
    memory, worst = None, 0.0
    for obs, start in _flights(grid, sensor, noise):
        n = len(obs)
        if memory is None:
            memory, t_memory, previous = kind.start(n), torch.zeros(n, step.memory_dim, dtype=torch.float64), obs
        action = rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32).astype(np.float64)  # clipped like any action
        x = _kernel_step(kind, memory, obs, action, start)
        t_memory, xt = step.step(t_memory, torch.as_tensor(obs), torch.as_tensor(previous[:, :6]),
                                 torch.as_tensor(action), torch.as_tensor(start))
        previous = obs
        assert xt.shape == x.shape == (n, kind.width)
        np.testing.assert_allclose(xt.numpy(), x, rtol=FEATURE_RTOL, atol=FEATURE_ATOL)
        worst = max(worst, float(np.abs(xt.numpy() - x).max()))
        if kind.needs_estimator:
            rms = residual_rms(t_memory[:, LONG_FIT_SLICE]).numpy()
            np.testing.assert_allclose(rms, est.residual_rms(memory.estimator, est.LONG_FIT), rtol=1e-6,
                                       atol=RMS_ATOL)
    assert worst > 0.0 or name == "navigator-features"  # two code paths: not bit for bit (else the test is moot)


MODELS = [(None, "ned"), ("ppo-lstm-strapdown", "strapdown"), ("ppo-lstm-dagger-noise", "ned"),
          ("ppo-lstm-world", "ned"), ("ppo-lstm-heading-ref", "heading-ref"),
          ("ppo-lstm-heading-ref-world", "heading-ref")]


@pytest.mark.parametrize(("model", "sensor"), MODELS, ids=lambda v: str(v))
def test_the_exported_navigator_flies_as_the_python_one(tmp_path: Path, grid: FieldGrid, model: str | None,
                                                        sensor: str) -> None:
    """Open loop: the env steps with the Python navigator's action and both are told it as the move taken
    (each dead-reckons its moves: an action of its own one float32 unit off would feed back). Actions and the
    gate's choices agree at every step, through the gate's decision, its one-member fast path and restarts."""
    out = tmp_path / "nav.onnx"
    assert main(["export", "--onnx", str(out)] + ([] if model is None else ["--model", model])) == 0
    graph = OnnxNavigator(out)
    assert graph.sensor == sensor
    for noise in ("none", "100"):
        python = load_learned_navigator("ppo-lstm", model)
        state = graph_state = None
        for obs, start in _flights(grid, sensor, noise, steps=40):
            action, state = python.predict(obs, state, start)
            graph_action, graph_state = graph.predict(obs, graph_state, start)
            np.testing.assert_allclose(graph_action, action, rtol=0, atol=ACTION_ATOL)
            if isinstance(python, NoiseGatedNavigator):
                assert (graph_state.state[:, 6] == state.choice).all()
            graph_state = graph.taken(graph_state, action)
        if isinstance(python, NoiseGatedNavigator) and "world" not in (model or ""):  # the world pairs: 30 nT
            assert (state.choice >= 0).any()


def test_export_prints_the_graphs_inputs_and_writes_a_result_file(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.onnx"
    (tmp_path / "s.onnx.tmp").mkdir()  # another writer's temporary file: each write has its own
    assert main(["export", "--onnx", str(out), "--model", "ppo-lstm-strapdown"]) == 0
    printed = capsys.readouterr().out
    for name in ("observation (N, 6) float64", "previous_action (N, 2)", "episode_start (N,)", "state (N, 379)",
                 "action (N, 2)", "state_out (N, 379)", "quiet (strapdown-kalman) memory 8-73",
                 "noisy (strapdown-world) memory 202-250"):
        assert name in printed
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # the mode of every result file


def test_export_refuses_bad_input_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    for argv in (["--model", "no-such-model"], ["--onnx", str(blocker / "x.onnx")]):
        full = ["export", "--onnx", str(tmp_path / "x.onnx"), *argv] if argv[0] == "--model" else ["export", *argv]
        assert main(full) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error" in err
    assert not (tmp_path / "x.onnx").exists()


def test_the_onnx_navigator_is_a_plug_in_of_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "nav.onnx"
    assert main(["export", "--onnx", str(out), "--model", "ppo-lstm-dagger-noise"]) == 0
    agent = "geomagnav.agents.onnx.runtime:make"
    assert main(["evaluate", "--agent", agent, "--model", str(out), "--tasks", "3", "--seed", "0"]) == 0
    assert "SR" in capsys.readouterr().out
    assert main(["evaluate", "--agent", agent, "--model", str(out), "--tasks", "3", "--sensor", "strapdown"]) == 2
    assert "exported for the ned sensor" in capsys.readouterr().err


# (step, vehicle, observation component, value), as test_export.py's: NaN, +inf and -inf in different components,
# vehicles and steps, before the gate decides (step 4) and after
BAD_READINGS = ((2, 1, 2, np.nan), (5, 3, 4, np.inf), (6, 4, 0, -np.inf), (8, 5, 3, np.nan), (9, 3, 1, -np.inf))


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # the estimator's inf - inf
@pytest.mark.parametrize(("model", "sensor"), [(None, "ned"), ("ppo-lstm-strapdown", "strapdown"),
                                               ("ppo-lstm-noisefree", "ned"), ("ppo-lstm-heading-ref", "heading-ref")],
                         ids=lambda v: str(v))
def test_the_exported_navigator_gives_the_python_ones_actions_on_non_finite_readings(
        tmp_path: Path, grid: FieldGrid, model: str | None, sensor: str) -> None:
    """NaN where, and only where, the Python navigator's action is NaN; the other actions within the parity
    tolerance (the graph's masks route a non-finite reading as the kernels' branches do)."""
    out = tmp_path / "nav.onnx"
    assert main(["export", "--onnx", str(out)] + ([] if model is None else ["--model", model])) == 0
    graph = OnnxNavigator(out)
    for noise in ("none", "100"):
        python = load_learned_navigator("ppo-lstm", model)
        n = 6
        core = NavCore(n, NavConfig(sensor=sensor).replace(noise=noise), grid, autoreset=False)
        obs, state, graph_state = core.reset(seed=2), None, None
        for t in range(12):
            fed = obs.astype(np.float64)
            for step, row, col, value in BAD_READINGS:
                if step == t:
                    fed[row, col] = value
            action, state = python.predict(fed, state, np.full(n, t == 0))
            graph_action, graph_state = graph.predict(fed, graph_state, np.full(n, t == 0))
            np.testing.assert_allclose(graph_action, action, rtol=0, atol=ACTION_ATOL)  # NaN where the other's is
            graph_state = graph.taken(graph_state, action)
            obs, *_ = core.step(np.nan_to_num(action))  # the env refuses NaN: those vehicles stand still
        assert np.isnan(action).any() and np.isfinite(action[[0, 2]]).all()


def test_a_heading_graph_refuses_observations_without_the_heading_in_one_line(tmp_path: Path,
                                                                               grid: FieldGrid) -> None:
    out = tmp_path / "nav.onnx"
    assert main(["export", "--onnx", str(out), "--model", "ppo-lstm-heading-ref-noise"]) == 0
    graph = OnnxNavigator(out)
    obs = NavCore(2, NavConfig(sensor="heading-ref"), grid).reset(seed=0)
    assert obs.shape == (2, 7)
    action, _ = graph.predict(obs, None, np.ones(2, dtype=bool))
    assert np.isfinite(action).all()
    with pytest.raises(ValueError, match=r"heading reference's heading: observations \(N, 7\)"):
        graph.predict(obs[:, :6], None, np.ones(2, dtype=bool))
