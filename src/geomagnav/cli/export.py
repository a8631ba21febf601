"""``geomagnav export``: a PPO-LSTM policy (or a noise-gated pair of them) as one ONNX graph for edge devices."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING, Self

if TYPE_CHECKING:
    from geomagnav.agents.gated import NoiseGatedNavigator

NAME = "export"
HELP = "export a PPO-LSTM policy to ONNX for edge devices"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``geomagnav export`` to its parser."""
    p.add_argument("--model", help="model card or shipped model name (default: the shipped ppo-lstm)")
    p.add_argument("--onnx", required=True, metavar="OUT", help="output .onnx file")


@dataclass(frozen=True, kw_only=True)
class Options:
    """The options of ``geomagnav export``."""

    model: str | None
    """Model card path or shipped model name (None: the shipped ppo-lstm)."""
    onnx: str
    """The .onnx file written."""

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Self:
        return cls(model=args.model, onnx=args.onnx)


def run(options: Options) -> None:
    """Write the ONNX graph and print its inputs and outputs, and what runs outside it."""
    import warnings

    from geomagnav.agents.export import export_onnx, export_pair_onnx
    from geomagnav.agents.gated import NoiseGatedNavigator
    from geomagnav.agents.loading import load_learned_navigator
    from geomagnav.atomic import resolve_output  # export renames its own file: a symlink is written through

    navigator = load_learned_navigator("ppo-lstm", options.model)
    pair = isinstance(navigator, NoiseGatedNavigator)
    member = navigator.noisy if pair else navigator
    agent = member.policy.torch_agent
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch's note on LSTM batch sizes: the state is an input here
        if pair:
            path = export_pair_onnx(navigator.quiet.policy.torch_agent, agent, resolve_output(options.onnx))
        else:
            path = export_onnx(agent, resolve_output(options.onnx))
    layers = 2 if pair else 1
    feeds = (f"features, noisy_features (N, {agent.obs_dim}) = each member's {member.inputs}" if pair
             else f"features (N, {agent.obs_dim}) = the model's {member.inputs}")
    print(f"wrote {path} (inputs: {feeds}, h, c ({layers}, N, {agent.policy.hidden_size})"
          + (", noisy (N,)" if pair else "")
          + "; outputs: action, h_out, c_out)")
    if member.kind.needs_estimator:
        print("note: the graph is the policy only; the field estimator (geomagnav.inputs.estimator) that "
              f"computes features 14-{agent.obs_dim - 1} runs outside it")
    if pair:
        _print_gate(navigator)


def _print_gate(pair: NoiseGatedNavigator) -> None:
    """How a vehicle sets the graph's ``noisy`` input: the pair's gate."""
    print(f"note: a noise-gated pair (geomagnav.agents.gated): state 0 is the quiet member's, 1 the noisy one's; "
          f"set noisy = 1 for a vehicle whose long fit's RMS residual is above {pair.threshold_nT:g} nT "
          f"at step {pair.decide_at_step} "
          + ("(geomagnav.inputs.estimator.residual_rms: feature 33 where the fit is sound, else the fit along "
             "each axis the positions spread along)" if pair.line_fit else
             "or later, once its fit exists (feature 33)")
          + ", and keep it for the episode")
