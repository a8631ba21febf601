"""The students of DAgger (:mod:`geomagnav.experiments.imitate`): the actor being taught, its optimizer and
observation statistics, and its fit to the teacher's labels by mean squared error on its Gaussian mean.

Two networks: the PPO-LSTM actor (whole episodes as sequences, BPTT from a zero state; with
``lstm_kernel: numba`` packed and fused: :mod:`geomagnav.agents.ppo_lstm.fused_actor`) and the memoryless
PPO actor (SB3's policy, fitted step by step).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from geomagnav.agents.hyperparameters import PPOHyperparameters
from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.ppo_lstm.agent import PPOLSTMAgent
from geomagnav.agents.ppo_lstm.fused_actor import NumbaActor, gather_normalized, student_gradients
from geomagnav.agents.ppo_lstm.lstm_kernel import keep_freed_memory, lstm_packed
from geomagnav.agents.ppo_lstm.normalize import RunningMeanStd
from geomagnav.agents.ppo_lstm.policy import RecurrentActorCritic
from geomagnav.agents.sb3_ppo import OBS_CLIP, OBS_EPS, PPOConfig, SB3PPOPolicy, save_sb3_ppo, sb3_policy
from geomagnav.experiments import flatness
from geomagnav.experiments.imitation_config import ImitationConfig
from geomagnav.experiments.imitation_flights import LabelledEpisode


class Student:
    """The actor being taught, its optimizer and observation statistics. Subclasses give the network
    (:meth:`_mean`, the Gaussian mean of inputs (T, B, D) already normalized) and the navigator it
    flies as (:attr:`agent`); the fit is shared, so both students learn from the same draws."""

    algorithm: str

    def __init__(self, obs_dim: int, icfg: ImitationConfig, clip_obs: float, norm_epsilon: float) -> None:
        self.icfg, self.clip_obs, self.norm_epsilon = icfg, clip_obs, norm_epsilon
        self.obs_rms = RunningMeanStd((obs_dim,))
        self.params: list[torch.nn.Parameter] = []
        self.optimizer: torch.optim.Optimizer
        self.policy: torch.nn.Module  # the network, built by the subclass
        self.rounding_scale: np.ndarray | None = None
        """Per input, how far a float32 unit of the readings moves it (raw units): what the flatness penalty
        (``icfg.flatness``) needs, :func:`~geomagnav.experiments.flatness.rounding_scale`."""
        self._signs = torch.Generator()
        self.started_from_model = False
        """Whether the network and statistics are a trained model's (:meth:`start_from`), not fresh."""

    def _optimize(self, params: list[torch.nn.Parameter]) -> None:
        self.params = params
        self.optimizer = torch.optim.Adam(self.params, lr=self.icfg.learning_rate)

    @property
    def module(self) -> torch.nn.Module:
        """The network whose ``state_dict`` the checkpoint keeps: the subclass's ``policy``."""
        return self.policy

    @property
    def agent(self) -> Any:
        """The student as a navigator policy with SB3's ``predict`` on raw inputs."""
        raise NotImplementedError

    @property
    def pilot(self) -> Any:
        """What flies the student's rounds (``predict`` as :attr:`agent`'s): :attr:`agent` itself here."""
        return self.agent

    def _mean(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def start_from(self, agent: Any) -> None:
        """Take a trained model's network and observation statistics (``train --init``): DAgger fine-tunes it."""
        raise ValueError(f"--init: a {self.algorithm} student starts from a fresh network")

    def save(self, path: Path) -> None:
        raise NotImplementedError

    def fit(self, data: list[LabelledEpisode], samples: int, rng: np.random.Generator) -> float:
        """Masked MSE over ``samples`` episodes drawn from ``data`` (whole passes, shuffled, then part
        of one more); returns the mean loss per step."""
        passes = -(-samples // len(data))
        order = np.concatenate([rng.permutation(len(data)) for _ in range(passes)])[:samples]
        if self.icfg.flatness > 0:  # the penalty's signs from the run's own generator: a resumed run draws alike
            self._signs.manual_seed(int(rng.integers(2**63)))
        loss_sum, count = 0.0, 0
        for k in range(0, len(order), self.icfg.batch_episodes):
            self.optimizer.zero_grad()
            loss, n = self._gradients([data[j] for j in order[k:k + self.icfg.batch_episodes]])
            torch.nn.utils.clip_grad_norm_(self.params, self.icfg.max_grad_norm)
            self.optimizer.step()
            loss_sum += loss * n
            count += n
        return loss_sum / max(count, 1)

    def _gradients(self, batch: list[LabelledEpisode]) -> tuple[float, int]:
        """The gradient of :meth:`_batch_loss` (and the flatness penalty's) into the parameters' ``.grad``;
        returns the loss and steps."""
        loss, n = self._batch_loss(batch)
        if self.icfg.flatness > 0:
            loss = loss + self.icfg.flatness * self._flatness(batch)
        loss.backward()
        return float(loss.detach()), n

    def _flatness(self, batch: list[LabelledEpisode]) -> torch.Tensor:
        """The flatness penalty on ``batch``'s episodes: along each input's rounding scale
        (:func:`~geomagnav.experiments.flatness.penalty`) or each step's own rounding move
        (:func:`~geomagnav.experiments.flatness.penalty_along`), as ``icfg.flatness_along`` says."""
        if self.icfg.flatness_along == "rounding":
            return flatness.masked_mean_square(*self.rounding_change(batch), self.icfg.flatness_tail)
        if self.rounding_scale is None:
            raise RuntimeError("a flatness penalty needs the inputs' rounding scale (Student.rounding_scale)")
        x, _, mask = self._padded(batch)
        scale = torch.from_numpy((self.rounding_scale / np.sqrt(self.obs_rms.var + self.norm_epsilon))
                                 .astype(np.float32))
        return flatness.penalty(self._mean, torch.from_numpy(x), torch.from_numpy(mask), scale, self._signs,
                                self.icfg.flatness_tail)

    def rounding_change(self, batch: list[LabelledEpisode]) -> tuple[torch.Tensor, torch.Tensor]:
        """The change (T, B, 2) of the student's action along each step's own rounding move of ``batch``'s episodes
        (:func:`~geomagnav.experiments.flatness.change_along`, every step's move at once), padded to the longest,
        and the mask (T, B) of their real steps."""
        if any(e.moves is None for e in batch):
            raise RuntimeError("a flatness penalty along the rounding needs each episode's rounding moves")
        x, _, mask = self._padded(batch)
        std = np.sqrt(self.obs_rms.var + self.norm_epsilon)
        moves = np.zeros_like(x)
        for j, e in enumerate(batch):
            moves[:len(e.inputs), j] = e.moves / std
        return flatness.change_along(self._mean, torch.from_numpy(x), torch.from_numpy(moves)), torch.from_numpy(mask)

    def _padded(self, batch: list[LabelledEpisode]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Normalized inputs (T, B, D), labels (T, B, 2) and the mask (T, B) of ``batch``'s episodes, padded to the
        longest."""
        steps = max(len(e.inputs) for e in batch)
        x = np.zeros((steps, len(batch), batch[0].inputs.shape[1]), np.float32)
        y = np.zeros((steps, len(batch), 2), np.float32)
        mask = np.zeros((steps, len(batch)), np.float32)
        for j, e in enumerate(batch):
            x[:len(e.inputs), j] = self.obs_rms.normalize(e.inputs, self.clip_obs, self.norm_epsilon)
            y[:len(e.inputs), j], mask[:len(e.inputs), j] = e.labels, 1.0
        return x, y, mask

    def _batch_loss(self, batch: list[LabelledEpisode]) -> tuple[torch.Tensor, int]:
        """Mean squared error per step of the Gaussian mean on ``batch``'s episodes, padded to the
        longest, and the number of steps."""
        x, y, mask = self._padded(batch)
        mean = self._mean(torch.from_numpy(x))
        m = torch.from_numpy(mask)
        return ((mean - torch.from_numpy(y)).square().sum(-1) * m).sum() / m.sum(), int(m.sum())


class LSTMStudent(Student):
    """The PPO-LSTM actor (``--algo ppo-lstm``): whole episodes as sequences, BPTT from a zero state."""

    algorithm = "ppo-lstm"

    def __init__(self, obs_dim: int, cfg: PPOLSTMConfig, icfg: ImitationConfig) -> None:
        super().__init__(obs_dim, icfg, cfg.clip_obs, cfg.norm_epsilon)
        self.cfg = cfg
        self.policy = RecurrentActorCritic(obs_dim, 2, cfg)
        self._optimize([*self.policy.lstm_actor.parameters(), *self.policy.policy_net.parameters(),
                        *self.policy.action_net.parameters()])
        if cfg.lstm_kernel == "numba":
            keep_freed_memory()  # its batches' ~20 MB of work arrays, allocated every call

    @property
    def agent(self) -> PPOLSTMAgent:
        return PPOLSTMAgent(self.policy, self.obs_rms, self.cfg)

    @property
    def pilot(self) -> Any:
        """With ``lstm_kernel: numba`` (one LSTM layer, relu or tanh) the rounds are flown by the numba
        actor (:class:`~geomagnav.agents.ppo_lstm.fused_actor.NumbaActor`: :attr:`agent`'s actions up to float
        rounding, 0.57 against 0.98 ms a step for 512 vehicles); else by :attr:`agent`."""
        cfg = self.cfg
        if cfg.lstm_kernel != "numba" or cfg.n_lstm_layers != 1 or cfg.activation not in ("relu", "tanh"):
            return self.agent
        return NumbaActor(self.agent)

    def start_from(self, agent: PPOLSTMAgent) -> None:
        # the model's width is its inputs' (experiments.train.initial_agent checks they are these)
        try:
            self.policy.load_state_dict(agent.policy.state_dict())
        except RuntimeError as exc:
            raise ValueError(f"--init: the model's network differs from this config's: {exc}") from None
        if agent.obs_rms is None:
            raise ValueError("--init: the model keeps no input statistics; a DAgger student normalizes its inputs")
        self.obs_rms.load_state_dict(agent.obs_rms.state_dict())
        self.started_from_model = True

    def _mean(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.policy.lstm_actor(x)
        return self.policy.action_net(self.policy.policy_net(out))

    def _batch_loss(self, batch: list[LabelledEpisode]) -> tuple[torch.Tensor, int]:
        """:meth:`Student._batch_loss`; with ``lstm_kernel: numba`` the episodes go through the LSTM
        packed (their real steps only, :func:`~geomagnav.agents.ppo_lstm.lstm_kernel.lstm_packed`): the
        same loss, float rounding apart."""
        if self.cfg.lstm_kernel != "numba":
            return super()._batch_loss(batch)
        x, y, batch_sizes = self._packed(batch)
        out, _ = lstm_packed(self.policy.lstm_actor, x, batch_sizes)
        return (self.policy.action_net(self.policy.policy_net(out)) - y).square().sum(-1).mean(), len(x)

    def _gradients(self, batch: list[LabelledEpisode]) -> tuple[float, int]:
        """With ``lstm_kernel: numba`` (one LSTM layer, relu or tanh) forward and backward are one numba
        call (:func:`~geomagnav.agents.ppo_lstm.fused_actor.student_gradients`), the gradient of
        :meth:`_batch_loss` up to float rounding."""
        cfg = self.cfg
        if (cfg.lstm_kernel != "numba" or cfg.n_lstm_layers != 1 or cfg.activation not in ("relu", "tanh")
                or self.icfg.flatness > 0):  # the penalty goes through torch's autograd
            return super()._gradients(batch)
        x, y, batch_sizes = self._packed(batch)
        return student_gradients(self.policy, self.cfg.activation, x, batch_sizes, y), len(x)

    def _packed(self, batch: list[LabelledEpisode]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Normalized inputs (M, D) and labels (M, 2) of ``batch``'s episodes, longest first, packed
        time-major, and the episodes running at each step (T,)."""
        batch = sorted(batch, key=lambda e: -len(e.inputs))  # stable: equal lengths keep the draw's order
        lens = np.array([len(e.inputs) for e in batch])
        steps = np.arange(lens[0])[:, None]
        valid = steps < lens[None, :]
        idx = ((np.cumsum(lens) - lens)[None, :] + steps)[valid]  # row-major over (step, episode)
        rms = self.obs_rms  # normalize(x[idx]) in one pass, bit for bit
        x = gather_normalized(np.concatenate([e.inputs for e in batch]), idx, rms.mean,
                              np.sqrt(rms.var + self.norm_epsilon), float(self.clip_obs))
        ys = np.ascontiguousarray(np.concatenate([e.labels for e in batch])[idx], np.float32)
        return torch.from_numpy(x), torch.from_numpy(ys), torch.from_numpy(valid.sum(1))

    def save(self, path: Path) -> None:
        self.agent.save(path)


class MLPStudent(Student):
    """The memoryless PPO actor (``--algo ppo``): SB3's ActorCriticPolicy, so that the student loads as
    any ``ppo`` model; fitted step by step (the episodes only batch the steps)."""

    algorithm = "ppo"

    def __init__(self, obs_dim: int, cfg: PPOConfig, icfg: ImitationConfig) -> None:
        super().__init__(obs_dim, icfg, OBS_CLIP, OBS_EPS)
        self.cfg = cfg
        self.policy = sb3_policy(obs_dim, cfg.policy())
        self._optimize([*self.policy.mlp_extractor.policy_net.parameters(), *self.policy.action_net.parameters()])

    @property
    def agent(self) -> SB3PPOPolicy:
        return SB3PPOPolicy(self.policy, self.obs_rms.mean, self.obs_rms.var)

    def _mean(self, x: torch.Tensor) -> torch.Tensor:
        flat = x.reshape(-1, x.shape[-1])
        mean = self.policy.action_net(self.policy.mlp_extractor.forward_actor(flat))
        return mean.reshape(*x.shape[:-1], 2)

    def save(self, path: Path) -> None:
        save_sb3_ppo(path, self.policy, self.obs_rms.mean, self.obs_rms.var, self.cfg.policy())


STUDENTS: dict[str, tuple[type[Student], type[PPOHyperparameters]]] = {
    "ppo-lstm": (LSTMStudent, PPOLSTMConfig), "ppo": (MLPStudent, PPOConfig)}
"""``--algo`` -> the student and the config class of its network (``--config``)."""
