"""skrl's RNN PPO (``skrl.agents.torch.ppo.PPO_RNN``) against our PPO-LSTM trainer, same env and steps.

Survey of issue 5 (docs/trainer.md). skrl is not a dependency of geomagnav; install it into the venv
without touching torch (its other requirements, gymnasium, packaging, tensorboard and tqdm, are
already ours):

    .venv/bin/pip install --no-deps skrl==2.1.1

Run (one measurement at a time; prints one JSON line):

    .venv/bin/python benchmarks/skrl_rnn_ppo.py --steps 20480 --repeats 3

Both trainers see the same env: the batched core ``NavCore(N)`` behind ``InputEnv`` (the 14
navigator features), noise-free, auto-resetting in the same step. skrl gets it as a Gymnasium
``VectorEnv`` (``NavFeatureVectorEnv`` below) through ``skrl.envs.wrappers.torch.wrap_env``. Its
models are skrl's documented LSTM policy / value pair (examples/gymnasium/
torch_gymnasium_pendulumnovel_ppo_lstm.py) with the Table 1 sizes; what skrl cannot be set to do
the same way is listed in docs/trainer.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import platform
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from geomagnav.agents.ppo_lstm import PPOLSTMConfig, PPOLSTMTrainer
from geomagnav.envs import NavCore
from geomagnav.envs.gym_env import OBS_BOUND_NT
from geomagnav.envs.protocol import BatchedEnv
from geomagnav.field import FieldGrid
from geomagnav.inputs.env import InputEnv


class NavFeatureVectorEnv(gym.vector.VectorEnv):
    """A batched env (auto-resetting in the same step) as a Gymnasium ``VectorEnv``.

    Gymnasium's SAME_STEP autoreset mode: an ended episode's next observation is already the new
    episode's first, its last one is in ``info["final_obs"]``. skrl's trainers expect exactly this.
    """

    metadata: dict[str, Any] = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(self, batched: BatchedEnv) -> None:
        self.core = batched
        self.num_envs = batched.num_envs
        self.single_observation_space = gym.spaces.Box(-OBS_BOUND_NT, OBS_BOUND_NT, (batched.obs_dim,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (batched.act_dim,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.episodes_ended = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        return np.asarray(self.core.reset(seed=seed), dtype=np.float32), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.core.step(np.asarray(actions))
        self.episodes_ended += int(np.count_nonzero(terminated | truncated))
        return np.asarray(obs, dtype=np.float32), reward, terminated, truncated, info


def skrl_models(env: Any, cfg: PPOLSTMConfig, sequence_length: int) -> dict[str, Any]:
    """skrl's documented LSTM policy and value models, sized as Table 1 (separate LSTMs, no sharing)."""
    from skrl.models.torch import DeterministicMixin, GaussianMixin, Model

    hidden, layers, num_envs = cfg.lstm_hidden_size, cfg.n_lstm_layers, env.num_envs

    def mlp(sizes: list[int], out: int) -> nn.Sequential:
        mods: list[nn.Module] = []
        for a, b in zip([hidden, *sizes[:-1]], sizes, strict=True):
            mods += [nn.Linear(a, b), nn.ReLU()]
        return nn.Sequential(*mods, nn.Linear(sizes[-1], out))

    class LSTMBody:
        """The example's ``compute``: one LSTM call in rollouts, sequences of ``sequence_length`` in updates.

        In updates a sequence batch is cut at every step where *any* sequence of the minibatch ended
        (the example's loop) and the states of the ended ones are zeroed. The example cuts at
        ``terminated`` only; here at ``terminated | truncated``, as the rollout resets on both.
        """

        lstm_calls = 0  # nn.LSTM calls in update forwards (diagnostics)
        update_forwards = 0  # update forwards (one per minibatch and epoch)

        def rnn_spec(self) -> dict[str, Any]:
            size = (layers, num_envs, hidden)
            return {"rnn": {"sequence_length": sequence_length, "sizes": [size, size]}}

        def run_lstm(self, inputs: dict[str, Any]) -> tuple[torch.Tensor, list[torch.Tensor]]:
            x = inputs["observations"]
            h, c = inputs["rnn"][0], inputs["rnn"][1]
            if not self.training:
                out, (h, c) = self.lstm(x.view(-1, 1, x.shape[-1]), (h, c))
                return torch.flatten(out, 0, 1), [h, c]
            seq = x.view(-1, sequence_length, x.shape[-1])
            h = h.view(layers, -1, sequence_length, h.shape[-1])[:, :, 0, :].contiguous()
            c = c.view(layers, -1, sequence_length, c.shape[-1])[:, :, 0, :].contiguous()
            done = inputs.get("terminated")
            if done is not None and inputs.get("truncated") is not None:
                done = done | inputs["truncated"]
            if done is not None and torch.any(done):
                done = done.view(-1, sequence_length)
                cuts = [0, *(done[:, :-1].any(dim=0).nonzero(as_tuple=True)[0] + 1).tolist(), sequence_length]
                outs = []
                self.lstm_calls += len(cuts) - 1
                for i0, i1 in itertools.pairwise(cuts):
                    out, (h, c) = self.lstm(seq[:, i0:i1, :], (h, c))
                    h[:, done[:, i1 - 1], :] = 0
                    c[:, done[:, i1 - 1], :] = 0
                    outs.append(out)
                out = torch.cat(outs, dim=1)
            else:
                self.lstm_calls += 1
                out, (h, c) = self.lstm(seq, (h, c))
            self.update_forwards += 1
            return torch.flatten(out, 0, 1), [h, c]

    class Policy(LSTMBody, GaussianMixin, Model):
        def __init__(self) -> None:
            Model.__init__(self, observation_space=env.observation_space, state_space=env.state_space,
                           action_space=env.action_space, device=env.device)
            # clip_actions=False: like sb3, the raw Gaussian sample is stored and its log-prob used;
            # the core clips to [-1, 1] itself.
            GaussianMixin.__init__(self, clip_actions=False, clip_log_std=False, reduction="sum")
            self.lstm = nn.LSTM(self.num_observations, hidden, layers, batch_first=True)
            self.net = mlp(cfg.net_arch_pi, self.num_actions)
            self.log_std_parameter = nn.Parameter(torch.full((self.num_actions,), float(cfg.log_std_init)))

        def get_specification(self) -> dict[str, Any]:
            return self.rnn_spec()

        def compute(self, inputs: dict[str, Any], role: str) -> tuple[torch.Tensor, dict[str, Any]]:
            out, states = self.run_lstm(inputs)
            return self.net(out), {"log_std": self.log_std_parameter, "rnn": states}

    class Value(LSTMBody, DeterministicMixin, Model):
        def __init__(self) -> None:
            Model.__init__(self, observation_space=env.observation_space, state_space=env.state_space,
                           action_space=env.action_space, device=env.device)
            DeterministicMixin.__init__(self)
            self.lstm = nn.LSTM(self.num_observations, hidden, layers, batch_first=True)
            self.net = mlp(cfg.net_arch_vf, 1)

        def get_specification(self) -> dict[str, Any]:
            return self.rnn_spec()

        def compute(self, inputs: dict[str, Any], role: str) -> tuple[torch.Tensor, dict[str, Any]]:
            out, states = self.run_lstm(inputs)
            return self.net(out), {"rnn": states}

    return {"policy": Policy(), "value": Value()}


