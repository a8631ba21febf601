"""The search space of each algorithm (rl-baselines3-zoo style): ``trial -> {config field: value}``,
one function per algorithm in the :data:`SAMPLERS` registry."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

#: Named MLP widths of the actor and critic heads (rl-baselines3-zoo's names).
NET_ARCH: dict[str, list[int]] = {"tiny": [32, 32], "small": [64, 64], "medium": [128, 128]}


def _sample_ppo_common(trial: optuna.Trial) -> dict[str, Any]:
    """The part of the search space that PPO and PPO-LSTM share (SB3 / Table 1 names):

    ========================= ====================================== =================
    key                       range                                  Table 1
    ========================= ====================================== =================
    ``learning_rate``         log-uniform [1e-5, 3e-3], constant      1.0881e-4
    ``ent_coef``              log-uniform [1e-8, 1e-2]                3.65e-6
    ``gamma``                 {0.98, 0.99, 0.995, 0.999}              0.995
    ``gae_lambda``            {0.9, 0.95, 0.98, 0.99}                 0.95
    ``clip_range``            {0.1, 0.2, 0.3}                         0.2
    ``n_epochs``              {5, 10, 20}                             20
    ``n_steps``               {1024, 2048, 4096} samples per update   2048
    ``batch_size``            {256, 512, 1024}, at most ``n_steps``   512
    ``vf_coef``               uniform [0.2, 1.0]                      0.462
    ``max_grad_norm``         {0.5, 0.8, 1.0, 2.0}                    0.8
    ``log_std_init``          uniform [-3, -0.5]                      -2
    ``net_arch`` (pi = vf)    tiny [32, 32], small [64, 64], medium   small
                              [128, 128]
    ``activation``            {relu, tanh}                            relu
    ========================= ====================================== =================
    """
    n_steps = trial.suggest_categorical("n_steps", [1024, 2048, 4096])
    arch = NET_ARCH[trial.suggest_categorical("net_arch", list(NET_ARCH))]
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99, 0.995, 0.999]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98, 0.99]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
        "n_steps": n_steps,
        "batch_size": min(trial.suggest_categorical("batch_size", [256, 512, 1024]), n_steps),
        "vf_coef": trial.suggest_float("vf_coef", 0.2, 1.0),
        "max_grad_norm": trial.suggest_categorical("max_grad_norm", [0.5, 0.8, 1.0, 2.0]),
        "log_std_init": trial.suggest_float("log_std_init", -3.0, -0.5),
        "net_arch_pi": list(arch),
        "net_arch_vf": list(arch),
        "activation": trial.suggest_categorical("activation", ["relu", "tanh"]),
    }


def sample_ppo_lstm_params(trial: optuna.Trial) -> dict[str, Any]:
    """PPO-LSTM search space: the shared PPO space (:func:`_sample_ppo_common`: learning rate, entropy
    coefficient, gamma, GAE lambda, clip, epochs, samples per update, minibatch, value coefficient,
    gradient clip, log-std init, MLP widths, activation) plus

    ========================= ====================================== =================
    ``lstm_hidden_size``      {32, 64, 128} units                     64
    ``bptt_len``              {32, 64, 128} steps                     64
    ========================= ====================================== =================

    ``num_envs`` stays 32 (every ``n_steps`` choice is a multiple of it). Returns overrides of
    :class:`~geomagnav.agents.ppo_lstm.PPOLSTMConfig` fields.
    """
    params = _sample_ppo_common(trial)
    params["lstm_hidden_size"] = trial.suggest_categorical("lstm_hidden_size", [32, 64, 128])
    params["bptt_len"] = trial.suggest_categorical("bptt_len", [32, 64, 128])
    return params


def sample_ppo_params(trial: optuna.Trial) -> dict[str, Any]:
    """SB3 PPO search space: the shared PPO space (:func:`_sample_ppo_common`) with 8 envs. Returns
    overrides of :class:`~geomagnav.agents.sb3_ppo.PPOConfig` fields."""
    return _sample_ppo_common(trial)


#: Search-space function of each algorithm: ``trial -> {config field: value}``.
SAMPLERS: dict[str, Callable[[optuna.Trial], dict[str, Any]]] = {
    "ppo-lstm": sample_ppo_lstm_params,
    "ppo": sample_ppo_params,
}
