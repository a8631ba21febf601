"""`geomagnav demo`: the main job on embedded defaults, in about a minute on two cores.

Every available navigator on the paper's three city pairs (noise-free) and on a small seeded
random task set without noise and with 100 nT noise; a table on the terminal, figures and JSON
under the output folder. Learned navigators join once a model of theirs ships with the package.
"""

from __future__ import annotations

import json
from pathlib import Path

from geomagnav.agents.base import Navigator
from geomagnav.agents.loading import shipped_model, shipped_name
from geomagnav.agents.registry import NAVIGATORS, make_navigator, navigator_names
from geomagnav.atomic import write_text_atomic
from geomagnav.envs import NavConfig
from geomagnav.envs.sensor import SensorName, get_sensor
from geomagnav.envs.tasks import CITY_PAIRS, place_task, places, random_tasks
from geomagnav.experiments.evaluate import run_json, run_tasks
from geomagnav.experiments.figures import plot_field_maps, plot_trajectory_panels, trajectory_panels
from geomagnav.field import FieldGrid

DEMO_TASKS = 100
DEMO_SEED = 0
NOISES = ("none", "100")


# (label, agent, shipped model): the default PPO-LSTM, the noise-free one, PPO, the classical navigators.
LEARNED_ENTRIES = (("ppo-lstm", "ppo-lstm", None), ("ppo-lstm-noisefree", "ppo-lstm", "ppo-lstm-noisefree"),
                   ("ppo", "ppo", None))


def available_agents(sensor: SensorName = "ned") -> list[tuple[str, str, str | None]]:
    if not get_sensor(sensor).model_suffix:  # the default sensor's models: the demo's own entries
        learned = [e for e in LEARNED_ENTRIES if shipped_model(e[2] or e[1]) is not None]
    else:  # the shipped model of each learned agent for this sensor, where there is one
        learned = [(name, name, shipped_name(name, sensor)) for name in navigator_names("learned")
                   if shipped_model(shipped_name(name, sensor)) is not None]
    return learned + [(spec.name, spec.name, None) for spec in NAVIGATORS.values()
                      if spec.kind == "classical" and not spec.reference and sensor in spec.sensors]


def _navigator(entry: tuple[str, str, str | None], seed: int, sensor: SensorName = "ned") -> Navigator:
    label, agent, model = entry
    navigator = make_navigator(agent, model, seed=seed, sensor=sensor)
    navigator.name = label
    return navigator


def format_table(rows: list[dict[str, object]]) -> str:
    header = f"{'agent':<19} {'noise':<14} {'tasks':>5} {'SR %':>6} {'SPL %':>6} {'false %':>7} " \
             f"{'err km':>7} {'µs/dec':>7}"
    lines = [header, "-" * len(header)]
    for r in rows:
        lines.append(f"{r['agent']:<19} {r['noise']:<14} {r['n_tasks']:>5} {100 * r['sr']:>6.1f} "
                     f"{100 * r['spl']:>6.1f} {100 * r['false_success_rate']:>7.1f} "
                     f"{r['final_error_km_median']:>7.1f} {1e6 * r['decision_time_s_median']:>7.1f}")
    return "\n".join(lines)


def run_demo(out: Path, n_tasks: int = DEMO_TASKS, seed: int = DEMO_SEED,
             nav: NavConfig | None = None) -> dict[str, object]:
    """The demo in the env ``nav`` (default the paper's; its noise is replaced by :data:`NOISES`).
    The city pairs are flown only where the region holds them."""
    out.mkdir(parents=True, exist_ok=True)
    nav = nav or NavConfig()
    grid = FieldGrid.load(nav.grid)
    agents = available_agents(nav.sensor)
    missing = [name for name in navigator_names("learned") if name not in {a for _, a, _ in agents}]
    if missing:
        print(f"note: no shipped {nav.sensor} model for {', '.join(missing)} in this version; running the others")
    print(f"wrote {plot_field_maps(grid, out / 'field_maps.png')}")

    # City pairs, noise-free (paper Figure 7 with every navigator), where the region holds them.
    pairs = [(a, b) for a, b in CITY_PAIRS if all(grid.region.contains(*places()[p]) for p in (a, b))]
    cities = [place_task(grid.region, a, b) for a, b in pairs]
    config = nav.replace(noise="none")
    runs, city_rows = {}, []
    if not pairs:
        print(f"note: the region {grid.region.label()} holds none of the paper's city pairs; random tasks only")
    for entry in (agents if pairs else []):
        name = entry[0]
        runs[name] = run = run_tasks(_navigator(entry, seed, nav.sensor), cities, config, grid, seed=seed,
                                     progress=False)
        for task, ep in zip(cities, run.episodes, strict=True):
            city_rows.append({"agent": name, "task": task.name, "success": ep.success, "steps": ep.steps,
                              "path_km": ep.path_km, "straight_km": ep.straight_km,
                              "final_error_km": ep.final_error_km})
    if pairs:
        panels = trajectory_panels(runs, grid, [f"{a} → {b}" for a, b in pairs])
        print(f"wrote {plot_trajectory_panels(grid, panels, out / 'city_pairs.png', title='City pairs, no noise')}")

    # Random tasks, without and with noise.
    tasks = random_tasks(grid, n_tasks, seed=seed)
    rows = []
    for noise in NOISES:
        config = nav.replace(noise=noise)
        for entry in agents:
            name = entry[0]
            run = run_tasks(_navigator(entry, seed, nav.sensor), tasks, config, grid, seed=seed,
                            label=f"{name} noise={noise}")
            doc = run_json(run, grid, config, None, seed)
            write_text_atomic(out / f"evaluate-{name}-noise-{noise}.json", json.dumps(doc))
            rows.append({"agent": name, "noise": config.noise.name,
                         **{k: v for k, v in doc.items() if k != "episodes" and not isinstance(v, dict)}})
    print()
    print("City pairs (no noise):" if pairs else "City pairs: none in this region")
    for r in city_rows:
        status = "reached" if r["success"] else "failed "
        print(f"  {r['agent']:<19} {r['task']:<22} {status} {r['steps']:>4} steps, path {r['path_km']:6.1f} km "
              f"for {r['straight_km']:5.1f} km, final error {r['final_error_km']:5.1f} km")
    print()
    print(f"{n_tasks} random tasks (seed {seed}), 100-500 km:")
    print(format_table(rows))
    summary = {"seed": seed, "n_tasks": n_tasks, "env": nav.env_record(), "city_pairs": city_rows,
               "random_tasks": rows}
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1))
    print(f"\nwrote {out / 'summary.json'}")
    return summary
