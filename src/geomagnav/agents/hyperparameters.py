"""PPO hyperparameters shared by the memoryless (Stable-Baselines3) and the recurrent trainer, and the
sectioned YAML both configs are read from.

A config is a flat dataclass (``cfg.gamma``); its YAML file groups the same keys into sections
(``policy``, ``ppo``, ``run``, ...) so that it reads like the paper's Table 1. Every field names its
section in its ``metadata``; ``from_yaml`` rejects unknown sections, unknown keys and keys placed in the
wrong section with an error that names them. The defaults of :class:`PPOHyperparameters` are Table 1's
(Zhang et al., Sensors 2025), the one place they are written.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import yaml

from geomagnav.atomic import write_text_atomic
from geomagnav.reading import MiB, read_input

ACTIVATIONS = ("relu", "tanh")
#: Largest config file read (the shipped ones are ~3 kB).
CONFIG_MAX_BYTES = 1 * MiB
C = TypeVar("C", bound="SectionedConfig")


def section_field(default: Any, section: str) -> Any:
    """A dataclass field that remembers which YAML section it belongs to."""
    return field(default=default, metadata={"section": section})


@dataclass
class SectionedConfig:
    """A flat, validated dataclass read from and written to sectioned YAML (``SECTIONS``)."""

    SECTIONS: ClassVar[dict[str, str]] = {}
    """Order of the YAML sections, and what each one holds."""

    def __post_init__(self) -> None:
        self.validate()

    def problems(self) -> list[str]:
        """What is inconsistent or out of range (subclasses add theirs)."""
        return [f"{f.name} must be finite" for f in dataclasses.fields(self)
                if isinstance(getattr(self, f.name), float) and not math.isfinite(getattr(self, f.name))]

    def validate(self) -> None:
        """Raise ``ValueError`` for inconsistent or out-of-range settings."""
        errors = self.problems()
        if errors:
            raise ValueError(f"invalid {type(self).__name__}: " + "; ".join(errors))

    def to_dict(self) -> dict[str, Any]:
        """Flat ``{field: value}`` of plain Python types (JSON/YAML/torch weights_only safe)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def to_sections(self) -> dict[str, dict[str, Any]]:
        """``{section: {field: value}}``, the layout of the YAML files under ``configs/``."""
        out: dict[str, dict[str, Any]] = {s: {} for s in self.SECTIONS}
        for f in dataclasses.fields(self):
            out[f.metadata["section"]][f.name] = _plain(getattr(self, f.name))
        return out

    @classmethod
    def from_dict(cls: type[C], data: dict[str, Any]) -> C:
        """Build from a flat mapping; unknown keys raise ``ValueError``, values are type-checked."""
        return build_checked(cls, data)

    @classmethod
    def from_sections(cls: type[C], data: Any) -> C:
        """Build from ``{section: {key: value}}``; unknown sections/keys raise ``ValueError``."""
        return cls.from_dict(flatten_sections(cls, data, cls.SECTIONS, f"{cls.__name__} YAML"))

    @classmethod
    def from_yaml(cls: type[C], path: str | Path) -> C:
        """Load a sectioned YAML file such as ``configs/ppo_lstm.yaml``; errors name the file and the key."""
        text = read_input(path, "config", CONFIG_MAX_BYTES)
        try:
            data = yaml.safe_load(text)  # safe: a !!python/object tag is refused, never constructed
        except yaml.YAMLError as exc:
            where = getattr(exc, "problem_mark", None)
            at = f" (line {where.line + 1})" if where is not None else ""
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise ValueError(f"config {path} is not valid YAML{at}: {problem}") from None
        except RecursionError:
            raise ValueError(f"config {path} is nested too deeply to be parsed") from None
        try:
            return cls.from_sections(data or {})
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def to_yaml(self, path: str | Path | None = None) -> str:
        """Sectioned YAML text (written to ``path`` when given); ``from_yaml`` reads it back."""
        text = yaml.safe_dump(self.to_sections(), sort_keys=False, default_flow_style=False)
        if path is not None:
            write_text_atomic(path, text)
        return text

    def replace(self: C, **changes: Any) -> C:
        """A validated copy with some fields changed (unknown names raise ``ValueError``)."""
        return type(self).from_dict({**self.to_dict(), **changes})


