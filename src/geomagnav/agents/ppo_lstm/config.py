"""Hyperparameters of the recurrent PPO trainer, with the paper's Table 1 values as defaults.

The dataclass is flat (``cfg.gamma``, ``cfg.lstm_hidden_size``); the YAML file groups the same keys
into sections (``policy``, ``ppo``, ``normalization``, ``run``) so that it reads like Table 1. Every
field names its section in its ``metadata``; :func:`PPOLSTMConfig.from_yaml` rejects unknown
sections, unknown keys and keys placed in the wrong section with an error that names them.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

#: Order of the YAML sections, and what each one holds.
SECTIONS: dict[str, str] = {
    "policy": "network architecture (sb3-contrib RecurrentActorCriticPolicy layout)",
    "ppo": "PPO / GAE update (Table 1)",
    "normalization": "running observation normalization (SB3 VecNormalize, obs only)",
    "run": "budget, vectorization, seeding, threads and checkpoints",
}

ACTIVATIONS = ("relu", "tanh")


def _f(default: Any, section: str) -> Any:
    """A dataclass field that remembers which YAML section it belongs to."""
    return field(default=default, metadata={"section": section})


@dataclass
class PPOLSTMConfig:
    """Recurrent PPO settings; defaults are the paper's Table 1 (Zhang et al., Sensors 2025).

    Units: steps are environment transitions of one vehicle; "samples" are steps summed over the
    ``num_envs`` vehicles stepped together.
    """

    # ----------------------------------------------------------------------------- policy
    # Units per LSTM layer (Table 1: 64).
    lstm_hidden_size: int = _f(64, "policy")
    # Stacked LSTM layers (Table 1: 1).
    n_lstm_layers: int = _f(1, "policy")
    # One LSTM feeding both heads; as in sb3-contrib the value loss then does not train it
    # (the critic sees a detached copy). Default False = sb3-contrib's default layout.
    shared_lstm: bool = _f(False, "policy")
    # A separate LSTM for the critic (sb3-contrib default True). With both flags False the critic
    # gets a Linear(obs_dim, lstm_hidden_size) instead, exactly like sb3-contrib.
    enable_critic_lstm: bool = _f(True, "policy")
    # Hidden layer widths of the actor MLP on top of the actor LSTM output (Table 1: [64, 64]).
    net_arch_pi: list[int] = field(default_factory=lambda: [64, 64], metadata={"section": "policy"})
    # Hidden layer widths of the critic MLP on top of the critic LSTM output (Table 1: [64, 64]).
    net_arch_vf: list[int] = field(default_factory=lambda: [64, 64], metadata={"section": "policy"})
    # Activation after each MLP hidden layer: "relu" (Table 1) or "tanh" (SB3's default).
    activation: str = _f("relu", "policy")
    # Initial value of the state-independent log standard deviation of the Gaussian (Table 1: -2).
    log_std_init: float = _f(-2.0, "policy")
    # SB3's orthogonal init of the MLPs and heads (gains sqrt(2), 0.01, 1); Table 1: off.
    ortho_init: bool = _f(False, "policy")

    # -------------------------------------------------------------------------------- ppo
    # Discount factor per step (Table 1: 0.995).
    gamma: float = _f(0.995, "ppo")
    # GAE(lambda) trace decay (Table 1: 0.95).
    gae_lambda: float = _f(0.95, "ppo")
    # PPO ratio clip epsilon (Table 1: 0.2).
    clip_range: float = _f(0.2, "ppo")
    # Value clip around the rollout values, in return units; None = no clipping (SB3 default).
    clip_range_vf: float | None = _f(None, "ppo")
    # Normalize advantages per minibatch to zero mean and unit std (SB3 default True).
    normalize_advantage: bool = _f(True, "ppo")
    # Adam learning rate (Table 1: 1.0881e-4, constant).
    learning_rate: float = _f(1.0881e-4, "ppo")
    # If set, the learning rate falls linearly from ``learning_rate`` at step 0 to this value at
    # ``total_timesteps`` (SB3's linear schedule), set before each update; None = constant (Table 1).
    learning_rate_final: float | None = _f(None, "ppo")
    # Adam epsilon; SB3 policies use 1e-5 instead of torch's 1e-8.
    adam_eps: float = _f(1e-5, "ppo")
    # Entropy bonus coefficient (Table 1: 3.65e-6).
    ent_coef: float = _f(3.65e-6, "ppo")
    # Value loss coefficient (Table 1: 0.462).
    vf_coef: float = _f(0.462, "ppo")
    # Global L2 norm limit of the gradient (Table 1: 0.8).
    max_grad_norm: float = _f(0.8, "ppo")
    # Passes over each rollout (Table 1: 20).
    n_epochs: int = _f(20, "ppo")
    # Samples per update, summed over all envs (Table 1: 2048); each env runs
    # n_steps // num_envs steps per rollout.
    n_steps: int = _f(2048, "ppo")
    # Samples per minibatch (Table 1: 512). Every minibatch holds exactly this many samples
    # (the last one of an epoch the remainder when n_steps is not a multiple).
    batch_size: int = _f(512, "ppo")
    # Longest sequence (steps) the update back-propagates through: each env's rollout is split at
    # episode starts and after every bptt_len steps; a sequence that starts mid-episode starts
    # from the LSTM state stored during the rollout (as sb3-contrib does at its minibatch cuts).
    # None = no extra cut (sequences up to the rollout length, sb3-contrib-like). Measured: the
    # update's cost is flat for 8..64 and grows with longer sequences (padding, +40% for 128 with
    # 16 envs), oneDNN's LSTM cost being per sample, not per sequential step.
    bptt_len: int | None = _f(64, "ppo")
    # Updates at the start in which only the critic learns (the policy loss and entropy bonus are left
    # out of the loss): for a run that starts from a trained actor (``train --init``) and an untrained
    # critic, whose first advantages would otherwise be noise. 0 = none (Table 1).
    actor_warmup_updates: int = _f(0, "ppo")
    # Stop the epochs of an update early when the approximate KL exceeds 1.5 * target_kl;
    # None = never (SB3 default, Table 1).
    target_kl: float | None = _f(None, "ppo")

    # ---------------------------------------------------------------------- normalization
    # Normalize observations with running mean/var of all observations seen in training.
    normalize_obs: bool = _f(True, "normalization")
    # Normalized observations are clipped to [-clip_obs, clip_obs] (SB3 VecNormalize: 10).
    clip_obs: float = _f(10.0, "normalization")
    # Added to the variance before the square root (SB3 VecNormalize: 1e-8).
    norm_epsilon: float = _f(1e-8, "normalization")

    # -------------------------------------------------------------------------------- run
    # Training budget in samples (Table 1: 1,000,000).
    total_timesteps: int = _f(1_000_000, "run")
    # Vehicles stepped together. Must equal the BatchedEnv's num_envs and divide n_steps.
    # 32 chosen for speed (bench.py, PointNavEnv, 1 thread): the update costs the same for any
    # num_envs, the rollout per 2048 samples took 81 / 46 / 25 / 17 ms for 8 / 16 / 32 / 64 envs
    # (per-step Python+torch overhead is per call, not per env). 32 keeps each env's rollout
    # (n_steps // num_envs = 64 steps) as long as bptt_len; 64 would gain only ~4%.
    num_envs: int = _f(32, "run")
    # Seed of python's random, NumPy's global RNG and torch (seed_everything) and of env.reset.
    seed: int = _f(0, "run")
    # torch intra-op threads; 1 was measured faster than 2 for these tiny matrices.
    num_threads: int = _f(1, "run")
    # Write a checkpoint every this many updates (0 = only on SIGINT/SIGTERM and on request).
    checkpoint_every: int = _f(50, "run")
    # Folder of the checkpoint file (checkpoint.pt); None = no automatic checkpoints.
    checkpoint_dir: str | None = _f(None, "run")

    # ------------------------------------------------------------------------- behaviour
    def __post_init__(self) -> None:
        self.validate()

    @property
    def rollout_steps(self) -> int:
        """Steps per env per rollout: ``n_steps // num_envs``."""
        return self.n_steps // self.num_envs

    def validate(self) -> None:
        """Raise ``ValueError`` for inconsistent or out-of-range settings."""
        errors: list[str] = []

        def need(ok: bool, msg: str) -> None:
            if not ok:
                errors.append(msg)

        need(self.lstm_hidden_size >= 1, "lstm_hidden_size must be >= 1")
        need(self.n_lstm_layers >= 1, "n_lstm_layers must be >= 1")
        need(not (self.shared_lstm and self.enable_critic_lstm),
             "shared_lstm and enable_critic_lstm are exclusive (as in sb3-contrib)")
        need(all(int(w) >= 1 for w in self.net_arch_pi), "net_arch_pi widths must be >= 1")
        need(all(int(w) >= 1 for w in self.net_arch_vf), "net_arch_vf widths must be >= 1")
        need(self.activation in ACTIVATIONS, f"activation must be one of {ACTIVATIONS}")
        need(0.0 <= self.gamma <= 1.0, "gamma must be in [0, 1]")
        need(0.0 <= self.gae_lambda <= 1.0, "gae_lambda must be in [0, 1]")
        need(self.clip_range > 0.0, "clip_range must be > 0")
        need(self.clip_range_vf is None or self.clip_range_vf > 0.0, "clip_range_vf must be > 0 or null")
        need(self.learning_rate > 0.0, "learning_rate must be > 0")
        need(self.learning_rate_final is None or self.learning_rate_final >= 0.0, "learning_rate_final must be >= 0")
        need(self.max_grad_norm > 0.0, "max_grad_norm must be > 0")
        need(self.n_epochs >= 1, "n_epochs must be >= 1")
        need(self.num_envs >= 1, "num_envs must be >= 1")
        need(self.n_steps >= 1 and self.n_steps % max(self.num_envs, 1) == 0,
             f"n_steps ({self.n_steps}) must be a positive multiple of num_envs ({self.num_envs})")
        need(1 <= self.batch_size <= self.n_steps, "batch_size must be in [1, n_steps]")
        need(self.bptt_len is None or self.bptt_len >= 1, "bptt_len must be >= 1 or null")
        need(self.target_kl is None or self.target_kl > 0.0, "target_kl must be > 0 or null")
        need(self.clip_obs > 0.0, "clip_obs must be > 0")
        need(self.norm_epsilon >= 0.0, "norm_epsilon must be >= 0")
        need(self.total_timesteps >= 0, "total_timesteps must be >= 0")
        need(self.num_threads >= 1, "num_threads must be >= 1")
        need(self.checkpoint_every >= 0, "checkpoint_every must be >= 0")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            need(not (isinstance(v, float) and not math.isfinite(v)), f"{f.name} must be finite")
        if errors:
            raise ValueError("invalid PPOLSTMConfig: " + "; ".join(errors))

    # ------------------------------------------------------------------------ dict / yaml
    def to_dict(self) -> dict[str, Any]:
        """Flat ``{field: value}`` of plain Python types (JSON/YAML/torch weights_only safe)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def to_sections(self) -> dict[str, dict[str, Any]]:
        """``{section: {field: value}}``, the layout of ``configs/ppo_lstm.yaml``."""
        out: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
        for f in dataclasses.fields(self):
            out[f.metadata["section"]][f.name] = _plain(getattr(self, f.name))
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PPOLSTMConfig:
        """Build from a flat mapping; unknown keys raise ``ValueError``, values are type-checked."""
        return build_checked(cls, data)

    @classmethod
    def from_sections(cls, data: dict[str, Any]) -> PPOLSTMConfig:
        """Build from ``{section: {key: value}}``; unknown sections/keys raise ``ValueError``."""
        return cls.from_dict(flatten_sections(cls, data, SECTIONS, "PPO-LSTM config"))

    @classmethod
    def from_yaml(cls, path: str | Path) -> PPOLSTMConfig:
        """Load a sectioned YAML file such as ``configs/ppo_lstm.yaml``."""
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
        try:
            return cls.from_sections(data or {})
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def to_yaml(self, path: str | Path | None = None) -> str:
        """Sectioned YAML text (written to ``path`` when given); ``from_yaml`` reads it back."""
        text = yaml.safe_dump(self.to_sections(), sort_keys=False, default_flow_style=False)
        if path is not None:
            Path(path).write_text(text, encoding="utf-8")
        return text

    def replace(self, **changes: Any) -> PPOLSTMConfig:
        """A validated copy with some fields changed (unknown names raise ``ValueError``)."""
        data = self.to_dict()
        data.update(changes)
        return type(self).from_dict(data)


def build_checked(cls: type[Any], data: dict[str, Any]) -> Any:
    """``cls(**data)`` for a dataclass, with unknown keys a ``ValueError`` and values type-checked."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"unknown {cls.__name__} key(s) {unknown}; valid keys: {names}")
    return cls(**{k: _coerce(k, v, hints[k]) for k, v in data.items()})


