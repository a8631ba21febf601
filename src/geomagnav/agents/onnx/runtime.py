"""An exported navigator graph flown by onnxruntime, behind the one ``predict`` interface.

:class:`OnnxNavigator` keeps the graph's packed state and the last action between calls and feeds them back,
so that ``evaluate`` (or any caller of :class:`~geomagnav.agents.base.Navigator`) flies the ONNX file as it
flies the Python navigator. It is also a plug-in factory (docs/extending.md)::

    geomagnav export --onnx nav.onnx --model ppo-lstm-strapdown
    geomagnav evaluate --agent geomagnav.agents.onnx.runtime:make --model nav.onnx --sensor strapdown

The graph's metadata (:data:`META_SENSOR`, :data:`META_NAME`, written by
:func:`geomagnav.agents.onnx.export_navigator_onnx`) says which sensor it reads. onnxruntime is an optional
dependency (``pip install geomagnav[export]``), imported when a navigator is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, observed_heading

META_SENSOR, META_NAME, META_LAYOUT = "geomagnav.sensor", "geomagnav.navigator", "geomagnav.state_layout"


@dataclass
class OnnxState:
    """The graph's packed state (N, S) float64 and the last action taken (N, 2) float32."""

    state: np.ndarray
    previous_action: np.ndarray


class OnnxNavigator(Navigator):
    """The navigator of an exported graph (``geomagnav export --onnx``), run by onnxruntime on the CPU."""

    def __init__(self, path: str | Path, threads: int = 1) -> None:
        try:
            import onnxruntime as ort
        except ImportError:  # pragma: no cover - the export extra is not installed
            raise ValueError("flying an ONNX navigator needs onnxruntime (pip install geomagnav[export])") from None
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads  # one decision is microseconds: threads cost more than they give
        options.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own types for a missing or broken file
            raise ValueError(f"cannot load the ONNX navigator {path}: {str(exc).splitlines()[0]}") from None
        inputs = {i.name: i for i in self.session.get_inputs()}
        if set(inputs) != {"observation", "previous_action", "episode_start", "state"}:
            raise ValueError(f"{path} is not a whole-navigator graph (inputs {', '.join(inputs)}); export it with "
                             "geomagnav export --onnx")
        meta = self.session.get_modelmeta().custom_metadata_map
        self.width = int(inputs["state"].shape[1])
        self.obs_dim = int(inputs["observation"].shape[1])
        """6, or 7 where the graph reads a heading reference's heading too."""
        self.sensor = meta.get(META_SENSOR, "ned")
        self.name = f"{meta.get(META_NAME, 'navigator')}-onnx"

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, OnnxState]:
        obs, starts = as_batch(observation, episode_start)
        if self.obs_dim == 7:
            heading = observed_heading(observation)
            if heading is None:
                raise ValueError(f"{self.name} reads a heading reference's heading: observations (N, 7)")
            obs = np.column_stack([obs, heading])
        n = len(obs)
        if not isinstance(state, OnnxState) or len(state.state) != n:
            state = OnnxState(np.zeros((n, self.width)), np.zeros((n, 2), np.float32))
            starts[:] = True
        action, packed = self.session.run(None, {"observation": obs, "previous_action": state.previous_action,
                                                 "episode_start": starts, "state": state.state})
        return action, OnnxState(packed, action)

    def taken(self, state: Any, action: np.ndarray) -> Any:
        """``state`` with ``action`` (N, 2) as the move the graph dead-reckons next."""
        if not isinstance(state, OnnxState):
            return state
        return OnnxState(state.state, np.asarray(action, dtype=np.float32).reshape(-1, 2).copy())


def make(sensor: str = "ned", seed: int = 0, model: str | None = None) -> OnnxNavigator:
    """Plug-in factory: ``model`` is the exported .onnx file; ValueError unless it was exported for ``sensor``."""
    del seed  # a deterministic graph
    if model is None:
        raise ValueError("the ONNX navigator needs the exported file: --model NAV.onnx (geomagnav export --onnx)")
    navigator = OnnxNavigator(model)
    if navigator.sensor != sensor:
        raise ValueError(f"{model} was exported for the {navigator.sensor} sensor, not {sensor}; "
                         f"use --sensor {navigator.sensor}")
    return navigator
