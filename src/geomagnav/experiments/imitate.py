"""DAgger: a map-free PPO-LSTM actor taught by a privileged teacher.

``geomagnav train --algo ppo-lstm --teacher filter-oracle --noise 100 --inputs estimator-uncertainty``

The teacher (``filter-oracle``: the true gradient, position and heading) flies well under 100 nT
noise; the student is the PPO-LSTM actor on the navigator's own inputs only (its observations,
actions and field fit: :mod:`geomagnav.inputs.features`), so at evaluation it is as map-free as any
learned navigator here. Training is DAgger (Ross et al., 2011): round 0 records the teacher flying
``num_envs`` vehicles for ``steps`` steps; every later round the *student* flies (so it learns to
recover from its own mistakes) while the teacher, run alongside on the same measurements, says what
it would do; the student is fitted to all rounds' teacher actions by mean squared error on its
Gaussian mean, whole episodes as sequences (BPTT through the episode from a zero state).

What the student can learn is the teacher's action as far as it follows from the student's own
inputs: in effect the regional field structure that the teacher's gradient encodes, learned from
training flights — as the weights of any trained policy are. The teacher may also be map-free
(``--teacher fit``, strapdown: :mod:`geomagnav.agents.classical.fit`): then every one of its moves
follows from what the student sees. A teacher that dead-reckons its own moves is told the student's
(:meth:`~geomagnav.agents.base.Navigator.taken`); the privileged ones read the true position instead.

Checkpoints: after each round the student, its optimizer, the observation statistics and every
round's student weights (a few hundred kB) are written atomically; ``--resume`` re-collects the
earlier rounds' data from them (collection is deterministic and fast) and continues, giving the same
model as an uninterrupted run.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import torch

from geomagnav.agents.base import Navigator
from geomagnav.agents.classical.filter_oracle import FilterOracle, MagneticFilterOracle
from geomagnav.agents.classical.fit import Fit
from geomagnav.agents.classical.kalman import Kalman
from geomagnav.agents.gated import MIN_DECIDE_STEP
from geomagnav.agents.hyperparameters import PPOHyperparameters
from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.ppo_lstm.agent import PPOLSTMAgent
from geomagnav.agents.ppo_lstm.checkpoint import read_checkpoint, restore_error, write_checkpoint
from geomagnav.agents.ppo_lstm.fused import NumbaActor, gather_normalized, student_gradients
from geomagnav.agents.ppo_lstm.lstm_kernel import keep_freed_memory, lstm_packed
from geomagnav.agents.ppo_lstm.normalize import RunningMeanStd
from geomagnav.agents.ppo_lstm.policy import RecurrentActorCritic
from geomagnav.agents.ppo_lstm.seeding import seed_everything
from geomagnav.agents.sb3_ppo import OBS_CLIP, OBS_EPS, PPOConfig, SB3PPOPolicy, save_sb3_ppo, sb3_policy
from geomagnav.envs import NavConfig
from geomagnav.experiments.train import (
    CARD_FORMAT,
    EpisodeLog,
    check_resume,
    env_options,
    resume_record,
    run_options,
    training_env,
    write_card,
)
from geomagnav.inputs.env import InputEnv
from geomagnav.inputs.kinds import input_kind

TEACHERS: dict[str, Callable[..., Navigator]] = {"filter-oracle": FilterOracle,
                                                 "magnetic-filter-oracle": MagneticFilterOracle,
                                                 # map-free: the filter's options are not its own
                                                 "fit": lambda **filter_options: Fit(),
                                                 "kalman": lambda **filter_options: Kalman()}


@dataclass(frozen=True)
class ImitationConfig:
    """DAgger settings (the student's network comes from a :class:`PPOLSTMConfig`)."""

    teacher: str = "filter-oracle"
    """The privileged navigator whose actions are the labels."""
    teacher_margin: float = 1.0
    """filter-oracle's pull-back of its aim along the estimate's long axis, in σ (0: straight at it)."""
    teacher_forgetting: float = 0.98
    """filter-oracle's forgetting per step."""
    teacher_linearization: str = "trapezoid"
    """filter-oracle's gradient of a past constraint: ``trapezoid`` or ``tangent``."""
    teacher_weave_deg: float = 20.0
    """filter-oracle's end-game weave across the target's line, degrees (0: none)."""
    lead: str = ""
    """A learned model (a shipped name or a card's path) that flies every episode from its start, teacher
    and student watching, its moves the labels there, until a noise-gated pair led by it would hand the
    vehicle over (:mod:`geomagnav.agents.gated`, a pair with ``line_fit``): for its first ``lead_steps`` steps.
    The start such a pair gives the student as its quiet member (``""``: none; ``train --lead``)."""
    lead_steps: int = 4
    """The steps of each episode that ``lead`` flies (the pair's ``decide_at_step``)."""
    num_envs: int = 512
    """Vehicles flown together in each round."""
    steps: int = 1000
    """Env steps of each vehicle per round (autoreset): ``num_envs × steps`` samples a round."""
    epochs_first: int = 8
    """Passes over the teacher's own round before the student first flies."""
    epochs: int = 4
    """After each later round: this many times its own number of episodes, drawn from all rounds."""
    batch_episodes: int = 64
    """Episodes per gradient step."""
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0

    def __post_init__(self) -> None:
        if self.lead_steps < MIN_DECIDE_STEP:  # no pair hands a vehicle over earlier: a start none gives
            raise ValueError(f"lead_steps must be at least {MIN_DECIDE_STEP} (a gate's earliest decision), "
                             f"got {self.lead_steps}")

    def rounds(self, timesteps: int) -> int:
        """Rounds (the teacher's first included) that collect at least ``timesteps`` samples."""
        return max(1, -(-int(timesteps) // (self.num_envs * self.steps)))


def collect(nav: NavConfig, inputs: str, icfg: ImitationConfig, seed: int, student: Any | None,
            log: EpisodeLog | None = None, t0: int = 0,
            env: InputEnv | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One round: inputs (T, N, D), teacher actions (T, N, 2) and episode starts (T, N).

    The teacher flies when ``student`` is None; otherwise the student flies and the teacher only
    labels; with ``icfg.lead`` that model flies each episode until its pair's gate would hand over (the
    labels there its moves; :attr:`ImitationConfig.lead`). Finished episodes go to ``log`` (timesteps
    counted from ``t0``). ``env``: the round's env (``training_env(icfg.num_envs, nav, inputs)``) to
    reuse, reset by ``seed`` as a new one would be (the same round, tested); building it costs seconds
    for the world's regions.
    """
    env = env if env is not None else training_env(icfg.num_envs, nav, inputs)
    core = env.env  # the teacher reads the truth from the core beneath the student's inputs
    teacher = TEACHERS[icfg.teacher](margin=icfg.teacher_margin, forgetting=icfg.teacher_forgetting,
                                     linearization=icfg.teacher_linearization, weave_deg=icfg.teacher_weave_deg)
    teacher.bind(core)
    lead = lead_navigator(icfg.lead, nav) if icfg.lead else None
    x = env.reset(seed=seed)
    n = icfg.num_envs
    start = np.ones(n, bool)
    t_state: Any = None
    s_state: Any = None
    l_state: Any = None
    handed = np.zeros(n, bool)  # per vehicle: the lead has handed its episode over
    ret, length = np.zeros(n), np.zeros(n, np.int64)
    xs, ys, starts = [], [], []
    for t in range(icfg.steps):
        label, t_state = teacher.predict(core.obs.copy(), t_state, start.copy())
        xs.append(np.asarray(x, np.float32))
        ys.append(label)
        starts.append(start.copy())
        action = label
        if student is not None:
            action, s_state = student.predict(x, s_state, start.copy(), deterministic=True)
        if lead is not None:
            # the lead runs every step (its memory must be the vehicle's when an episode begins) and flies
            # until the pair's gate would hand over; the student learns those steps as the lead's moves
            led, l_state = lead.predict(core.obs.copy(), l_state, start.copy(), deterministic=True)
            handed = np.where(start, False, handed) | (length >= icfg.lead_steps)
            leading = ~handed[:, None]
            action, ys[-1] = np.where(leading, led, action), np.where(leading, led, label)
        if student is not None or lead is not None:
            t_state = teacher.taken(t_state, action)  # a teacher that dead-reckons counts the move flown
        x, reward, terminated, truncated, info = env.step(action)
        start = np.asarray(terminated | truncated, bool)
        ret += reward
        length += 1
        if log is not None:
            for i in np.flatnonzero(start):
                log.episode(t0 + (t + 1) * n, int(i), bool(info["success"][i]), float(ret[i]), int(length[i]))
        ret[start], length[start] = 0.0, 0
    return np.stack(xs), np.stack(ys), np.stack(starts)


def lead_navigator(model: str, nav: NavConfig) -> LearnedNavigator:
    """The learned navigator of ``model`` (a shipped name or a card's path) that flies episodes' first
    steps: one model with a field estimator (a pair's member) that reads ``nav``'s sensor."""
    lead = load_learned_navigator("ppo-lstm", model, sensor=nav.sensor)
    if not isinstance(lead, LearnedNavigator) or lead.kind.long_fit is None:
        raise ValueError(f"a lead is one learned model with estimator inputs (a noise-gated pair's member), "
                         f"not {model}")
    return lead


def episodes(x: np.ndarray, y: np.ndarray, starts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cut a round (T, N, ·) into per-vehicle episodes (each begins at an episode start)."""
    out = []
    for i in range(x.shape[1]):
        cuts = [*np.flatnonzero(starts[:, i]), len(x)]
        out += [(x[a:b, i], y[a:b, i]) for a, b in itertools.pairwise(cuts) if b > a]
    return out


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

    def save(self, path: Path) -> None:
        raise NotImplementedError

    def fit(self, data: list[tuple[np.ndarray, np.ndarray]], samples: int, rng: np.random.Generator) -> float:
        """Masked MSE over ``samples`` episodes drawn from ``data`` (whole passes, shuffled, then part
        of one more); returns the mean loss per step."""
        passes = -(-samples // len(data))
        order = np.concatenate([rng.permutation(len(data)) for _ in range(passes)])[:samples]
        loss_sum, count = 0.0, 0
        for k in range(0, len(order), self.icfg.batch_episodes):
            self.optimizer.zero_grad()
            loss, n = self._gradients([data[j] for j in order[k:k + self.icfg.batch_episodes]])
            torch.nn.utils.clip_grad_norm_(self.params, self.icfg.max_grad_norm)
            self.optimizer.step()
            loss_sum += loss * n
            count += n
        return loss_sum / max(count, 1)

    def _gradients(self, batch: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, int]:
        """The gradient of :meth:`_batch_loss` into the parameters' ``.grad``; returns the loss and steps."""
        loss, n = self._batch_loss(batch)
        loss.backward()
        return float(loss.detach()), n

    def _batch_loss(self, batch: list[tuple[np.ndarray, np.ndarray]]) -> tuple[torch.Tensor, int]:
        """Mean squared error per step of the Gaussian mean on ``batch``'s episodes, padded to the
        longest, and the number of steps."""
        steps = max(len(a) for a, _ in batch)
        x = np.zeros((steps, len(batch), batch[0][0].shape[1]), np.float32)
        y = np.zeros((steps, len(batch), 2), np.float32)
        mask = np.zeros((steps, len(batch)), np.float32)
        for j, (xs, ys) in enumerate(batch):
            x[:len(xs), j] = self.obs_rms.normalize(xs, self.clip_obs, self.norm_epsilon)
            y[:len(xs), j], mask[:len(xs), j] = ys, 1.0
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
        actor (:class:`~geomagnav.agents.ppo_lstm.fused.NumbaActor`: :attr:`agent`'s actions up to float
        rounding, 0.57 against 0.98 ms a step for 512 vehicles); else by :attr:`agent`."""
        cfg = self.cfg
        if cfg.lstm_kernel != "numba" or cfg.n_lstm_layers != 1 or cfg.activation not in ("relu", "tanh"):
            return self.agent
        return NumbaActor(self.agent)

    def _mean(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.policy.lstm_actor(x)
        return self.policy.action_net(self.policy.policy_net(out))

    def _batch_loss(self, batch: list[tuple[np.ndarray, np.ndarray]]) -> tuple[torch.Tensor, int]:
        """:meth:`Student._batch_loss`; with ``lstm_kernel: numba`` the episodes go through the LSTM
        packed (their real steps only, :func:`~geomagnav.agents.ppo_lstm.lstm_kernel.lstm_packed`): the
        same loss, float rounding apart."""
        if self.cfg.lstm_kernel != "numba":
            return super()._batch_loss(batch)
        x, y, batch_sizes = self._packed(batch)
        out, _ = lstm_packed(self.policy.lstm_actor, x, batch_sizes)
        return (self.policy.action_net(self.policy.policy_net(out)) - y).square().sum(-1).mean(), len(x)

    def _gradients(self, batch: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, int]:
        """With ``lstm_kernel: numba`` (one LSTM layer, relu or tanh) forward and backward are one numba
        call (:func:`~geomagnav.agents.ppo_lstm.fused.student_gradients`), the gradient of
        :meth:`_batch_loss` up to float rounding."""
        cfg = self.cfg
        if cfg.lstm_kernel != "numba" or cfg.n_lstm_layers != 1 or cfg.activation not in ("relu", "tanh"):
            return super()._gradients(batch)
        x, y, batch_sizes = self._packed(batch)
        return student_gradients(self.policy, self.cfg.activation, x, batch_sizes, y), len(x)

    def _packed(self, batch: list[tuple[np.ndarray, np.ndarray]]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Normalized inputs (M, D) and labels (M, 2) of ``batch``'s episodes, longest first, packed
        time-major, and the episodes running at each step (T,)."""
        batch = sorted(batch, key=lambda e: -len(e[0]))  # stable: equal lengths keep the draw's order
        lens = np.array([len(xs) for xs, _ in batch])
        steps = np.arange(lens[0])[:, None]
        valid = steps < lens[None, :]
        idx = ((np.cumsum(lens) - lens)[None, :] + steps)[valid]  # row-major over (step, episode)
        rms = self.obs_rms  # normalize(x[idx]) in one pass, bit for bit
        x = gather_normalized(np.concatenate([xs for xs, _ in batch]), idx, rms.mean,
                              np.sqrt(rms.var + self.norm_epsilon), float(self.clip_obs))
        ys = np.ascontiguousarray(np.concatenate([ys for _, ys in batch])[idx], np.float32)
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


def student_config(algorithm: str, config_path: Path | None, seed: int) -> PPOHyperparameters:
    """The network config of ``--algo``'s student from ``config_path`` (default Table 1's), with ``seed``."""
    if algorithm not in STUDENTS:
        raise ValueError(f"a DAgger student is {' or '.join(STUDENTS)}, not {algorithm!r}")
    cls = STUDENTS[algorithm][1]
    return (cls.from_yaml(config_path) if config_path else cls()).replace(seed=seed)


def _teacher_options(icfg: ImitationConfig) -> str:
    """The ``geomagnav train`` flags of the teacher's settings that differ from the defaults."""
    return "".join(f" --{k.replace('_', '-')} {v:g}" if isinstance(v, float) else f" --{k.replace('_', '-')} {v}"
                   for k, v in dataclasses.asdict(icfg).items()
                   if k.startswith("teacher_") and v != getattr(ImitationConfig, k))


def _recorded(icfg: ImitationConfig) -> dict[str, Any]:
    """The settings a card and a checkpoint record: the lead's only when there is one, so that the cards
    and checkpoints of runs without it read as before."""
    return {k: v for k, v in dataclasses.asdict(icfg).items() if icfg.lead or k not in ("lead", "lead_steps")}


CHECKPOINT = "imitation.pt"
CHECKPOINT_FORMAT = "geomagnav.imitation.checkpoint/1"
#: Keys every imitation checkpoint holds (those written before it had a format included).
CHECKPOINT_KEYS = ("policy", "optimizer", "obs_rms", "rng", "torch_rng", "done", "history")
DEFAULT_ROUNDS = 10
"""Rounds (the teacher's first included) of a run given no ``timesteps``."""


def imitate(out: Path, timesteps: int | None, seed: int, nav: NavConfig, inputs: str,
            config_path: Path | None = None, icfg: ImitationConfig | None = None, resume: bool = False,
            on_round: Callable[[int, int, float], None] | None = None, algorithm: str = "ppo-lstm") -> Path:
    """Teach the actor of ``algorithm`` (``ppo-lstm`` or the memoryless ``ppo``) by DAgger; writes
    ``ALGORITHM.safetensors`` and its card ``ALGORITHM.json`` into ``out``.

    ``timesteps`` counts the samples of all rounds (teacher's first included), rounded up to whole
    rounds; None: :data:`DEFAULT_ROUNDS` rounds. ``on_round(round, rounds, loss)`` is called after each round's fit.
    """
    icfg = icfg or ImitationConfig()
    if icfg.teacher not in TEACHERS:
        raise ValueError(f"unknown teacher {icfg.teacher!r}; choose from {', '.join(TEACHERS)}")
    if icfg.lead:
        lead_navigator(icfg.lead, nav)  # a missing model or another sensor's, refused before any work
    cfg = student_config(algorithm, config_path, seed)
    torch.set_num_threads(getattr(cfg, "num_threads", 1))
    seed_everything(seed)
    ck_path = out / CHECKPOINT
    # --algo only for the memoryless student, so that checkpoints from before it existed still resume
    algo = {"--algo": algorithm} if algorithm != "ppo-lstm" else {}
    options = run_options(nav, seed, inputs, **algo, **{"--teacher": icfg.teacher},
                          **{f"--{k.replace('_', '-')}" if k.startswith("teacher_") else f"imitation {k}": str(v)
                             for k, v in _recorded(icfg).items() if k != "teacher"})
    ck: dict[str, Any] | None = None
    if resume:
        if not (ck_path.exists() or ck_path.is_symlink()):
            raise ValueError(f"--resume: no imitation checkpoint in {out}")
        ck = read_checkpoint(ck_path, fmt=None, keys=CHECKPOINT_KEYS)
        stored = ck.get("resume") or {"config": ck.get("config")}
        check_resume(out, stored, resume_record(options, nav, cfg.to_dict(), 0))
        if timesteps is None:
            timesteps = stored.get("timesteps")
    rounds = DEFAULT_ROUNDS if timesteps is None else icfg.rounds(timesteps)
    if timesteps is None:
        timesteps = rounds * icfg.num_envs * icfg.steps
    out.mkdir(parents=True, exist_ok=True)
    obs_dim = input_kind(inputs).width
    make = STUDENTS[algorithm][0]
    student = make(obs_dim, cfg, icfg)
    rng = np.random.default_rng(seed)
    done, history, wall = 0, [], 0.0  # rounds fitted, the student weights each later round flew with
    if ck is not None:
        if rounds < int(ck["done"]):
            raise ValueError(f"--resume: --timesteps {timesteps} makes {rounds} rounds, fewer than the {ck['done']} "
                             f"the run in {out} has done")
        try:
            student.module.load_state_dict(ck["policy"])
            student.optimizer.load_state_dict(ck["optimizer"])
            student.obs_rms.load_state_dict(ck["obs_rms"])
            rng.bit_generator.state = ck["rng"]
            torch.set_rng_state(ck["torch_rng"])
            done, history, wall = int(ck["done"]), list(ck["history"]), float(ck.get("wall_s", 0.0))
        except (KeyError, TypeError, IndexError, AttributeError, RuntimeError, ValueError) as exc:
            raise restore_error(ck_path, exc) from None
    log = EpisodeLog(out, done * icfg.num_envs * icfg.steps if resume else None)
    data: list[tuple[np.ndarray, np.ndarray]] = []
    started = time.time()
    flyer = make(obs_dim, cfg, icfg)
    env = training_env(icfg.num_envs, nav, inputs)  # one for all rounds: each reset by its round's seed
    try:
        for r in range(rounds):
            if r < done:  # re-collect a finished round exactly as it was collected
                flies = None
                if r > 0:
                    flyer.module.load_state_dict(history[r - 1]["policy"])
                    flyer.obs_rms.load_state_dict(history[r - 1]["obs_rms"])
                    flies = flyer.pilot
                data += episodes(*collect(nav, inputs, icfg, seed * 1000 + r, flies, env=env))
                continue
            round_started = time.time()
            flies = None if r == 0 else student.pilot
            if r > 0:
                history.append({"policy": {k: v.clone() for k, v in student.module.state_dict().items()},
                                "obs_rms": student.obs_rms.state_dict()})
            # the log is the student's learning curve: the teacher's own round 0 is not in it
            rx, ry, rs = collect(nav, inputs, icfg, seed * 1000 + r, flies, log if r > 0 else None,
                                 r * icfg.num_envs * icfg.steps, env)
            if r == 0:
                student.obs_rms.update(rx.reshape(-1, obs_dim).astype(np.float64))
            new = episodes(rx, ry, rs)
            data += new
            # every round costs the same: passes over as many episodes as it added, drawn from all rounds
            loss = student.fit(data, (icfg.epochs_first if r == 0 else icfg.epochs) * len(new), rng)
            log.flush()
            done = r + 1
            wall += time.time() - round_started
            write_checkpoint({"format": CHECKPOINT_FORMAT, "policy": student.module.state_dict(),
                              "optimizer": student.optimizer.state_dict(), "obs_rms": student.obs_rms.state_dict(),
                              "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "done": done,
                              "history": history, "wall_s": wall, "config": cfg.to_dict(),
                              "resume": resume_record(options, nav, cfg.to_dict(), timesteps)}, ck_path)
            if on_round is not None:
                on_round(done, rounds, loss)
    finally:
        log.close()
    weights = out / f"{algorithm}.safetensors"
    student.save(weights)
    card = {
        "format": CARD_FORMAT, "algorithm": algorithm, "weights": weights.name, "inputs": inputs,
        "env": nav.as_dict(), "config": cfg.to_dict(), "seed": seed, "timesteps": rounds * icfg.num_envs * icfg.steps,
        "imitation": {"method": "dagger", **_recorded(icfg), "rounds": rounds},
        "train_wall_s": round(wall, 1), "session_wall_s": round(time.time() - started, 1),
        "trained_on": date.today().isoformat(),
        "command": f"geomagnav train --algo {algorithm} --teacher {icfg.teacher} --timesteps {timesteps} --seed {seed} "
                   f"--inputs {inputs}" + _teacher_options(icfg)
                   + (f" --lead {icfg.lead} --lead-steps {icfg.lead_steps}" if icfg.lead else "")
                   + (f" --config {config_path}" if config_path else "") + env_options(nav),
    }
    card_path = out / f"{algorithm}.json"
    write_card(card_path, card)
    return card_path
