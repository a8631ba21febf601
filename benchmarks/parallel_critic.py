"""Does the PPO-LSTM update get faster with the critic's half on the second core? (issue 5): no.

The actor and critic have disjoint parameters (separate LSTMs and MLPs), so each minibatch's
gradient splits exactly: the actor's loss (clipped surrogate + entropy) and the critic's
(vf_coef · value loss) can be back-propagated apart and summed into the one flat gradient before
the global norm clip and Adam. This script runs the critic's half

- ``thread``: in a second Python thread (torch releases the GIL inside each op), or
- ``process``: in a forked process that shares the flat parameters, gradient and rollout buffers
  through shared memory and gets each minibatch's indices over a pipe,

against the trainer as shipped, same seed and config (Table 1, 32 envs, navigator features), in
alternation, and checks that the parameters after training are bit-identical.

Run: ``.venv/bin/python benchmarks/parallel_critic.py --mode process --updates 10 --pairs 4``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from geomagnav.agents.ppo_lstm import PPOLSTMConfig, PPOLSTMTrainer
from geomagnav.agents.ppo_lstm.update import build_sequences
from geomagnav.envs import NavConfig
from geomagnav.experiments.train import training_env


def critic_half(trainer: PPOLSTMTrainer, mb: tuple[torch.Tensor, ...]) -> float:
    """Back-propagate vf_coef · value loss of minibatch ``mb`` into the flat gradient; the loss."""
    cfg, policy, n = trainer.config, trainer.policy, trainer.config.n_steps
    buf = trainer.rollout.buffer
    flat, valid, flat0, vflat = mb
    assert policy.lstm_critic is not None and cfg.clip_range_vf is None
    obs = buf.obs.reshape(n, trainer.obs_dim)[flat]
    y, _ = policy.lstm_critic(obs, buf.stored_states(flat0).vf)
    pos = valid.reshape(-1).nonzero().squeeze(1)
    values = policy._value_from_latent(y.reshape(valid.numel(), -1).index_select(0, pos))
    v_loss = (buf.returns.reshape(n)[vflat] - values).square().mean()
    (cfg.vf_coef * v_loss).backward()
    return float(v_loss.detach())


def _serve(conn: Any, trainer: PPOLSTMTrainer) -> None:
    torch.set_num_threads(1)
    while (msg := conn.recv()) is not None:
        conn.send(critic_half(trainer, tuple(torch.from_numpy(a) for a in msg)))


class SplitTrainer(PPOLSTMTrainer):
    """The shipped trainer with the critic's half of every minibatch computed elsewhere."""

    mode = "thread"

    def _start_worker(self) -> tuple[Callable[[tuple[torch.Tensor, ...]], None], Callable[[], float]]:
        if self.mode == "thread":
            jobs: queue.SimpleQueue = queue.SimpleQueue()
            done: queue.SimpleQueue = queue.SimpleQueue()

            def loop() -> None:
                torch.set_num_threads(1)
                while True:
                    done.put(critic_half(self, jobs.get()))

            threading.Thread(target=loop, daemon=True).start()
            return jobs.put, done.get
        buf = self.rollout.buffer
        for t in (self.update.flat_param.data, self.update.flat_param.grad, buf.obs, buf.h_vf, buf.c_vf):
            t.share_memory_()
        buf.returns = buf.returns.share_memory_()
        parent, child = mp.Pipe()
        mp.get_context("fork").Process(target=_serve, args=(child, self), daemon=True).start()
        child.close()
        self._conn = parent
        return (lambda mb: parent.send(tuple(t.numpy() for t in mb))), parent.recv

    def _collect_rollout(self) -> None:
        buf = self.rollout.buffer
        shared = buf.returns
        super()._collect_rollout()
        if shared.is_shared():  # keep the buffer the worker process reads
            shared.copy_(buf.returns)
            buf.returns = shared

    def _update(self) -> tuple[dict[str, float], int]:
        if not hasattr(self, "_worker"):
            self._worker = self._start_worker()
        submit, result = self._worker
        cfg, buf, policy, n = self.config, self.rollout.buffer, self.policy, self.config.n_steps
        flat_grad = self.update.check_flat_views()
        obs_all = buf.obs.reshape(n, self.obs_dim)
        for _epoch in range(cfg.n_epochs):
            for mb in self.update.minibatches(*build_sequences(buf.episode_start, cfg.bptt_len)):
                flat, valid, flat0, vflat = mb
                flat_grad.zero_()
                submit(mb)
                out, _ = policy.lstm_actor(obs_all[flat], buf.stored_states(flat0).pi)
                pos = valid.reshape(-1).nonzero().squeeze(1)
                mean = policy.action_net(policy.policy_net(out.reshape(valid.numel(), -1).index_select(0, pos)))
                adv = buf.advantages.reshape(n)[vflat]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                ratio = torch.exp(policy.log_prob(mean, buf.actions.reshape(n, self.act_dim)[vflat])
                                  - buf.log_probs.reshape(n)[vflat])
                clipped = torch.clamp(ratio, 1.0 - cfg.clip_range, 1.0 + cfg.clip_range)
                pg_loss = -torch.min(adv * ratio, adv * clipped).mean()
                (pg_loss - cfg.ent_coef * policy.entropy()).backward()
                result()
                norm = torch.linalg.vector_norm(flat_grad)
                flat_grad.mul_(torch.clamp(cfg.max_grad_norm / (norm + 1e-6), max=1.0))
                self.optimizer.step()
        nan = float("nan")  # the diagnostics are not what is measured here
        return dict.fromkeys(("policy_loss", "value_loss", "entropy_loss", "approx_kl", "clip_fraction"), nan), \
            cfg.n_epochs

    def close(self) -> None:
        if hasattr(self, "_conn"):
            self._conn.send(None)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--mode", choices=("thread", "process"), default="process")
    p.add_argument("--updates", type=int, default=10, help="updates of 2048 samples per run")
    p.add_argument("--pairs", type=int, default=4, help="alternating (shipped, split) pairs")
    args = p.parse_args()
    cfg = PPOLSTMConfig.from_yaml("configs/ppo_lstm.yaml")
    SplitTrainer.mode = args.mode
    rates: dict[str, list[float]] = {"shipped": [], args.mode: []}
    params: dict[str, torch.Tensor] = {}
    for _ in range(args.pairs):
        for label, cls in (("shipped", PPOLSTMTrainer), (args.mode, SplitTrainer)):
            trainer = cls(training_env(cfg.num_envs, NavConfig(), "navigator-features"), cfg)
            t = time.perf_counter()
            trainer.train(cfg.n_steps * args.updates)
            rates[label].append(cfg.n_steps * args.updates / (time.perf_counter() - t))
            params[label] = trainer.update.flat_param.detach().clone()
            if isinstance(trainer, SplitTrainer):
                trainer.close()
    for label, r in rates.items():
        print(f"{label:8s} steps/s: {', '.join(f'{x:.0f}' for x in r)} (median {np.median(r):.0f})")
    print("parameters bit-identical:", torch.equal(params["shipped"], params[args.mode]))


if __name__ == "__main__":
    main()