def skrl_agent(grid: FieldGrid, cfg: PPOLSTMConfig, num_envs: int, seed: int, sequence_length: int) -> tuple:
    """skrl PPO_RNN with Table 1 settings on the same env as ours; returns (wrapped env, agent)."""
    from skrl.agents.torch.ppo import PPO_CFG, PPO_RNN
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.resources.preprocessors.torch import RunningStandardScaler
    from skrl.utils import set_seed

    set_seed(seed)
    batched = InputEnv(NavCore(num_envs, grid=grid), "navigator-features")
    env = wrap_env(NavFeatureVectorEnv(batched), wrapper="gymnasium", verbose=False)
    rollouts = cfg.n_steps // num_envs
    if rollouts % sequence_length:
        raise ValueError(f"rollout of {rollouts} steps per env is not a multiple of sequence_length {sequence_length}")
    memory = RandomMemory(memory_size=rollouts, num_envs=num_envs, device=env.device)
    agent_cfg = PPO_CFG(
        rollouts=rollouts, learning_epochs=cfg.n_epochs, mini_batches=cfg.n_steps // cfg.batch_size,
        discount_factor=cfg.gamma, gae_lambda=cfg.gae_lambda, learning_rate=cfg.learning_rate,
        grad_norm_clip=cfg.max_grad_norm, ratio_clip=cfg.clip_range, value_clip=0.0,  # no value clipping
        entropy_loss_scale=cfg.ent_coef, value_loss_scale=cfg.vf_coef, kl_threshold=0.0,
        observation_preprocessor=RunningStandardScaler,
        observation_preprocessor_kwargs={"size": env.observation_space, "device": env.device,
                                         "clip_threshold": cfg.clip_obs, "epsilon": cfg.norm_epsilon},
    )
    agent_cfg.experiment.write_interval = 0  # no TensorBoard, no checkpoints: pure training time
    agent_cfg.experiment.checkpoint_interval = 0
    agent = PPO_RNN(models=skrl_models(env, cfg, sequence_length), memory=memory, cfg=agent_cfg,
                    observation_space=env.observation_space, state_space=env.state_space,
                    action_space=env.action_space, device=env.device)
    # skrl builds Adam with torch's eps 1e-8 and has no setting for it; SB3 (and we) use 1e-5.
    agent.optimizer = torch.optim.Adam([*agent.policy.parameters(), *agent.value.parameters()],
                                       lr=cfg.learning_rate, eps=cfg.adam_eps)
    agent.checkpoint_modules["optimizer"] = agent.optimizer
    return env, agent


