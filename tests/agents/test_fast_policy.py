"""The fast actor equals the torch policy, and a vehicle's action does not depend on its batch."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.agents.fast_policy import NumpyLSTMActor
from geomagnav.agents.ppo_lstm import PPOLSTMAgent
from geomagnav.envs import NavConfig
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import train_ppo_lstm


@pytest.fixture(scope="module")
def agent(tmp_path_factory: pytest.TempPathFactory) -> PPOLSTMAgent:
    folder = tmp_path_factory.mktemp("actor")
    card = train_ppo_lstm(folder, Recipe(timesteps=2048, seed=4, nav=NavConfig(max_steps=50)), progress=False)
    return PPOLSTMAgent.load(card.with_name("ppo-lstm.safetensors"))


def field_like(rng: np.random.Generator, n: int, width: int) -> np.ndarray:
    """Inputs of the size and order of the field's in the first six, standard normal in the rest."""
    obs = rng.normal(0, 1, (n, width))
    obs[:, :6] = obs[:, :6] * 2000 + [20000, -1000, -22000] * 2
    return obs.astype(np.float32)


@pytest.mark.parametrize("n", [1, 7, 40])
def test_numpy_actor_matches_torch_within_1e_5(agent: PPOLSTMAgent, n: int) -> None:
    fast = NumpyLSTMActor(agent)
    rng = np.random.default_rng(0)
    s_torch = s_fast = None
    for t in range(30):
        obs = field_like(rng, n, agent.obs_dim)
        starts = rng.random(n) < (1.0 if t == 0 else 0.1)
        a_torch, s_torch = agent.predict(obs, s_torch, starts, deterministic=True)
        a_fast, s_fast = fast.predict(obs, s_fast, starts, deterministic=True)
        # two float32 LSTM implementations, their rounding carried over 30 steps: up to ~100 float32 units
        # of an action in [-1, 1] or a state in (-1, 1); a wrong gate or weight moves them by far more
        np.testing.assert_allclose(a_fast, a_torch, atol=1e-5)
        np.testing.assert_allclose(s_fast[0], s_torch[0], atol=1e-5)


def test_a_vehicle_acts_the_same_alone_and_in_any_batch(agent: PPOLSTMAgent) -> None:
    # the property itself is bit-for-bit: the same vehicle, the same code, only its batch-mates differ
    fast = NumpyLSTMActor(agent)
    rng = np.random.default_rng(1)
    n = 300
    s_batch = s_alone = s_part = None
    for t in range(12):
        obs = field_like(rng, n, agent.obs_dim)
        starts = rng.random(n) < (1.0 if t == 0 else 0.2)
        a_batch, s_batch = fast.predict(obs, s_batch, starts)
        a_alone, s_alone = fast.predict(obs[-1:], s_alone, starts[-1:])
        a_part, s_part = fast.predict(obs[-13:], s_part, starts[-13:])
        np.testing.assert_array_equal(a_alone[0], a_batch[-1])
        np.testing.assert_array_equal(s_alone[1][0, 0], s_batch[1][0, -1])
        np.testing.assert_array_equal(a_part, a_batch[-13:])


@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_mlp_actor_matches_torch_and_its_batch_within_1e_6(activation: str) -> None:
    from geomagnav.agents.sb3_ppo import OBS_CLIP, OBS_EPS, SB3PPOPolicy, sb3_policy

    width = 35
    policy = sb3_policy(width, {"net_arch_pi": [64, 32], "activation": activation})
    policy.set_training_mode(False)
    rng = np.random.default_rng(2)
    mean, var = rng.normal(0, 100, width), rng.uniform(1, 1e4, width)
    navigator = SB3PPOPolicy(policy, mean, var)
    obs = mean + rng.normal(0, 2, (50, width)) * np.sqrt(var)  # some beyond the clip
    x = np.clip((obs - mean) / np.sqrt(var + OBS_EPS), -OBS_CLIP, OBS_CLIP).astype(np.float32)
    a_torch, _ = policy.predict(x, deterministic=True)
    a_fast, _ = navigator.predict(obs)
    np.testing.assert_allclose(a_fast, np.clip(a_torch, -1, 1), atol=1e-6)  # one layer's rounding, no memory
    np.testing.assert_array_equal(navigator.predict(obs[7:8])[0][0], a_fast[7])


@pytest.mark.parametrize("inputs", [43, 64, 3])
def test_the_product_sums_each_output_in_index_order(inputs: int) -> None:
    # bit for bit against one input at a time in NumPy float32 (each multiply and add rounded once): the
    # unrolled passes must not change an output's roundings, whatever its inputs' count modulo four
    from geomagnav.agents.fast_policy import _add_product

    rng = np.random.default_rng(inputs)
    v, w = rng.normal(0, 1, inputs).astype(np.float32), rng.normal(0, 1, (inputs, 256)).astype(np.float32)
    start = rng.normal(0, 1, 256).astype(np.float32)
    expected = start.copy()
    for k in range(inputs):
        expected = expected + v[k] * w[k]
    out = start.copy()
    _add_product(v, w, out)
    np.testing.assert_array_equal(out, expected)
