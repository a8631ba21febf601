"""Lean recurrent PPO (PPO-LSTM) in PyTorch, sb3-contrib ``RecurrentPPO``-compatible layout.

Typical use::

    from geomagnav.agents.ppo_lstm import PPOLSTMConfig, PPOLSTMTrainer, PPOLSTMAgent

    cfg = PPOLSTMConfig.from_yaml("configs/ppo_lstm.yaml")
    trainer = PPOLSTMTrainer(env, cfg)          # env: a BatchedEnv with env.num_envs == cfg.num_envs
    trainer.train()                              # until cfg.total_timesteps
    trainer.save_model("ppo_lstm.safetensors")   # no pickle
    agent = PPOLSTMAgent.load("ppo_lstm.safetensors")
    action, state = agent.predict(obs, state, episode_start, deterministic=True)
"""

from .agent import PPOLSTMAgent, PredictState
from .config import PPOLSTMConfig
from .normalize import RunningMeanStd
from .policy import RecurrentActorCritic, RecurrentState
from .records import EpisodeRecord, UpdateStats
from .rollout import compute_gae
from .seeding import seed_everything
from .trainer import PPOLSTMTrainer
from .update import build_sequences

__all__ = [
    "EpisodeRecord",
    "PPOLSTMAgent",
    "PPOLSTMConfig",
    "PPOLSTMTrainer",
    "PredictState",
    "RecurrentActorCritic",
    "RecurrentState",
    "RunningMeanStd",
    "UpdateStats",
    "build_sequences",
    "compute_gae",
    "seed_everything",
]
