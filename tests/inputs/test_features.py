"""The navigator's own features, by hand."""

from __future__ import annotations

import numpy as np

from geomagnav.envs import NavConfig, NavCore
from geomagnav.field import FieldGrid
from geomagnav.inputs.env import InputEnv
from geomagnav.inputs.features import navigator_features


def test_features_by_hand() -> None:
    obs = np.array([[100.0, 10.0, -50.0, 130.0, 5.0, -40.0]])
    prev = np.array([[90.0, 12.0, -55.0, 130.0, 5.0, -40.0]])
    f = navigator_features(obs, prev, np.array([[0.5, 2.0]]), np.array([False]))
    np.testing.assert_allclose(f[0], [100, 10, -50, 130, 5, -40, 30, -5, 10, 10, -2, 5, 0.5, 1.0])
    fresh = navigator_features(obs, prev, np.array([[0.5, 2.0]]), np.array([True]))
    np.testing.assert_allclose(fresh[0, 9:], 0.0)  # no previous move at an episode start


def test_feature_env_matches_the_navigator_side_computation(grid: FieldGrid) -> None:
    env = InputEnv(NavCore(3, NavConfig(max_steps=4), grid), "navigator-features")
    feats = env.reset(seed=0)
    raw_prev = feats[:, :6].astype(np.float64)
    rng = np.random.default_rng(1)
    for _ in range(6):
        action = rng.uniform(-1, 1, (3, 2))
        feats, _, terminated, truncated, info = env.step(action)
        done = terminated | truncated
        expected_final = navigator_features(info["final_obs"][:, :6], raw_prev, action, np.zeros(3, bool))
        np.testing.assert_allclose(info["final_obs"], expected_final, rtol=1e-6)  # float32 features: 6e-8 a unit
        np.testing.assert_allclose(feats[done, 9:], 0.0)  # restarted vehicles begin afresh
        raw_prev = feats[:, :6].astype(np.float64)
