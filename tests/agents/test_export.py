"""The policy-only ONNX graphs (:mod:`geomagnav.agents.export`) run the same decisions as the NumPy/torch actor;
the whole navigator's graph, which ``geomagnav export`` writes, is tested in ``test_export_navigator.py``."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch

from geomagnav.agents.export import export_onnx, export_pair_onnx
from geomagnav.agents.fast_policy import NumpyLSTMActor
from geomagnav.agents.gated import NOISY, QUIET, NoiseGatedNavigator
from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.agents.ppo_lstm import PPOLSTMAgent, PPOLSTMConfig
from geomagnav.agents.ppo_lstm.policy import RecurrentActorCritic
from geomagnav.agents.registry import make_navigator
from geomagnav.cli import main
from geomagnav.envs import NavConfig, NavCore
from geomagnav.field import FieldGrid


def test_onnx_policy_graph_of_the_default_pair_flies_as_the_navigator(tmp_path: Path, grid: FieldGrid) -> None:
    """The policy-only graph of the default pair (both members in one graph): fed the navigator's own inputs
    and the gate's choice, it gives the navigator's actions along real episodes, noise-free and at 100 nT."""
    pair = load_learned_navigator("ppo-lstm", None)
    assert isinstance(pair, NoiseGatedNavigator)
    session = _export((pair.quiet.policy.torch_agent, pair.noisy.policy.torch_agent), tmp_path / "ppo-lstm.onnx")
    for noise in ("none", "100"):
        pair = load_learned_navigator("ppo-lstm", None)
        n = 6
        core = NavCore(n, NavConfig().replace(noise=noise), grid, autoreset=False)
        obs, state = core.reset(seed=2), None
        h = c = np.zeros((2, n, 64), np.float32)
        for t in range(30):
            action, state = pair.predict(obs, state, np.full(n, t == 0))
            # each member's own inputs: their cards' input options differ (the residual floor)
            a_onnx, h, c = session.run(None, {"features": state.quiet.inputs, "noisy_features": state.noisy.inputs,
                                              "h": h, "c": c,
                                              "noisy": (state.choice == NOISY).astype(np.float32)})
            # onnxruntime's float32 kernels against the navigator's, the rounding carried in h, c over the steps
            np.testing.assert_allclose(a_onnx, action, atol=1e-5)
            obs, *_ = core.step(action)
        assert (state.choice == (NOISY if noise == "100" else QUIET)).all()


def test_onnx_policy_graph_of_one_model_matches_its_actor(tmp_path: Path) -> None:
    actor = load_learned_navigator("ppo-lstm", "ppo-lstm-dagger-noise").policy
    session = _export(actor.torch_agent, tmp_path / "m.onnx")
    rng = np.random.default_rng(0)
    n = 5
    h = c = np.zeros((1, n, 64), np.float32)
    state = None
    dim = actor.torch_agent.obs_dim  # 49 inputs; the estimator runs outside the policy-only graph
    for _ in range(10):
        x = (rng.normal(0, 1, (n, dim)) * 300 + [[20000, -1000, -22000] * 2 + [0] * (dim - 6)]).astype(np.float32)
        a_onnx, h, c = session.run(None, {"features": x, "h": h, "c": c})
        a_ref, state = actor.predict(x, state, None, deterministic=True)
        np.testing.assert_allclose(a_onnx, a_ref, atol=1e-5)  # float32 kernels of two runtimes, as above


def test_export_refuses_a_missing_model(tmp_path: Path) -> None:
    assert main(["export", "--model", str(tmp_path / "none.json"), "--onnx", str(tmp_path / "x.onnx")]) == 2


def test_policy_pairs_of_different_inputs_are_refused(tmp_path: Path) -> None:
    """The strapdown default's members read different inputs (54 and 45): no policy-only pair graph of them
    (the whole navigator's graph, :mod:`geomagnav.agents.onnx`, computes each member's own)."""
    pair = load_learned_navigator("ppo-lstm", "ppo-lstm-strapdown")
    assert isinstance(pair, NoiseGatedNavigator)
    with pytest.raises(ValueError, match="must share their inputs"):
        export_pair_onnx(pair.quiet.policy.torch_agent, pair.noisy.policy.torch_agent, tmp_path / "s.onnx")
    assert not (tmp_path / "s.onnx").exists()


def _session(path: Path) -> ort.InferenceSession:
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


def _export(agent: PPOLSTMAgent | tuple[PPOLSTMAgent, PPOLSTMAgent], path: Path) -> ort.InferenceSession:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch's note on LSTM batch sizes, as in the CLI
        if isinstance(agent, tuple):
            export_pair_onnx(*agent, path)
        else:
            export_onnx(agent, path)
    return _session(path)


# (step, vehicle, observation component, value): NaN, +inf and -inf in different components, vehicles
# and steps, before the gate decides (step 4) and after; vehicles 0 and 2 read finite values throughout
BAD_READINGS = ((2, 1, 2, np.nan), (5, 3, 4, np.inf), (6, 4, 0, -np.inf), (8, 5, 3, np.nan), (9, 3, 1, -np.inf))


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # the estimator's inf - inf
@pytest.mark.parametrize("model", [None, "ppo-lstm-noisefree"])
def test_onnx_export_gives_the_navigators_actions_on_non_finite_readings(tmp_path: Path, grid: FieldGrid,
                                                                        model: str | None) -> None:
    """The shipped pair and a single model, fed observations with NaN and ±inf readings: the graph gives
    the navigator's actions, NaN where the navigator's are NaN (its LSTM carries a NaN on, so every later
    action of that vehicle too), and the other vehicles' actions as before, within the parity tolerance."""
    navigator = make_navigator("ppo-lstm", model)
    if isinstance(navigator, NoiseGatedNavigator):
        agents: PPOLSTMAgent | tuple[PPOLSTMAgent, PPOLSTMAgent] = (navigator.quiet.policy.torch_agent,
                                                                    navigator.noisy.policy.torch_agent)
    else:
        assert isinstance(navigator, LearnedNavigator)
        agents = navigator.policy.torch_agent
    session = _export(agents, tmp_path / "nav.onnx")
    layers = 2 if isinstance(agents, tuple) else 1
    for noise in ("none", "100"):
        n = 6
        core = NavCore(n, NavConfig().replace(noise=noise), grid, autoreset=False)
        obs, state = core.reset(seed=2), None
        h = c = np.zeros((layers, n, 64), np.float32)
        nan_from = np.full(n, 99)
        for t in range(12):
            fed = obs.copy()
            for step, row, col, value in BAD_READINGS:
                if step == t:
                    fed[row, col] = value
                    if np.isnan(value):
                        nan_from[row] = min(nan_from[row], t)
            action, state = navigator.predict(fed, state, np.full(n, t == 0))
            if isinstance(navigator, NoiseGatedNavigator):
                noisy = state.choice == NOISY
                a_onnx, h, c = session.run(None, {"features": state.quiet.inputs, "noisy_features": state.noisy.inputs,
                                                  "h": h, "c": c,
                                                  "noisy": noisy.astype(np.float32)})
            else:
                a_onnx, h, c = session.run(None, {"features": state.inputs, "h": h, "c": c})
            np.testing.assert_allclose(a_onnx, action, atol=1e-5)  # NaN where, and only where, the navigator's is
            assert np.isnan(a_onnx[nan_from <= t]).all()
            # ±inf readings (vehicles 3, 4) give ±inf features, clipped by the normalization: finite actions
            assert np.isfinite(a_onnx[[0, 2, 3, 4]]).all()
            obs, *_ = core.step(np.nan_to_num(action))  # the env refuses NaN: those vehicles stand still


