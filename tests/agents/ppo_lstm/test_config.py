"""The PPO-LSTM config (geomagnav.agents.ppo_lstm.config): YAML round trip, Table 1 defaults, bad keys."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from geomagnav.agents.ppo_lstm import (
    PPOLSTMConfig,
)

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[3]


# ----------------------------------------------------------------------------------- config
def test_config_yaml_round_trip_and_defaults(tmp_path: Path) -> None:
    shipped = PPOLSTMConfig.from_yaml(REPO / "configs" / "ppo_lstm.yaml")
    assert shipped == PPOLSTMConfig()
    d = PPOLSTMConfig()
    assert (d.lstm_hidden_size, d.n_lstm_layers, d.net_arch_pi, d.net_arch_vf, d.activation) == (
        64, 1, [64, 64], [64, 64], "relu")
    assert (d.log_std_init, d.ortho_init, d.gamma, d.gae_lambda, d.clip_range) == (-2.0, False, 0.995, 0.95, 0.2)
    assert (d.learning_rate, d.ent_coef, d.vf_coef, d.max_grad_norm) == (1.0881e-4, 3.65e-6, 0.462, 0.8)
    assert (d.n_epochs, d.n_steps, d.batch_size, d.total_timesteps) == (20, 2048, 512, 1_000_000)
    assert (d.shared_lstm, d.enable_critic_lstm, d.normalize_obs, d.clip_obs) == (False, True, True, 10.0)
    cfg = d.replace(seed=11, bptt_len=None, net_arch_pi=[32, 16], clip_range_vf=0.5)
    p = tmp_path / "c.yaml"
    cfg.to_yaml(p)
    assert PPOLSTMConfig.from_yaml(p) == cfg


def test_config_rejects_unknown_and_misplaced_keys(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("ppo:\n  gamma: 0.99\n  gamm: 0.9\n")
    with pytest.raises(ValueError, match="unknown key 'gamm' in section 'ppo'"):
        PPOLSTMConfig.from_yaml(p)
    p.write_text("policy:\n  gamma: 0.99\n")
    with pytest.raises(ValueError, match="'gamma' belongs in section 'ppo'"):
        PPOLSTMConfig.from_yaml(p)
    p.write_text("training:\n  gamma: 0.99\n")
    with pytest.raises(ValueError, match="unknown section 'training'"):
        PPOLSTMConfig.from_yaml(p)
    with pytest.raises(ValueError, match="unknown PPOLSTMConfig key"):
        PPOLSTMConfig.from_dict({"lr": 1e-3})
    with pytest.raises(ValueError, match="must be an integer"):
        PPOLSTMConfig.from_dict({"n_epochs": "many"})
    with pytest.raises(ValueError, match="multiple of num_envs"):
        PPOLSTMConfig(num_envs=3)
    with pytest.raises(ValueError, match="lstm_kernel must be one of numba, onednn"):
        PPOLSTMConfig(lstm_kernel="cudnn")
    # YAML 1.1 reads 1e-4 (no dot) as a string: accepted for float fields
    p.write_text("ppo:\n  learning_rate: 1e-4\n")
    assert PPOLSTMConfig.from_yaml(p).learning_rate == 1e-4