def time_skrl(grid: FieldGrid, cfg: PPOLSTMConfig, steps: int, num_envs: int, seed: int,
              sequence_length: int) -> tuple[float, dict[str, Any]]:
    from skrl.trainers.torch import SequentialTrainer

    env, agent = skrl_agent(grid, cfg, num_envs, seed, sequence_length)
    trainer = SequentialTrainer(env=env, agents=agent, cfg={"timesteps": steps // num_envs, "headless": True,
                                                            "disable_progressbar": True,
                                                            "close_environment_at_exit": False})
    t = time.perf_counter()
    trainer.train()
    wall = time.perf_counter() - t
    policy = agent.policy
    return wall, {"skrl_episodes_ended": env.unwrapped.episodes_ended,
                  "skrl_update_forwards": policy.update_forwards,
                  "skrl_lstm_calls_per_update_forward": policy.lstm_calls / max(policy.update_forwards, 1)}


def time_ours(grid: FieldGrid, steps: int, seed: int) -> tuple[float, dict[str, Any]]:
    cfg = PPOLSTMConfig(seed=seed)  # the bench's set-up: 32 envs, Table 1
    trainer = PPOLSTMTrainer(InputEnv(NavCore(cfg.num_envs, grid=grid), "navigator-features"), cfg)
    t = time.perf_counter()
    trainer.train(steps)
    return time.perf_counter() - t, {"ours_episodes_ended": len(trainer.episodes)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_480)
    parser.add_argument("--num-envs", type=int, default=32, help="skrl's envs (ours: its default 32)")
    parser.add_argument("--sequence-length", type=int, default=64, help="skrl's BPTT length (ours: bptt_len 64)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=1, help="interleaved repeats of each (best and median)")
    parser.add_argument("--only", choices=("both", "skrl", "ours"), default="both")
    args = parser.parse_args()

    import skrl

    torch.set_num_threads(1)
    grid = FieldGrid.load()
    core = NavCore(4, grid=grid)  # compile / load the numba kernels before any timing
    core.reset(seed=0)
    core.step(np.zeros((4, 2)))
    cfg = PPOLSTMConfig(seed=args.seed)
    result: dict[str, Any] = {"steps": args.steps, "skrl_version": skrl.__version__, "torch": torch.__version__,
                              "torch_threads": torch.get_num_threads(), "python": platform.python_version(),
                              "ours_num_envs": cfg.num_envs, "skrl_num_envs": args.num_envs,
                              "skrl_sequence_length": args.sequence_length}
    libs = ("ours", "skrl") if args.only == "both" else (args.only,)
    walls: dict[str, list[float]] = {lib: [] for lib in libs}
    for r in range(args.repeats):  # interleaved, order flipped every repeat (ABBA): the machine is shared
        for lib in libs if r % 2 == 0 else libs[::-1]:
            if lib == "ours":
                wall, diagnostics = time_ours(grid, args.steps, args.seed)
            else:
                wall, diagnostics = time_skrl(grid, cfg, args.steps, args.num_envs, args.seed, args.sequence_length)
            walls[lib].append(wall)
            result.update(diagnostics)
    for lib, w in walls.items():
        result[f"{lib}_s"] = w
        result[f"{lib}_steps_per_s_best"] = args.steps / min(w)
        result[f"{lib}_steps_per_s_median"] = args.steps / statistics.median(w)
        result[f"{lib}_1M_steps_minutes_best"] = 1e6 / (args.steps / min(w)) / 60
    if args.only == "both":
        result["speedup_ours_vs_skrl_best"] = min(walls["skrl"]) / min(walls["ours"])
        result["speedup_ours_vs_skrl_median"] = statistics.median(walls["skrl"]) / statistics.median(walls["ours"])
        result["speedup_ours_vs_skrl_per_repeat"] = [b / a for a, b in zip(walls["ours"], walls["skrl"], strict=True)]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