@dataclass
class PPOHyperparameters(SectionedConfig):
    """The PPO settings both trainers share; defaults are the paper's Table 1.

    Units: steps are environment transitions of one vehicle; "samples" are steps summed over the
    ``num_envs`` vehicles stepped together.
    """

    # ----------------------------------------------------------------------------- policy
    # Hidden layer widths of the actor MLP (on top of the actor LSTM output, if any; Table 1: [64, 64]).
    net_arch_pi: list[int] = field(default_factory=lambda: [64, 64], metadata={"section": "policy"})
    # Hidden layer widths of the critic MLP (on top of the critic LSTM output, if any; Table 1: [64, 64]).
    net_arch_vf: list[int] = field(default_factory=lambda: [64, 64], metadata={"section": "policy"})
    # Activation after each MLP hidden layer: "relu" (Table 1) or "tanh" (SB3's default).
    activation: str = section_field("relu", "policy")
    # Initial value of the state-independent log standard deviation of the Gaussian (Table 1: -2).
    log_std_init: float = section_field(-2.0, "policy")
    # SB3's orthogonal init of the MLPs and heads (gains sqrt(2), 0.01, 1); Table 1: off.
    ortho_init: bool = section_field(False, "policy")

    # -------------------------------------------------------------------------------- ppo
    # Discount factor per step (Table 1: 0.995).
    gamma: float = section_field(0.995, "ppo")
    # GAE(lambda) trace decay (Table 1: 0.95).
    gae_lambda: float = section_field(0.95, "ppo")
    # PPO ratio clip epsilon (Table 1: 0.2).
    clip_range: float = section_field(0.2, "ppo")
    # Adam learning rate (Table 1: 1.0881e-4, constant).
    learning_rate: float = section_field(1.0881e-4, "ppo")
    # Entropy bonus coefficient (Table 1: 3.65e-6).
    ent_coef: float = section_field(3.65e-6, "ppo")
    # Value loss coefficient (Table 1: 0.462).
    vf_coef: float = section_field(0.462, "ppo")
    # Global L2 norm limit of the gradient (Table 1: 0.8).
    max_grad_norm: float = section_field(0.8, "ppo")
    # Passes over each rollout (Table 1: 20).
    n_epochs: int = section_field(20, "ppo")
    # Samples per update, summed over all envs (Table 1: 2048); each env runs
    # n_steps // num_envs steps per rollout.
    n_steps: int = section_field(2048, "ppo")
    # Samples per minibatch (Table 1: 512).
    batch_size: int = section_field(512, "ppo")

    # -------------------------------------------------------------------------------- run
    # Training budget in samples (Table 1: 1,000,000).
    total_timesteps: int = section_field(1_000_000, "run")
    # Vehicles stepped together; must divide n_steps (each trainer sets its own default).
    num_envs: int = section_field(8, "run")
    # Seed of the run (python, NumPy and torch RNGs and env.reset).
    seed: int = section_field(0, "run")

    def problems(self) -> list[str]:
        checks = (
            (all(int(w) >= 1 for w in self.net_arch_pi), "net_arch_pi widths must be >= 1"),
            (all(int(w) >= 1 for w in self.net_arch_vf), "net_arch_vf widths must be >= 1"),
            (self.activation in ACTIVATIONS, f"activation must be one of {ACTIVATIONS}"),
            (0.0 <= self.gamma <= 1.0, "gamma must be in [0, 1]"),
            (0.0 <= self.gae_lambda <= 1.0, "gae_lambda must be in [0, 1]"),
            (self.clip_range > 0.0, "clip_range must be > 0"),
            (self.learning_rate > 0.0, "learning_rate must be > 0"),
            (self.max_grad_norm > 0.0, "max_grad_norm must be > 0"),
            (self.n_epochs >= 1, "n_epochs must be >= 1"),
            (self.num_envs >= 1, "num_envs must be >= 1"),
            (self.n_steps >= 1 and self.n_steps % max(self.num_envs, 1) == 0,
             f"n_steps ({self.n_steps}) must be a positive multiple of num_envs ({self.num_envs})"),
            (1 <= self.batch_size <= self.n_steps, "batch_size must be in [1, n_steps]"),
            (self.total_timesteps >= 0, "total_timesteps must be >= 0"),
        )
        return [msg for ok, msg in checks if not ok] + super().problems()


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