def flatten_sections(cls: type, data: Any, sections: dict[str, str], label: str) -> dict[str, Any]:
    """``{section: {key: value}}`` -> ``{key: value}`` for a dataclass whose fields name their section in
    ``metadata["section"]``; unknown sections, unknown keys and misplaced keys raise ``ValueError``."""
    if not isinstance(data, dict):
        raise ValueError(f"{label} must be a mapping of sections {list(sections)}")
    section_of = {f.name: f.metadata["section"] for f in dataclasses.fields(cls)}
    flat: dict[str, Any] = {}
    for section, body in data.items():
        if section not in sections:
            hint = ""
            if section in section_of:
                hint = f" ('{section}' is a key of section '{section_of[section]}')"
            raise ValueError(f"unknown section '{section}' in {label}{hint}; valid sections: {list(sections)}")
        if body is None:
            continue
        if not isinstance(body, dict):
            raise ValueError(f"section '{section}' must be a mapping, got {type(body).__name__}")
        for key, value in body.items():
            if key not in section_of:
                valid = [k for k, s in section_of.items() if s == section]
                raise ValueError(f"unknown key '{key}' in section '{section}' of {label}; "
                                 f"valid keys there: {valid}")
            if section_of[key] != section:
                raise ValueError(f"key '{key}' belongs in section '{section_of[key]}', not '{section}'")
            flat[key] = value
    return flat


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, (list, tuple)) else v


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Check ``value`` against the field's annotation; accept ints for floats and '1e-4' strings
    (YAML 1.1 reads ``1e-4`` without a dot as a string)."""
    args = typing.get_args(hint)
    optional = type(None) in args
    base = next((a for a in args if a is not type(None)), hint) if args and optional else hint
    if value is None:
        if optional:
            return None
        raise ValueError(f"config key '{name}' must not be null")
    origin = typing.get_origin(base)
    if origin is list:
        (item,) = typing.get_args(base)
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"config key '{name}' must be a list, got {value!r}")
        return [_coerce(f"{name}[{i}]", v, item) for i, v in enumerate(value)]
    if base is bool:
        if not isinstance(value, bool):
            raise ValueError(f"config key '{name}' must be true/false, got {value!r}")
        return value
    if base is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ValueError(f"config key '{name}' must be an integer, got {value!r}")
        return value
    if base is float:
        if isinstance(value, bool):
            raise ValueError(f"config key '{name}' must be a number, got {value!r}")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
        raise ValueError(f"config key '{name}' must be a number, got {value!r}")
    if base is str:
        if not isinstance(value, str):
            raise ValueError(f"config key '{name}' must be a string, got {value!r}")
        return value
    return value
