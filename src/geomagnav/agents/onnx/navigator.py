"""One decision of a whole learned navigator (inputs, estimator, tracker, gate, policies) as a torch module.

:class:`NavigatorStep` is what :func:`geomagnav.agents.onnx.export_navigator_onnx` traces: its ``forward``
takes the graph's inputs and returns its outputs, and its :class:`StateLayout` says where each part of the
navigator's memory lies in the packed state (the tables are in :mod:`geomagnav.agents.onnx`). A single model is
one member; a noise-gated pair is two, each with its own input kind and options, and the gate.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from geomagnav.agents.gated import UNDECIDED, NoiseGatedNavigator
from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.onnx import estimator
from geomagnav.agents.onnx import gate as gating
from geomagnav.agents.onnx.kinds import KindStep, kind_step
from geomagnav.agents.onnx.ops import Tensor
from geomagnav.agents.onnx.policy import ActorStep
from geomagnav.envs.sensor import get_sensor

HEADER = 8
"""The state's shared columns: the last observation (6), the gate's choice and step count."""
S_PREVIOUS, S_CHOICE, S_STEPS = 0, 6, 7


@dataclass(frozen=True)
class MemberLayout:
    """Where one member's memory lies in the packed state: its kind's memory, then its LSTM's h and c."""

    name: str
    inputs: str
    memory: slice
    h: slice
    c: slice


@dataclass(frozen=True)
class StateLayout:
    """The packed state's columns (the tables are in :mod:`geomagnav.agents.onnx`)."""

    members: tuple[MemberLayout, ...]
    width: int


def _layout(kinds: list[KindStep], hidden: list[int], names: list[str]) -> StateLayout:
    members, at = [], HEADER
    for kind, size, name in zip(kinds, hidden, names, strict=True):
        memory = slice(at, at + kind.memory_dim)
        h = slice(memory.stop, memory.stop + size)
        c = slice(h.stop, h.stop + size)
        members.append(MemberLayout(name, kind.name, memory, h, c))
        at = c.stop
    return StateLayout(tuple(members), at)


class NavigatorStep(torch.nn.Module):
    """One decision of ``navigator`` (a :class:`LearnedNavigator` of a PPO-LSTM model or a
    :class:`NoiseGatedNavigator` of two) for N vehicles; see :mod:`geomagnav.agents.onnx`."""

    def __init__(self, navigator: LearnedNavigator | NoiseGatedNavigator) -> None:
        super().__init__()
        members = navigator.members if isinstance(navigator, NoiseGatedNavigator) else [navigator]
        self.gate = gating.GateParams.of(navigator) if isinstance(navigator, NoiseGatedNavigator) else None
        self.kinds = [kind_step(m.kind) for m in members]
        agents = [m.policy.torch_agent for m in members]
        self.actors = torch.nn.ModuleList([ActorStep(agent) for agent in agents])
        names = ["quiet", "noisy"] if self.gate is not None else [navigator.name]
        self.layout = _layout(self.kinds, [a.hidden for a in self.actors], names)
        self.sensor = navigator.sensor
        self.obs_dim = get_sensor(navigator.sensor).obs_dim
        """The observation's columns: 6, or 7 for a sensor that observes a heading reference's heading."""
        self.name = navigator.name

    def forward(self, observation: Tensor, previous_action: Tensor, episode_start: Tensor, state: Tensor
                ) -> tuple[Tensor, Tensor]:
        """``action`` (N, 2) float32 and ``state_out`` (N, S) float64 (module docstring of the package)."""
        obs = observation.to(torch.float64)
        action = previous_action.to(torch.float64)
        fresh = episode_start.to(torch.bool)
        previous = state[:, S_PREVIOUS:S_PREVIOUS + 6]
        choice, steps = gating.start(state[:, S_CHOICE], state[:, S_STEPS], fresh)
        outputs = self._members(state, obs, previous, action, fresh)
        if self.gate is None:
            chosen, parts = outputs[0][0], [outputs[0][1]]
        else:
            # a vehicle's other member stops once it has chosen (before this step): its memory stays as it was
            runs = [(choice == UNDECIDED) | (choice == k) for k in range(2)]
            choice = gating.decide(self.gate, choice, steps, outputs[1][1][:, :self.kinds[1].memory_dim],
                                   outputs[1][2])
            parts = [torch.where(runs[k][:, None], outputs[k][1], self._member_state(state, k)) for k in range(2)]
            noisy = gating.steering(self.gate, choice)[:, None]
            chosen = torch.where(noisy, outputs[1][0], outputs[0][0])
        header = torch.cat([obs[:, :6], choice[:, None], (steps + 1.0)[:, None]], dim=1)
        return chosen, torch.cat([header, *parts], dim=1)

    def _member_state(self, state: Tensor, k: int) -> Tensor:
        """Member ``k``'s block of ``state``: its memory, h and c."""
        m = self.layout.members[k]
        return state[:, m.memory.start:m.c.stop]

    def _members(self, state: Tensor, obs: Tensor, previous: Tensor, action: Tensor, fresh: Tensor
                 ) -> list[tuple[Tensor, Tensor, Tensor]]:
        """Each member's action (N, 2) float32, next memory block (N, memory + 2 hidden) float64 and inputs
        (N, D) float64. A pair whose members' estimators differ in the residual floor alone steps them as one
        batch of 2N rows (:meth:`KindStep.shares_estimator_with`)."""
        if len(self.kinds) == 1 or not self.kinds[0].shares_estimator_with(self.kinds[1]):
            return [self._member(k, state, self.kinds[k].step(state[:, m.memory], obs, previous, action, fresh), fresh)
                    for k, m in enumerate(self.layout.members)]
        prepared = self.kinds[0].prepare(obs, previous, action, fresh)
        memories = [state[:, m.memory] for m in self.layout.members]
        params = [k.params for k in self.kinds]
        assert params[0] is not None and params[1] is not None
        zero = fresh.to(torch.float64) * 0.0  # (N,): a row of the batch's size, exactly 0
        floor_sq = torch.cat([zero + params[0].residual_floor_nt ** 2, zero + params[1].residual_floor_nt ** 2])
        est, fit = estimator.step(torch.cat([m[:, :estimator.EST_DIM] for m in memories]),
                                  torch.cat([prepared.fit_obs] * 2), torch.cat([action] * 2), torch.cat([fresh] * 2),
                                  params[0], self.kinds[0].uncertainty, floor_sq[:, None])
        est, fit = est.reshape(2, -1, est.shape[1]), fit.reshape(2, -1, fit.shape[1])  # member 0's rows, then 1's
        return [self._member(k, state, self.kinds[k].finish(memories[k], est[k], fit[k], prepared, fresh), fresh)
                for k in range(2)]

    def _member(self, k: int, state: Tensor, stepped: tuple[Tensor, Tensor], fresh: Tensor
                ) -> tuple[Tensor, Tensor, Tensor]:
        """Member ``k``'s action, next memory block and inputs from its kind's next memory and inputs
        ``stepped``: its policy stepped on them."""
        m = self.layout.members[k]
        memory, x = stepped
        h, c = state[:, m.h].to(torch.float32), state[:, m.c].to(torch.float32)
        a, h1, c1 = self.actors[k](x, h, c, fresh)
        return a, torch.cat([memory, h1.to(torch.float64), c1.to(torch.float64)], dim=1), x