def _feature_rows(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    """Plausible raw inputs: field readings ~20000 nT, the rest of order one (as in the parity test above)."""
    return (rng.normal(0, 1, (n, dim)) * 300 + [[20000, -1000, -22000] * 2 + [0] * (dim - 6)]).astype(np.float32)


@pytest.mark.parametrize("n", [8, 12])  # the NumPy actor's one-kernel step (up to 8 vehicles) and its batch step
def test_onnx_graph_inputs_that_are_not_finite_give_the_python_actors_result(tmp_path: Path, n: int) -> None:
    """NaN, +inf and -inf in the graph's own inputs (features, h, c), in different vehicles and positions:
    NaN out where the Python actor's is NaN, ±inf features saturated as the Python actor saturates them;
    the finite vehicles beside them as before."""
    pair = load_learned_navigator("ppo-lstm", None)
    assert isinstance(pair, NoiseGatedNavigator)
    actors = [pair.quiet.policy, pair.noisy.policy]
    single = _export(actors[0].torch_agent, tmp_path / "one.onnx")
    both = _export((actors[0].torch_agent, actors[1].torch_agent), tmp_path / "pair.onnx")
    rng = np.random.default_rng(1)
    dim = actors[0].torch_agent.obs_dim
    h = rng.uniform(-0.5, 0.5, (2, n, 64)).astype(np.float32)
    c = rng.uniform(-2, 2, (2, n, 64)).astype(np.float32)
    x = _feature_rows(rng, n, dim)
    x[0, 0], x[1, 20], x[2, dim - 1], x[3, 7], x[3, 30] = np.nan, np.inf, -np.inf, np.inf, -np.inf
    h[:, 4, 9], c[:, 5, 40] = np.inf, -np.inf
    c[1, n - 2, 0] = np.nan  # the noisy member's memory only
    h[0, n - 1, 63] = np.nan  # the quiet member's only
    refs = [actor.predict(x.astype(np.float64), (h[k:k + 1], c[k:k + 1]), None) for k, actor in enumerate(actors)]
    a_one, h_one, c_one = single.run(None, {"features": x, "h": h[:1], "c": c[:1]})
    np.testing.assert_allclose(a_one, refs[0][0], atol=1e-5)
    nan_rows = np.isnan(refs[0][1][0]).any(axis=(0, 2))  # (1, N, 64) -> N
    assert (np.isnan(h_one).any(axis=(0, 2)) == nan_rows).all() and (np.isnan(c_one).any(axis=(0, 2)) == nan_rows).all()
    assert nan_rows.tolist() == [True] + [False] * (n - 2) + [True]  # NaN feature, NaN in h; not ±inf anywhere
    noisy = (np.arange(n) % 2).astype(np.float32)
    noisy[2], noisy[3] = np.nan, np.inf  # no member named: no action
    noisy[n - 2:] = 1.0  # the noisy member steers both vehicles where one member's memory is NaN
    a_pair, h_pair, _ = both.run(None, {"features": x, "noisy_features": x, "h": h, "c": c, "noisy": noisy})
    expected = np.where(noisy[:, None] > 0.5, refs[1][0], refs[0][0])
    expected[[2, 3]] = np.nan
    np.testing.assert_allclose(a_pair, expected, atol=1e-5)
    assert np.isnan(a_pair[n - 2]).all() and np.isfinite(a_pair[n - 1]).all()  # the NaN memory matters where it steers
    assert np.isfinite(h_pair[:, 2:4]).all()  # an unnamed member leaves the memories to step as usual


def test_onnx_export_of_a_model_without_statistics_takes_its_inputs_unclipped(tmp_path: Path) -> None:
    """A model trained with ``normalize_obs: false`` sees raw inputs, never clipped to ``clip_obs``: the
    graph gives its Python actor's actions for inputs of hundreds."""
    torch.manual_seed(0)
    config = PPOLSTMConfig(normalize_obs=False)
    agent = PPOLSTMAgent(RecurrentActorCritic(6, 2, config).eval(), None, config)
    session = _export(agent, tmp_path / "raw.onnx")
    x = np.random.default_rng(0).normal(0, 300, (4, 6)).astype(np.float32)
    x[2, 1] = np.nan
    h = c = np.zeros((1, 4, 64), np.float32)
    a_onnx, *_ = session.run(None, {"features": x, "h": h, "c": c})
    a_ref, _ = NumpyLSTMActor(agent).predict(x, None, None)
    np.testing.assert_allclose(a_onnx, a_ref, atol=1e-5)
    assert np.isnan(a_onnx[2]).all() and np.isfinite(a_onnx[[0, 1, 3]]).all()
