"""The commands of ``geomagnav``, one function each; imports are lazy so that the
parser (``--help``) loads without torch, Optuna or the field grid."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.cli.options import (
    CLIError,
    _navigate_plot,
    _navigator,
    _write_json,
    env_config,
    env_grid,
    training_nav,
)


def cmd_field(args: argparse.Namespace) -> None:
    from geomagnav.envs.tasks import parse_place
    from geomagnav.field import FieldGrid
    from geomagnav.field.models import FIELD_LABELS, crust_ned

    if args.json is not None and args.at is None:
        raise CLIError("--json writes the elements at a point: give --at LAT,LON too")
    at = parse_place(args.at)[1:] if args.at is not None else None
    grid = FieldGrid.load(env_grid(args, [at] if at else []))
    if args.at is None and args.plot is None and args.json is None:
        print(f"field grid {grid.shape[0]}x{grid.shape[1]} nodes at {grid.h:g} km; "
              f"n {grid.n0:.0f}..{grid.n1:.0f} km, e {grid.e0:.0f}..{grid.e1:.0f} km ({grid.region.label()}, "
              f"{grid.region.crs}, {FIELD_LABELS[grid.spec.field]}, {grid.spec.when.isoformat()})")
    if at is not None:
        lat, lon = at
        if not grid.region.contains(lat, lon):
            raise CLIError(f"({lat}, {lon}) is outside the region of the field grid")
        elements = grid.elements_at(lat, lon).as_dict()
        units = {"D": "deg", "I": "deg"}
        spec = grid.spec
        print(f"{FIELD_LABELS[spec.field]} at lat {lat:.4f}, lon {lon:.4f} ({spec.when.isoformat()}, "
              f"{spec.height_km:g} km):")
        for key, value in elements.items():
            print(f"  {key} = {value:12.3f} {units.get(key, 'nT')}")
        crust = crust_ned(spec.field, lat, lon, spec.height_km, spec.when)
        if crust is not None:  # direct synthesis at the point, not the grid's interpolation
            print("  of which the crust (degrees 16-133): " + ", ".join(
                f"{k} {v:+.3f}" for k, v in zip("XYZ", crust, strict=True)) + " nT")
        _write_json(args.json, {"lat": lat, "lon": lon, "date": spec.when.isoformat(), "field": spec.field,
                                **elements})
    if args.plot is not None:
        from geomagnav.experiments.figures import plot_crust_maps, plot_field_maps

        print(f"wrote {plot_field_maps(grid, args.plot)}")
        crust_path = plot_crust_maps(grid, args.plot)
        if crust_path is not None:
            print(f"wrote {crust_path}")


def _print_metrics(agent: str, m: dict[str, Any]) -> None:
    print(f"{agent}: SR {100 * m['sr']:.1f} %  SPL {100 * m['spl']:.1f} %  false successes "
          f"{100 * m['false_success_rate']:.1f} %  median final error {m['final_error_km_median']:.1f} km  "
          f"decision {1e6 * m['decision_time_s_median']:.1f} µs/vehicle  ({m['n_tasks']} tasks)")


def cmd_evaluate(args: argparse.Namespace) -> None:
    from geomagnav.envs.tasks import load_task_file, random_tasks
    from geomagnav.experiments.evaluate import run_json, run_tasks
    from geomagnav.field import FieldGrid

    config = env_config(args)
    navigator = _navigator(args, config)
    grid = FieldGrid.load(config.grid)
    if args.tasks_file:
        tasks = load_task_file(args.tasks_file, grid.region)
    else:
        if args.tasks < 1:
            raise CLIError(f"--tasks must be positive, got {args.tasks}")
        tasks = random_tasks(grid, args.tasks, seed=args.seed, min_km=config.task_km[0], max_km=config.task_km[1])
    label = navigator.name  # e.g. ppo-lstm-heading-oracle for a model with privileged inputs
    run = run_tasks(navigator, tasks, config, grid, seed=args.seed, label=label)
    result = run_json(run, grid, config, args.model, args.seed)
    _print_metrics(label, run.metrics())
    _write_json(args.json, result)
    if args.plot:
        from geomagnav.experiments.figures import plot_trajectories

        starts = np.array([e.trajectory[0] for e in run.episodes])
        targets = np.array([e.target for e in run.episodes])
        plot_trajectories(grid, {label: [e.trajectory for e in run.episodes]}, starts, targets, args.plot,
                          title=f"{label}, {len(tasks)} tasks, noise {config.noise.name}", zoom=False)
        print(f"wrote {args.plot}")


def cmd_navigate(args: argparse.Namespace) -> None:
    from geomagnav.envs.tasks import parse_place, place_task
    from geomagnav.experiments.evaluate import run_json, run_tasks
    from geomagnav.experiments.figures import plot_trajectories
    from geomagnav.field import FieldGrid
    from geomagnav.field.models import FIELD_LABELS

    config = env_config(args, [parse_place(args.from_)[1:], parse_place(args.to)[1:]])
    navigator = _navigator(args, config)
    grid = FieldGrid.load(config.grid)
    print(f"region {grid.region.label()} on {grid.region.crs}, field {FIELD_LABELS[grid.spec.field]} of "
          f"{grid.spec.when.isoformat()}")
    task = place_task(grid.region, args.from_, args.to)
    run = run_tasks(navigator, [task], config, grid, seed=args.seed, progress=False, label=args.agent)
    ep = run.episodes[0]
    outcome = "reached the target" if ep.success else "did not reach the target"
    print(f"{args.agent} {task.name}: {outcome} in {ep.steps} steps; path {ep.path_km:.1f} km for "
          f"{ep.straight_km:.1f} km straight; final error {ep.final_error_km:.1f} km")
    _print_metrics(args.agent, run.metrics())
    signature = None
    from geomagnav.envs.sensor import get_sensor

    if get_sensor(config.sensor).body_frame:  # what its H and Z can tell (a diagnostic of the task, off the map)
        from geomagnav.envs.identifiability import GHOST_KM, SignatureSets, farthest_km

        signature = SignatureSets(grid, config).of(task)
        far = farthest_km(signature, ep.target)
        print(f"H and Z match the target's up to {far:.0f} km from it"
              + (f": beyond {GHOST_KM:g} km a ghost, which a strapdown navigator cannot tell from the target "
                 "by the field (docs/learned.md)" if far > GHOST_KM else ""))
    _write_json(args.json, run_json(run, grid, config, args.model, args.seed))
    plot = _navigate_plot(args)
    plot_trajectories(grid, {args.agent: [ep.trajectory]}, ep.trajectory[:1], ep.target[None], plot,
                      title=f"{args.agent}: {task.name}, noise {config.noise.name}", signature=signature)
    print(f"wrote {plot}")


def cmd_train(args: argparse.Namespace) -> None:
    from geomagnav.experiments.run_folder import claim_run_folder
    from geomagnav.experiments.train import describe, run_name, train_ppo_lstm

    if args.timesteps is not None and args.timesteps < 1:
        raise CLIError(f"--timesteps must be positive, got {args.timesteps}")
    out = Path(args.out or f"results/train/{run_name(args.algo, args.seed)}")
    nav = training_nav(args)
    if args.init is not None and (args.algo != "ppo-lstm" or args.teacher is not None):
        raise CLIError("--init starts a PPO run of --algo ppo-lstm from a trained model; not with "
                       + ("--teacher" if args.teacher is not None else f"--algo {args.algo}"))
    given = {k: getattr(args, k) for k in ("teacher_margin", "teacher_forgetting", "teacher_linearization",
                                            "teacher_weave_deg", "lead", "lead_steps")}
    if args.teacher is None and any(v is not None for v in given.values()):
        raise CLIError("the --teacher-* and --lead options set DAgger's teacher and lead; give --teacher")
    if args.lead_steps is not None and args.lead is None:
        raise CLIError("--lead-steps sets the steps that --lead flies; give --lead")
    with claim_run_folder(out, args.resume, args.overwrite):
        if args.teacher is not None:
            from geomagnav.experiments.imitate import ImitationConfig, imitate

            icfg = ImitationConfig(teacher=args.teacher, **{k: v for k, v in given.items() if v is not None})
            card = imitate(out, args.timesteps, args.seed, nav, args.inputs,
                           Path(args.config) if args.config else None, icfg, args.resume,
                           on_round=lambda r, n, loss: print(f"round {r}/{n}: loss {loss:.4f}", flush=True),
                           algorithm=args.algo)
        elif args.algo == "ppo-lstm":
            card = train_ppo_lstm(out, Path(args.config) if args.config else None, args.timesteps, args.seed,
                                  args.resume, nav, inputs=args.inputs, init=args.init)
        else:
            from geomagnav.experiments.train_ppo import train_ppo

            card = train_ppo(out, args.timesteps, args.seed, args.resume, nav, inputs=args.inputs,
                             config_path=Path(args.config) if args.config else None)
    print("\n".join(describe(card)))


def cmd_export(args: argparse.Namespace) -> None:
    import warnings

    from geomagnav.agents.export import export_onnx, export_pair_onnx
    from geomagnav.agents.gated import NoiseGatedNavigator
    from geomagnav.agents.loading import load_learned_navigator
    from geomagnav.atomic import resolve_output  # export renames its own file: a symlink is written through

    navigator = load_learned_navigator("ppo-lstm", args.model)
    pair = isinstance(navigator, NoiseGatedNavigator)
    if pair and navigator.parallel is not None:
        raise CLIError(f"{args.model or 'ppo-lstm'} has a third (parallel) member, which the ONNX graph of a pair "
                       "does not hold; export its members one by one (--model NAME, the names in its card)")
    member = navigator.noisy if pair else navigator
    agent = member.policy.torch_agent
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch's note on LSTM batch sizes: the state is an input here
        if pair:
            path = export_pair_onnx(navigator.quiet.policy.torch_agent, agent, resolve_output(args.onnx))
        else:
            path = export_onnx(agent, resolve_output(args.onnx))
    layers = 2 if pair else 1
    print(f"wrote {path} (inputs: features (N, {agent.obs_dim}) = the model's {member.inputs}, h, c "
          f"({layers}, N, {agent.policy.hidden_size})" + (", noisy (N,)" if pair else "")
          + "; outputs: action, h_out, c_out)")
    if member.kind.needs_estimator:
        print("note: the graph is the policy only; the field estimator (geomagnav.inputs.estimator) that "
              f"computes features 14-{agent.obs_dim - 1} runs outside it")
    if pair:
        print(f"note: a noise-gated pair (geomagnav.agents.gated): state 0 is the quiet member's, 1 the noisy one's; "
              f"set noisy = 1 for a vehicle whose long fit's RMS residual is above {navigator.threshold_nT:g} nT "
              f"at step {navigator.decide_at_step} "
              + ("(geomagnav.inputs.estimator.residual_rms: feature 33 where the fit is sound, else the fit along "
                 "each axis the positions spread along)" if navigator.line_fit else
                 "or later, once its fit exists (feature 33)")
              + ", and keep it for the episode")


def cmd_bench(args: argparse.Namespace) -> None:
    from geomagnav.experiments.bench import SUITES

    names = args.suite or ["field", "wmmhr", "env", "decision"]
    if args.train and "train" not in names:
        names.append("train")
    unknown = [n for n in names if n not in SUITES]
    if unknown:
        raise CLIError(f"unknown benchmark suite {unknown[0]!r}; choose from {', '.join(SUITES)}")
    options: dict[str, dict[str, Any]] = {"train": {"paper_setup": True}} if args.paper_setup else {}
    for suite in options:
        if suite not in names:
            raise CLIError(f"--paper-setup is an option of the {suite} suite: add --suite {suite}")
    results = {}
    for name in names:
        print(f"benchmark {name} ...", file=sys.stderr)
        results[name] = SUITES[name](**options.get(name, {}))
    print(json.dumps(results, indent=1))
    _write_json(args.json, results)


def cmd_demo(args: argparse.Namespace) -> None:
    from geomagnav.experiments.demo import run_demo

    run_demo(Path(args.out), nav=env_config(args))


def cmd_reproduce(args: argparse.Namespace) -> None:
    if args.world + args.disturbances + args.heading > 1:
        raise CLIError("--world, --disturbances and --heading are three protocols; run them one at a time")
    if args.agents and not args.world:
        raise CLIError("--agent adds a navigator to the world protocol: give --world too")
    if args.heading:
        from geomagnav.paper.heading import write_heading_report

        command = f"geomagnav reproduce --heading --tasks {args.tasks}"
        print(f"wrote {write_heading_report(Path(args.out), args.tasks, command=command)}")
        return
    if args.disturbances:
        from geomagnav.paper.disturbances import write_disturbance_report

        command = f"geomagnav reproduce --disturbances --tasks {args.tasks}"
        print(f"wrote {write_disturbance_report(Path(args.out), args.tasks, command=command)}")
        return
    if args.world:
        from geomagnav.agents.registry import make_navigator
        from geomagnav.paper.world import AGENTS, write_world_report

        extra = [a for a in args.agents or [] if a not in AGENTS]
        for agent in extra:
            make_navigator(agent)  # an unknown or broken one is refused before any region is flown
        command = "geomagnav reproduce --world" + (" --quick" if args.quick else "") + f" --tasks {args.tasks}" + \
            "".join(f" --agent {a}" for a in extra)
        report = write_world_report(Path(args.out), args.tasks, command=command, quick=args.quick,
                                    navigators=(*AGENTS, *extra))
        print(f"wrote {report}")
        return
    from geomagnav.paper.reproduce import reproduce, reproduction_json
    from geomagnav.paper.reproduction import ReproduceOptions

    command = "geomagnav reproduce" + (" --quick" if args.quick else "") + \
        "".join(f" --{k.replace('_', '-')} {v}" for k, v in (("seeds", args.seeds), ("tasks", args.tasks),
                                                            ("decision_tasks", args.decision_tasks))
                if v != {"seeds": 3, "tasks": 300, "decision_tasks": 200}[k])
    rep = reproduce(ReproduceOptions(Path(args.out), args.quick, args.seeds, args.tasks, args.decision_tasks,
                                     command=command))
    _write_json(args.json, reproduction_json(rep))


def _positive(name: str, value: float | None) -> None:
    if value is not None and value <= 0:
        raise CLIError(f"--{name} must be positive, got {value:g}")


def cmd_tune(args: argparse.Namespace) -> None:
    from geomagnav.experiments.tune.study import describe_tune, tune

    for name in ("trials", "timeout", "timesteps", "eval_tasks", "heartbeat"):
        _positive(name.replace("_", "-"), getattr(args, name))
    nav = env_config(args)
    summary = tune(args.algo, args.trials, args.storage, args.study, args.timeout, args.timesteps, args.seed,
                   args.out, args.config, nav, args.eval_tasks, args.eval_seed, args.heartbeat, args.sampler_seed)
    print("\n".join(describe_tune(summary)))
    _write_json(args.json, summary)


def cmd_sweep(args: argparse.Namespace) -> None:
    from geomagnav.experiments.tune.sweep import describe_sweep, sweep

    for name in ("seeds", "timeout", "timesteps", "eval_tasks", "heartbeat"):
        _positive(name.replace("_", "-"), getattr(args, name))
    nav = env_config(args)
    result = sweep(args.algo, args.seeds, args.config, args.timesteps, args.storage, args.study, args.seed,
                   args.out, nav, args.eval_tasks, args.eval_seed, args.heartbeat, args.timeout)
    print("\n".join(describe_sweep(result)))
    _write_json(args.json, result)


