"""Does the exported ONNX navigator fly as the Python one? Success, SPL, action parity and decision time.

The sensor's shipped default navigator (``ppo-lstm``: the NED noise-gated pair, or ``ppo-lstm-strapdown``)
is exported whole (:mod:`geomagnav.agents.onnx`) and flown by the normal evaluation
(:func:`geomagnav.experiments.evaluate.run_tasks`) on the same random tasks and env seed twice: as the Python
navigator and as :class:`~geomagnav.agents.onnx.runtime.OnnxNavigator` (onnxruntime, one thread). Closed loop,
the two are separate flights: an action one float32 unit apart moves the vehicle, and at 100 nT the
flight is chaotic, so an episode can end differently. So the same tasks are also replayed open loop (the
env stepped with the Python navigator's actions, both navigators fed every observation and told that action
as the move taken, :meth:`~geomagnav.agents.base.Navigator.taken`: a navigator dead-reckons its moves, and
an action of its own one float32 unit off, fed back, is enough to part the two within tens of steps in some
strapdown episodes at 100 nT): the largest action
difference there, the episodes where it exceeds 1e-5 and the gate's choices that differ measure the graph
itself. Last, the graph's decision time: the median wall time of one ``session.run`` on real observations for
one vehicle and, per vehicle, for 64.

A ``heading-ref`` default is a choice by the stated heading error that no graph holds: pass its own pair
(``--model ppo-lstm-heading-ref``), flown with an exact reference.

``python -m analysis.onnx_navigator [--sensor ned] [--model M] [--noise 100] [--tasks 100] [--seed 0]
[--repeats 2000]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator
from geomagnav.agents.gated import NoiseGatedNavigator
from geomagnav.agents.loading import load_learned_navigator
from geomagnav.agents.onnx import export_navigator_onnx
from geomagnav.agents.onnx.runtime import OnnxNavigator
from geomagnav.envs import NavConfig, Task
from geomagnav.envs.sensor import SENSORS
from geomagnav.envs.tasks import random_tasks
from geomagnav.experiments.evaluate import run_tasks, task_core
from geomagnav.field import FieldGrid

PARITY_ATOL = 1e-5
"""An action difference above it counts (the parity tests' tolerance: float32 LSTMs of two runtimes)."""


def open_loop(python: Navigator, graph: OnnxNavigator, tasks: list[Task], config: NavConfig, grid: FieldGrid,
              seed: int) -> dict[str, Any]:
    """Both navigators on the Python navigator's flights: the largest action difference over the steps the
    vehicles fly, the episodes with one above :data:`PARITY_ATOL`, gate choices that differ (vehicle-steps)."""
    core, obs = task_core(tasks, config, grid, seed)
    state = graph_state = None
    start = np.ones(len(tasks), dtype=bool)
    worst, off, choices, observations = 0.0, np.zeros(len(tasks), dtype=bool), 0, []
    while core.active.any():
        active = core.active.copy()
        action, state = python.predict(obs, state, start)
        graph_action, graph_state = graph.predict(obs, graph_state, start)
        graph_state = graph.taken(graph_state, action)  # the move flown: one float32 unit off would feed back
        diff = np.abs(graph_action - action).max(axis=1)
        worst = max(worst, float(diff[active].max()))
        off |= active & (diff > PARITY_ATOL)
        if isinstance(python, NoiseGatedNavigator):
            choices += int(((graph_state.state[:, 6] != state.choice) & active).sum())
        observations.append((obs.copy(), graph_state))
        start[:] = False
        obs, *_ = core.step(action)
    return {"max_action_diff": worst, "episodes_off": int(off.sum()), "choices_off": choices,
            "observations": observations}


def decision_time_us(graph: OnnxNavigator, observations: list[tuple[np.ndarray, Any]], n: int,
                     repeats: int) -> float:
    """Median µs per vehicle of one ``session.run`` for ``n`` vehicles, on recorded observations and states."""
    times = []
    for i in range(repeats):
        obs, state = observations[(i * 7) % len(observations)]
        rows = np.arange(n) % len(obs)
        feed = {"observation": obs[rows].astype(np.float64), "previous_action": state.previous_action[rows],
                "episode_start": np.zeros(n, dtype=bool), "state": state.state[rows]}
        t0 = time.perf_counter()
        graph.session.run(None, feed)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) / n * 1e6


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sensor", default="ned", choices=tuple(SENSORS), help="the sensor (default ned)")
    parser.add_argument("--model", help="a PPO-LSTM model or pair (default: the sensor's shipped default)")
    parser.add_argument("--noise", default="100", help="noise level, as --noise of evaluate (default 100)")
    parser.add_argument("--tasks", type=int, default=100, help="random tasks (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="task and env seed (default 0)")
    parser.add_argument("--repeats", type=int, default=2000, help="timed graph runs per batch size (default 2000)")
    args = parser.parse_args(argv)
    grid = FieldGrid.load()
    tasks = random_tasks(grid, args.tasks, seed=args.seed)
    config = NavConfig(grid=grid.spec, sensor=args.sensor).replace(noise=args.noise)
    python = load_learned_navigator("ppo-lstm", args.model, sensor=args.sensor)
    with tempfile.TemporaryDirectory() as tmp:
        path, layout = export_navigator_onnx(python, Path(tmp) / "navigator.onnx")
        graph = OnnxNavigator(path)
        runs = {label: run_tasks(nav, tasks, config, grid, seed=args.seed, progress=False)
                for label, nav in (("Python", python), ("ONNX", graph))}
        parity = open_loop(python, graph, tasks, config, grid, args.seed)
        one = decision_time_us(graph, parity["observations"], 1, args.repeats)
        many = decision_time_us(graph, parity["observations"], 64, max(args.repeats // 10, 1))
    print(f"{args.model or 'the default'}, {args.sensor}, noise {args.noise}, {args.tasks} tasks, seed {args.seed}; "
          f"state {layout.width} float64")
    print(f"| navigator | SR % | SPL % | successes | evaluate's decision, µs a vehicle of {args.tasks} |")
    print("|---|---|---|---|---|")
    for label, run in runs.items():
        m = run.metrics()
        print(f"| {label} | {100 * m['sr']:.1f} | {100 * m['spl']:.1f} | {sum(e.success for e in run.episodes)} | "
              f"{1e6 * m['decision_time_s_median']:.1f} |")
    same = sum(a.success == b.success for a, b in zip(runs["Python"].episodes, runs["ONNX"].episodes, strict=True))
    print(f"closed loop: {same} of {args.tasks} episodes end alike (success or not)")
    print(f"open loop: max |action difference| {parity['max_action_diff']:.2g}, episodes above {PARITY_ATOL:g}: "
          f"{parity['episodes_off']}, gate choices that differ: {parity['choices_off']} vehicle-steps")
    print(f"ONNX decision time: {one:.0f} µs a step for one vehicle, {many:.1f} µs a vehicle for 64 "
          f"(onnxruntime, one thread, median of {args.repeats} and {max(args.repeats // 10, 1)} runs)")


if __name__ == "__main__":
    main()
