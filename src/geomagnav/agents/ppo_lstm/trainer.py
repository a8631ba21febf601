"""Recurrent PPO (PPO-LSTM) trainer on a :class:`~geomagnav.envs.protocol.BatchedEnv`.

Algorithm as sb3-contrib's ``RecurrentPPO`` + SB3 ``VecNormalize`` (obs only), re-written for speed
(results are the same up to float rounding). The trainer composes its parts:

- :mod:`.rollout`: collecting a rollout into a buffer, GAE(lambda) (:class:`RolloutCollector`);
- :mod:`.update`: the PPO minibatch update on one flat parameter tensor (:class:`PPOUpdate`);
- :mod:`.checkpoint` and :mod:`.seeding`: the checkpoint file and the global RNG state in it;
- :mod:`.signals`: SIGINT / SIGTERM stop training after the current update, with a checkpoint;

and holds what joins them: the learning-rate schedule, the counters, the learning curve, and the
checkpoint's contents (:meth:`PPOLSTMTrainer.checkpoint_state`).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from geomagnav.envs.protocol import BatchedEnv

from .agent import PPOLSTMAgent
from .checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_NAME,
    episodes_from_columns,
    episodes_to_columns,
    from_safe,
    read_checkpoint,
    restore_error,
    to_safe,
    write_checkpoint,
)
from .config import PPOLSTMConfig
from .normalize import RunningMeanStd
from .policy import RecurrentActorCritic, RecurrentState
from .records import EpisodeCallback, EpisodeRecord, UpdateCallback, UpdateStats
from .rollout import RolloutCollector
from .seeding import rng_state, seed_everything, set_rng_state
from .signals import StopSignals
from .update import PPOUpdate

log = logging.getLogger(__name__)


class PPOLSTMTrainer:
    """Train a :class:`RecurrentActorCritic` with PPO on ``env``.

    Args:
        env: a BatchedEnv; ``env.num_envs`` must equal ``config.num_envs``. If it has
            ``get_state()``/``set_state(state)``, checkpoints include its state so that resuming
            reproduces an uninterrupted run exactly.
        config: hyperparameters.
        on_episode: called with every finished episode.
        on_update: called after every update; returning ``False`` stops training.

    Side effects: ``torch.set_num_threads(config.num_threads)`` and ``seed_everything(config.seed)``.
    """

    def __init__(self, env: BatchedEnv, config: PPOLSTMConfig, *, on_episode: EpisodeCallback | None = None,
                 on_update: UpdateCallback | None = None) -> None:
        config.validate()
        if int(env.num_envs) != config.num_envs:
            raise ValueError(f"env.num_envs={env.num_envs} but config.num_envs={config.num_envs}")
        self.env = env
        self.config = config
        self.on_episode = on_episode
        self.on_update = on_update
        torch.set_num_threads(config.num_threads)
        seed_everything(config.seed)

        self.obs_dim = int(env.obs_dim)
        self.act_dim = int(env.act_dim)
        self.policy = RecurrentActorCritic(self.obs_dim, self.act_dim, config)
        self.update = PPOUpdate(self.policy, config)
        self.obs_rms = RunningMeanStd((self.obs_dim,)) if config.normalize_obs else None
        self.rollout = RolloutCollector(env, self.policy, self.obs_rms, config)

        self.num_timesteps = 0
        self.num_updates = 0
        self.num_episodes = 0
        self.episodes: list[EpisodeRecord] = []  # learning curve
        self.update_history: list[UpdateStats] = []
        self.timings = {"rollout_s": 0.0, "update_s": 0.0}
        self.interrupted: int | None = None  # signal number that stopped the last train()
        self._checkpointed_at = time.monotonic()  # wall clock of the last checkpoint (``checkpoint_every_s``)
        #: What the caller wants kept with the run (e.g. the options that built the env); saved in
        #: and restored from checkpoints. JSON-like values only (weights_only-loadable).
        self.run_info: dict[str, Any] = {}

    @property
    def optimizer(self) -> torch.optim.Optimizer:
        return self.update.optimizer

    # ---------------------------------------------------------------------------- public
    @property
    def agent(self) -> PPOLSTMAgent:
        """An evaluator sharing this trainer's network and normalizer (SB3 ``predict``)."""
        return PPOLSTMAgent(self.policy, self.obs_rms, self.config)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """See :meth:`PPOLSTMAgent.predict`."""
        return self.agent.predict(observation, state, episode_start, deterministic)

    def load_actor(self, agent: PPOLSTMAgent) -> None:
        """Start from ``agent``'s network and observation statistics (same architecture and inputs):
        fine-tuning a trained actor, e.g. a DAgger student whose critic was never trained (see
        ``actor_warmup_updates``). Call before :meth:`train`."""
        if agent.obs_dim != self.obs_dim or agent.act_dim != self.act_dim:
            raise ValueError(f"the initial model has {agent.obs_dim} inputs and {agent.act_dim} actions; "
                             f"this env {self.obs_dim} and {self.act_dim}")
        try:
            self.policy.load_state_dict(agent.policy.state_dict())  # copies into the flat parameter views
        except RuntimeError as exc:
            raise ValueError(f"the initial model's network differs from this config's: {exc}") from None
        if self.obs_rms is not None and agent.obs_rms is not None:
            self.obs_rms.load_state_dict(agent.obs_rms.state_dict())

    def save_model(self, path: str | Path, extra_metadata: dict[str, str] | None = None) -> Path:
        """Write the final model (safetensors, no pickle); load it with ``PPOLSTMAgent.load``."""
        meta = {"num_timesteps": str(self.num_timesteps), "seed": str(self.config.seed),
                "train_wall_s": f"{self.timings['rollout_s'] + self.timings['update_s']:.1f}"}
        meta.update(extra_metadata or {})
        return self.agent.save(path, meta)

    def train(self, total_timesteps: int | None = None) -> PPOLSTMTrainer:
        """Collect and update until ``num_timesteps >= total_timesteps`` (default: the config's).

        The target counts samples since the start of training (a resumed trainer continues to
        it). With ``config.checkpoint_dir`` set, a checkpoint is written after an update when
        either interval has passed (``checkpoint_every`` updates, ``checkpoint_every_s`` seconds
        since the last checkpoint or the start of this call); writing one draws no random numbers,
        so a run's results are the same with any intervals. On SIGINT/SIGTERM the current update
        finishes, a checkpoint is written (when ``config.checkpoint_dir`` is set), and
        ``KeyboardInterrupt`` (SIGINT) or ``SystemExit(128 + signum)`` (SIGTERM) is raised.
        """
        target = self.config.total_timesteps if total_timesteps is None else int(total_timesteps)
        self.interrupted = None
        self._checkpointed_at = time.monotonic()
        with StopSignals() as signals:
            if self.rollout.obs is None:
                self.rollout.start(self.config.seed)
            while self.num_timesteps < target:
                stats = self._iteration()
                self.update_history.append(stats)
                stop = self.on_update is not None and self.on_update(stats) is False
                if self._checkpoint_due():
                    self.save_checkpoint()
                if signals.received is not None:
                    self.interrupted = signals.received
                    if self.config.checkpoint_dir:
                        path = self.save_checkpoint()
                        log.warning("signal %d: checkpoint written to %s", signals.received, path)
                    break
                if stop:
                    break
        if self.interrupted is not None:
            StopSignals.raise_for(self.interrupted)
        return self

    # ---------------------------------------------------------------------------- one update
    def learning_rate(self) -> float:
        """The learning rate of the next update: constant, or linear in the samples collected so far."""
        cfg = self.config
        if cfg.learning_rate_final is None:
            return cfg.learning_rate
        progress = min(1.0, self.num_timesteps / cfg.total_timesteps)
        return cfg.learning_rate + progress * (cfg.learning_rate_final - cfg.learning_rate)

    def _collect_rollout(self) -> None:
        self.rollout.collect(self._record_episodes)
        self.num_timesteps += self.config.n_steps

    def _update(self) -> tuple[dict[str, float], int]:
        actor_weight = 0.0 if self.num_updates < self.config.actor_warmup_updates else 1.0
        return self.update.run(self.rollout.buffer, actor_weight)

    def _record_episodes(self, done: np.ndarray, info: dict[str, Any], steps_in_rollout: int) -> None:
        success = np.asarray(info.get("success", np.zeros_like(done)), bool)
        ret = np.asarray(info.get("episode_return", np.zeros(done.shape)), np.float64)
        length = np.asarray(info.get("episode_length", np.zeros(done.shape)), np.int64)
        ts = self.num_timesteps + steps_in_rollout
        for k in np.flatnonzero(done):
            rec = EpisodeRecord(ts, int(k), bool(success[k]), float(ret[k]), int(length[k]))
            self.episodes.append(rec)
            self.num_episodes += 1
            if self.on_episode is not None:
                self.on_episode(rec)

    def _iteration(self) -> UpdateStats:
        t0 = time.perf_counter()
        self._collect_rollout()
        t1 = time.perf_counter()
        self.update.set_learning_rate(self.learning_rate())
        losses, epochs_done = self._update()
        t2 = time.perf_counter()
        self.num_updates += 1
        self.timings["rollout_s"] += t1 - t0
        self.timings["update_s"] += t2 - t1
        buf = self.rollout.buffer
        values = buf.values.numpy().ravel()
        returns = buf.returns.numpy().ravel()
        var_r = float(np.var(returns))
        ev = float("nan") if var_r == 0 else 1.0 - float(np.var(returns - values)) / var_r
        return UpdateStats(update=self.num_updates, timesteps=self.num_timesteps, explained_variance=ev,
                           std=float(torch.exp(self.policy.log_std.detach()).mean()), epochs_done=epochs_done,
                           rollout_s=t1 - t0, update_s=t2 - t1, fps=self.config.n_steps / (t2 - t0), **losses)

    # ---------------------------------------------------------------------------- checkpoints
    def _checkpoint_due(self) -> bool:
        """Whether an automatic checkpoint is due after the update just done (see :meth:`train`)."""
        cfg = self.config
        if not cfg.checkpoint_dir:
            return False
        by_updates = cfg.checkpoint_every > 0 and self.num_updates % cfg.checkpoint_every == 0
        by_time = cfg.checkpoint_every_s is not None and \
            time.monotonic() - self._checkpointed_at >= cfg.checkpoint_every_s
        return by_updates or by_time

    def checkpoint_state(self) -> dict[str, Any]:
        """Everything needed to continue training exactly (tensors, numbers, strings, lists)."""
        env_state = None
        get_state = getattr(self.env, "get_state", None)
        if callable(get_state):
            env_state = to_safe(get_state())
        ro, st = self.rollout, self.rollout.state
        carry = None
        if ro.obs is not None:
            carry = {"obs": ro.obs.clone(),
                     "episode_start": torch.from_numpy(ro.episode_start.copy()),
                     "h_pi": st.pi[0].clone(), "c_pi": st.pi[1].clone(),
                     "h_vf": None if st.vf is None else st.vf[0].clone(),
                     "c_vf": None if st.vf is None else st.vf[1].clone()}
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "policy": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "obs_rms": None if self.obs_rms is None else self.obs_rms.state_dict(),
            "rng": rng_state(),
            "num_timesteps": self.num_timesteps,
            "num_updates": self.num_updates,
            "num_episodes": self.num_episodes,
            "timings": dict(self.timings),
            "episodes": episodes_to_columns(self.episodes),
            "update_history": [dataclasses.asdict(s) for s in self.update_history],
            "rollout": carry,
            "env_state": env_state,
            "run_info": dict(self.run_info),
        }

    def save_checkpoint(self, path: str | Path | None = None) -> Path:
        """Write :meth:`checkpoint_state` atomically (default ``checkpoint_dir/checkpoint.pt``)."""
        if path is None:
            if not self.config.checkpoint_dir:
                raise ValueError("no checkpoint path given and config.checkpoint_dir is not set")
            path = Path(self.config.checkpoint_dir) / CHECKPOINT_NAME
        written = write_checkpoint(self.checkpoint_state(), path)
        self._checkpointed_at = time.monotonic()  # the next interval counts from the end of this write
        return written

    def load_checkpoint(self, path: str | Path) -> None:
        """Restore a checkpoint written by :meth:`save_checkpoint` (checked, ``weights_only`` load).

        The env state is restored when the env has ``set_state`` and the checkpoint holds one;
        otherwise the env is reset (seeded by ``seed + num_updates``) and the LSTM states zeroed,
        so training continues but no longer reproduces the uninterrupted run. A damaged file is a
        ``ValueError`` naming it.
        """
        ck = read_checkpoint(path)
        if (ck["obs_dim"], ck["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"{path}: checkpoint dims {(ck['obs_dim'], ck['act_dim'])} != env "
                             f"{(self.obs_dim, self.act_dim)}")
        try:
            self._restore(ck)
        except (KeyError, TypeError, IndexError, AttributeError, RuntimeError, ValueError) as exc:
            raise restore_error(path, exc) from None

    def _restore(self, ck: dict[str, Any]) -> None:
        self.policy.load_state_dict(ck["policy"])
        self.optimizer.load_state_dict(ck["optimizer"])
        if self.obs_rms is not None and ck["obs_rms"] is not None:
            self.obs_rms.load_state_dict(ck["obs_rms"])
        self.num_timesteps = int(ck["num_timesteps"])
        self.num_updates = int(ck["num_updates"])
        self.num_episodes = int(ck["num_episodes"])
        self.timings = {k: float(v) for k, v in ck["timings"].items()}
        self.episodes = episodes_from_columns(ck["episodes"])
        self.update_history = [UpdateStats(**s) for s in ck["update_history"]]
        self.run_info = dict(ck.get("run_info") or {})
        set_state = getattr(self.env, "set_state", None)
        carry, ro = ck["rollout"], self.rollout
        if carry is not None and ck["env_state"] is not None and callable(set_state):
            set_state(from_safe(ck["env_state"]))
            ro.obs = carry["obs"]
            ro.episode_start = carry["episode_start"].numpy().copy()
            vf = None if carry["h_vf"] is None else (carry["h_vf"], carry["c_vf"])
            ro.state = RecurrentState((carry["h_pi"], carry["c_pi"]), vf)
        elif carry is not None:
            log.warning("env has no get_state/set_state: resetting it; the resumed run will differ")
            ro.start(self.config.seed + self.num_updates)
        else:
            ro.obs = None
        set_rng_state(ck["rng"])

    @classmethod
    def resume(cls, path: str | Path, env: BatchedEnv, *, on_episode: EpisodeCallback | None = None,
               on_update: UpdateCallback | None = None, **config_changes: Any) -> PPOLSTMTrainer:
        """A trainer rebuilt from a checkpoint's config (optionally changed, e.g.
        ``total_timesteps`` or ``checkpoint_dir``) with its full state restored. A checkpoint whose config
        lacks a setting of today's (written by an older geomagnav) is refused: it would go on otherwise than
        it ran."""
        ck = read_checkpoint(path)
        stored = ck["config"] if isinstance(ck["config"], dict) else {}
        missing = [f.name for f in dataclasses.fields(PPOLSTMConfig) if f.name not in stored]
        if stored and missing:
            raise ValueError(f"checkpoint {path} was written by an older geomagnav (its config has no "
                             f"{missing[0]!r}); start a new run")
        try:
            config = PPOLSTMConfig.from_dict({**ck["config"], **config_changes})
        except (TypeError, ValueError, AttributeError) as exc:
            raise restore_error(path, exc) from None
        trainer = cls(env, config, on_episode=on_episode, on_update=on_update)
        trainer.load_checkpoint(path)
        return trainer
