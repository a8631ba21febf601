"""The whole learned navigator as one ONNX graph: inputs, field estimator, Kalman tracker, gate and policies.

``geomagnav export --onnx OUT [--model M]`` writes one decision step of a navigator of the shipped PPO-LSTM
models (a single model, or a noise-gated pair whose members may read different input kinds, widths and
input options), so that a vehicle flies it with onnxruntime alone: no geomagnav, no numba. The graph
(opset 17, batch axis ``n`` dynamic):

| input | shape | meaning | unit |
|---|---|---|---|
| ``observation`` | (N, 6) or (N, 7) float64 | the observation as ``Navigator.predict`` gets it (below) | nT, rad |
| ``previous_action`` | (N, 2) float32 | the action taken since the last observation (ignored on a start) | — |
| ``episode_start`` | (N,) bool | true where a vehicle begins an episode with this observation | — |
| ``state`` | (N, S) float64 | the packed memory (below); zeros for a new vehicle, whose ``episode_start`` is true | — |

| output | shape | meaning |
|---|---|---|
| ``action`` | (N, 2) float32 | the deterministic action in [-1, 1]: relative turn / π, (step − 4 km) / 1 km |
| ``state_out`` | (N, S) float64 | the state to feed with the next observation |

The observation is the reading (``ned``: X, Y, Z; ``strapdown``: forward, right, down) and the target's
X_t, Y_t, Z_t, as the env gives it (:mod:`geomagnav.envs.sensor`); a ``heading-ref`` navigator's (its own pairs
``ppo-lstm-heading-ref`` and ``ppo-lstm-heading-ref-world``) has a seventh column, the heading its reference
gives (rad). Which pair flies at which stated heading error (the ``ReferencedChoice`` of
:mod:`geomagnav.agents.referenced`) is not in a graph: from a stated 0.2° on export ``ppo-lstm-strapdown`` and
feed it the hull's own reading.

The packed state of one vehicle (S = 8 + Σ over the members of memory + 2 · 64; the CLI prints each part's
columns; 362 for the NED default ``ppo-lstm``, 379 for ``ppo-lstm-strapdown``, 185 for a single
``estimator-uncertainty`` model):

| columns | meaning | unit |
|---|---|---|
| 0–5 | the last observation (raw, as fed; its first six columns) | nT |
| 6 | the gate's choice: −1 undecided (a single model: always), 0 quiet, 1 noisy | — |
| 7 | steps this episode (the gate decides at ``decide_at_step``) | — |
| from 8 | member 0 (a pair's quiet one): its kind's memory, 49 (:mod:`.estimator`; ``strapdown-kalman`` 66) | km, nT |
| then | member 0's LSTM state h, c: 64 + 64 (float32 values held in float64) | — |
| then | member 1 (a pair's noisy one): its memory, h, c likewise | |

A vehicle's loop, with onnxruntime alone (:mod:`.runtime` does this behind the ``Navigator`` interface)::

    state, action, start = np.zeros((1, S)), np.zeros((1, 2), np.float32), np.ones(1, bool)
    while flying:
        action, state = session.run(None, {"observation": obs, "previous_action": action,
                                           "episode_start": start, "state": state})
        start[:] = False  # fly ``action``, read the next ``obs``

The graph's metadata names the navigator (``geomagnav.navigator``), its sensor (``geomagnav.sensor``) and the
state's columns as JSON (``geomagnav.state_layout``, :func:`layout_record`).

Why a second implementation: the navigator's numerics are numba kernels (:mod:`geomagnav.inputs.estimator`,
:mod:`geomagnav.inputs.features`, :mod:`geomagnav.inputs.kinds`, :mod:`geomagnav.inputs.tracker`,
:mod:`geomagnav.agents.gated`), and ONNX needs a traced graph, which compiled loops with early returns cannot
give. The torch modules here (``ops``, ``estimator``, ``tracker``, ``kinds``, ``gate``, ``policy``,
``navigator``) are the same arithmetic in float64, branchless (masks for the kernels' guards, closed forms
for the angles ONNX cannot take: no Atan2, no Log1p); they are the graph's reference, and the parity tests
(``tests/agents/test_export_navigator.py``) pin them to the kernels along real episodes and the exported graph
to the Python navigator. :mod:`.runtime` flies an exported file as a :class:`~geomagnav.agents.base.Navigator`.
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path

import torch

from geomagnav.agents.gated import NoiseGatedNavigator
from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.onnx.navigator import S_CHOICE, S_PREVIOUS, S_STEPS, NavigatorStep, StateLayout
from geomagnav.agents.onnx.runtime import META_LAYOUT, META_NAME, META_SENSOR
from geomagnav.atomic import write_atomic

INPUTS = ("observation", "previous_action", "episode_start", "state")
OUTPUTS = ("action", "state_out")


def navigator_step(navigator: object) -> NavigatorStep:
    """The torch step of a learned navigator; ValueError (one line) for one no graph computes."""
    if not isinstance(navigator, LearnedNavigator | NoiseGatedNavigator):
        raise ValueError(f"{getattr(navigator, 'name', navigator)!r} is not a learned PPO-LSTM navigator")
    members = navigator.members if isinstance(navigator, NoiseGatedNavigator) else [navigator]
    for m in members:
        if not hasattr(m.policy, "torch_agent"):
            raise ValueError(f"{m.name} is not a PPO-LSTM model: only those export to ONNX")
    return NavigatorStep(navigator).eval()


def export_navigator_onnx(navigator: object, path: str | Path) -> tuple[Path, StateLayout]:
    """Write the whole ``navigator`` as one ONNX graph at ``path`` (see the module docstring); returns the
    path and the state's layout."""
    import onnx  # the export extra, as onnxruntime

    step = navigator_step(navigator)
    n = 2  # any batch: the axis is dynamic
    example = (torch.zeros(n, step.obs_dim, dtype=torch.float64), torch.zeros(n, 2), torch.ones(n, dtype=torch.bool),
               torch.zeros(n, step.layout.width, dtype=torch.float64))
    axes = {name: {0: "n"} for name in INPUTS + OUTPUTS}
    graph = io.BytesIO()  # the whole graph first: a failed trace leaves no file behind
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch's notes on LSTM batch sizes and traced shapes
        torch.onnx.export(step, example, graph, dynamo=False, opset_version=17, input_names=list(INPUTS),
                          output_names=list(OUTPUTS), dynamic_axes=axes)
    model = onnx.load_from_string(graph.getvalue())
    meta = {META_SENSOR: step.sensor, META_NAME: step.name, META_LAYOUT: json.dumps(layout_record(step.layout))}
    for key, value in meta.items():
        model.metadata_props.add(key=key, value=value)
    data = model.SerializeToString()
    out = Path(path)
    write_atomic(out, lambda fh: fh.write(data))
    return out, step.layout


def layout_record(layout: StateLayout) -> dict[str, object]:
    """The state's layout as JSON-able columns [start, stop): the header's parts, then each member's."""
    members = [{"member": m.name, "inputs": m.inputs, "memory": [m.memory.start, m.memory.stop],
                "h": [m.h.start, m.h.stop], "c": [m.c.start, m.c.stop]} for m in layout.members]
    return {"width": layout.width, "previous_observation": [S_PREVIOUS, S_PREVIOUS + 6], "choice": S_CHOICE,
            "steps": S_STEPS, "members": members}


__all__ = ["INPUTS", "OUTPUTS", "NavigatorStep", "StateLayout", "export_navigator_onnx", "layout_record",
           "navigator_step"]
