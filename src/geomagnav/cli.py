"""The `geomagnav` command line (SPEC section 8). Bad input: one line on stderr, exit status 2."""

from __future__ import annotations

import argparse
import json
import re
import sys
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from geomagnav.atomic import write_text_atomic

EXIT_BAD_INPUT = 2


class CLIError(Exception):
    """A user error that the CLI reports in one line."""


def _write_json(path: str | Path | None, data: Any) -> None:
    if path:
        write_text_atomic(Path(path), json.dumps(data, indent=1))


# ---------------------------------------------------------------------- the magnetometer: --sensor (issue 16)
# Every command that builds an env takes --sensor; these helpers are the one place that reads it.
SENSOR_COMMANDS = ("navigate", "evaluate", "train", "demo", "tune", "sweep")


def _add_sensor_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sensor", default="ned", metavar="ned|strapdown",
                   help="the magnetometer: ned, the paper's literal NED reading (default), or strapdown, a "
                        "level magnetometer fixed to the hull reading (forward, right, down)")


def _sensor(args: argparse.Namespace) -> Any:
    from geomagnav.envs.sensor import check_sensor

    return check_sensor(args.sensor)


def _with_sensor(config: Any, args: argparse.Namespace) -> Any:
    """``config`` (a NavConfig) with the sensor of ``--sensor``."""
    return config.replace(sensor=_sensor(args))


def _navigator(args: argparse.Namespace, config: Any) -> Any:
    """The navigator of --agent/--model/--seed for the sensor and region of ``config``."""
    from geomagnav.agents.registry import make_navigator

    return make_navigator(args.agent, args.model, seed=args.seed, sensor=config.sensor, region=config.grid.region)


# ---------------------------------------------------------------------- environment options: region, CRS, date
# One pair of helpers for every command that builds an environment (SPEC section 8, issue 16):
# add_env_options puts --region, --crs and --date on a parser, env_grid / env_config turn them into
# the GridSpec / NavConfig. No command reads these options itself.
def add_env_options(p: argparse.ArgumentParser) -> None:
    """Add --region, --crs and --date to a command's parser."""
    from geomagnav.field.region import MAX_ABS_LAT, MAX_LON_SPAN

    p.add_argument("--region", metavar="LAT_MIN,LAT_MAX,LON_MIN,LON_MAX",
                   help=f"navigation region, degrees (default the paper's -15,-5,10,20); |lat| <= {MAX_ABS_LAT:g}, "
                        f"at most {MAX_LON_SPAN:g} deg of longitude; its grid is built once (~1 s) and cached")
    p.add_argument("--crs", metavar="EPSG:N", help="projected plane of the region (default: the WGS 84 UTM zone of "
                                                   "its centre; EPSG:32333 for the paper's region)")
    p.add_argument("--date", metavar="YYYY-MM-DD", help="epoch of the IGRF-14 field (default 2025-01-01)")


def _parse_region(text: str) -> tuple[float, float, float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 4:
            raise ValueError
        lat_min, lat_max, lon_min, lon_max = (float(x) for x in parts)
    except ValueError:
        raise CLIError(f"--region expects LAT_MIN,LAT_MAX,LON_MIN,LON_MAX in degrees, got {text!r}") from None
    return lat_min, lat_max, lon_min, lon_max


def _parse_crs(text: str | None) -> str | None:
    if text is None:
        return None
    match = re.fullmatch(r"\s*EPSG:(\d+)\s*", text, flags=re.IGNORECASE)
    if match is None:
        raise CLIError(f"--crs expects EPSG:N (e.g. EPSG:32632), got {text!r}")
    return f"EPSG:{int(match.group(1))}"


def _parse_date(text: str | None) -> Any:
    from datetime import date

    if text is None:
        return None
    try:
        if not re.fullmatch(r"\d{4}-\d{2}-\d{2}", text):
            raise ValueError
        return date.fromisoformat(text)
    except ValueError:
        raise CLIError(f"--date expects a calendar date YYYY-MM-DD, got {text!r}") from None


def env_grid(args: argparse.Namespace, points: Sequence[tuple[float, float]] = ()) -> Any:
    """The GridSpec of --region, --crs and --date.

    Without --region: the paper's region, unless ``points`` (lat, lon in degrees: a task's start and
    target, the point of ``field --at``) do not all lie in it; then the region built around them
    (``Region.around``: a margin of 200 km or half their separation, whichever is more).
    """
    from geomagnav.field import GridSpec, Region

    crs = _parse_crs(args.crs)
    if args.region is not None:
        region = Region(*_parse_region(args.region), crs=crs)
    else:
        region = Region(crs=crs)
        if points and not all(bool(region.contains(lat, lon)) for lat, lon in points):
            lats, lons = zip(*points, strict=True)
            region = Region.around(lats, lons, crs=crs)
    when = _parse_date(args.date)
    return GridSpec(region=region, **({"when": when} if when is not None else {}))


def env_config(args: argparse.Namespace, points: Sequence[tuple[float, float]] = ()) -> Any:
    """The NavConfig of a command: its grid from :func:`env_grid`, its --sensor, --noise and
    --max-steps where the command has them."""
    config = _config(getattr(args, "noise", "none"), getattr(args, "max_steps", None)).replace(
        grid=env_grid(args, points))
    return _with_sensor(config, args) if hasattr(args, "sensor") else config


# ---------------------------------------------------------------------- checks before any work
# Every command's options go through _preflight before its handler runs: a bad output path, an output
# that is also an input, a seed or a size that cannot work ends in one line before the first step.

#: Options naming a file the command writes / reads / a folder it writes into.
_OUTPUT_FILE_OPTIONS = ("json", "plot", "onnx")
_INPUT_FILE_OPTIONS = ("tasks_file", "config")
_MODEL_OPTIONS = ("model", "init")
_SEED_OPTIONS = ("seed", "eval_seed", "sampler_seed")
#: Options counting tasks that the command flies all at once (with their steps).
_TASK_COUNT_OPTIONS = ("tasks", "decision_tasks", "eval_tasks")
MAX_SEED = 2**32 - 1  # NumPy's legacy seeding and SB3 take at most 32 bits


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def _navigate_plot(args: argparse.Namespace) -> str:
    """Where ``navigate`` writes its map: --plot, or results/navigate-AGENT.png."""
    return args.plot or f"results/navigate-{args.agent}.png"


def _model_files(name: str, model: str | None) -> list[Path]:
    """The files a model option reads: the card, its weights and, for a pair, its members' cards and
    weights. Best effort: a card that cannot be read is reported by the command's own loading."""
    from geomagnav.agents.loading import card_file, model_card_path, read_card

    try:
        cards = [model_card_path(name, model)]
    except ValueError:
        return [Path(model)] if model else []
    files: list[Path] = []
    while cards and len(files) < 16:  # a pair's members are single models; the bound stops a cycle
        card = cards.pop()
        files.append(card)
        try:
            data = read_card(card, name)
            if "weights" in data:
                files.append(card_file(card, data["weights"], "weights"))
            if isinstance(data.get("members"), dict):
                cards += [card_file(card, m, "member") for m in data["members"].values()]
        except ValueError:
            continue
    return files


def _input_files(args: argparse.Namespace) -> list[Path]:
    files = [Path(v) for k in _INPUT_FILE_OPTIONS if (v := getattr(args, k, None))]
    from geomagnav.agents.registry import navigator_names

    learned = navigator_names("learned")
    algo = getattr(args, "algo", None) or getattr(args, "agent", None)
    algo = "ppo-lstm" if args.command == "export" else algo
    for option in _MODEL_OPTIONS:
        value = getattr(args, option, None)
        # a learned agent without --model reads the shipped model: that is an input too
        if value is not None or (option == "model" and algo in learned):
            files += _model_files(algo if algo in learned else "ppo-lstm", value)
    return files


def _output_paths(args: argparse.Namespace) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """(option, file) the command writes and (option, folder) it writes into, defaults included."""
    files = [(_option(k), v) for k in _OUTPUT_FILE_OPTIONS if (v := getattr(args, k, None))]
    if args.command == "navigate" and not args.plot:
        files.append(("the default map", _navigate_plot(args)))
    folders = [("--out", args.out)] if getattr(args, "out", None) else []
    if args.command == "train" and not args.out:
        from geomagnav.experiments.train import run_name

        folders.append(("the default run folder", f"results/train/{run_name(args.algo, args.seed)}"))
    if args.command in ("tune", "sweep"):
        from geomagnav.experiments.tune.defaults import DEFAULT_STORAGE

        if not args.out:
            folders.append(("the default study folder", f"results/{args.command}"))
        storage = args.storage or DEFAULT_STORAGE
        if storage.startswith("sqlite:///") and storage != "sqlite:///:memory:":
            files.append(("--storage", storage.removeprefix("sqlite:///")))
    return files, folders


def check_paths(args: argparse.Namespace) -> None:
    """Every output of the command can be written, and none is one of its inputs or another output."""
    from geomagnav.atomic import OutputPathError, check_output, check_output_dir

    inputs = _input_files(args)
    files, folders = _output_paths(args)
    seen: dict[str, str] = {}
    for option, path in files:
        try:
            target = check_output(path, inputs)
        except OutputPathError as exc:
            raise CLIError(f"{option}: {exc}") from None
        key = str(target.absolute())
        if key in seen:
            raise CLIError(f"{seen[key]} and {option} both write {path}")
        seen[key] = option
    for option, folder in folders:
        try:
            check_output_dir(folder, inputs)
        except OutputPathError as exc:
            raise CLIError(f"{option}: {exc}") from None


def check_numbers(args: argparse.Namespace) -> None:
    """Seeds, the step budget and task counts, each named by its option when out of range."""
    for name in _SEED_OPTIONS:
        value = getattr(args, name, None)
        if value is not None and not 0 <= value <= MAX_SEED:
            raise CLIError(f"{_option(name)} must be an integer from 0 to {MAX_SEED}, got {value}")
    max_steps = getattr(args, "max_steps", None)
    if max_steps is not None and max_steps < 1:
        raise CLIError(f"--max-steps must be at least 1, got {max_steps}")
    # (option to blame, its value, tasks flown at once); navigate flies one task of --max-steps
    counts = [(_option(name), getattr(args, name, None), getattr(args, name, None)) for name in _TASK_COUNT_OPTIONS]
    if args.command == "navigate":
        counts.append(("--max-steps", max_steps, 1))
    for option, value, tasks in counts:
        if value is None or getattr(args, "tasks_file", None):
            continue
        if value < 1:
            raise CLIError(f"{option} must be positive, got {value}")
        from geomagnav.experiments.evaluate import check_batch_fits

        try:
            check_batch_fits(tasks, max_steps)
        except MemoryError as exc:
            raise CLIError(f"{option} {value}: {exc}") from None


def _preflight(args: argparse.Namespace) -> None:
    check_numbers(args)
    check_paths(args)


# ---------------------------------------------------------------------- commands
def cmd_field(args: argparse.Namespace) -> None:
    from geomagnav.envs.tasks import parse_place
    from geomagnav.field import FieldGrid

    if args.json is not None and args.at is None:
        raise CLIError("--json writes the elements at a point: give --at LAT,LON too")
    at = parse_place(args.at)[1:] if args.at is not None else None
    grid = FieldGrid.load(env_grid(args, [at] if at else []))
    if args.at is None and args.plot is None and args.json is None:
        print(f"field grid {grid.shape[0]}x{grid.shape[1]} nodes at {grid.h:g} km; "
              f"n {grid.n0:.0f}..{grid.n1:.0f} km, e {grid.e0:.0f}..{grid.e1:.0f} km ({grid.region.label()}, "
              f"{grid.region.crs}, {grid.spec.when.isoformat()})")
    if at is not None:
        lat, lon = at
        if not grid.region.contains(lat, lon):
            raise CLIError(f"({lat}, {lon}) is outside the region of the field grid")
        elements = grid.elements_at(lat, lon).as_dict()
        units = {"D": "deg", "I": "deg"}
        print(f"IGRF-14 at lat {lat:.4f}, lon {lon:.4f} ({grid.spec.when.isoformat()}, {grid.spec.height_km:g} km):")
        for key, value in elements.items():
            print(f"  {key} = {value:12.3f} {units.get(key, 'nT')}")
        _write_json(args.json, {"lat": lat, "lon": lon, "date": grid.spec.when.isoformat(), **elements})
    if args.plot is not None:
        from geomagnav.experiments.figures import plot_field_maps

        print(f"wrote {plot_field_maps(grid, args.plot)}")


def _config(noise: str, max_steps: int | None = None) -> Any:
    from geomagnav.envs import NavConfig

    config = NavConfig().replace(noise=noise)
    return config.replace(max_steps=max_steps) if max_steps is not None else config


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

    config = env_config(args, [parse_place(args.from_)[1:], parse_place(args.to)[1:]])
    navigator = _navigator(args, config)
    grid = FieldGrid.load(config.grid)
    print(f"region {grid.region.label()} on {grid.region.crs}, field of {grid.spec.when.isoformat()}")
    task = place_task(grid.region, args.from_, args.to)
    run = run_tasks(navigator, [task], config, grid, seed=args.seed, progress=False, label=args.agent)
    ep = run.episodes[0]
    outcome = "reached the target" if ep.success else "did not reach the target"
    print(f"{args.agent} {task.name}: {outcome} in {ep.steps} steps; path {ep.path_km:.1f} km for "
          f"{ep.straight_km:.1f} km straight; final error {ep.final_error_km:.1f} km")
    _print_metrics(args.agent, run.metrics())
    _write_json(args.json, run_json(run, grid, config, args.model, args.seed))
    plot = _navigate_plot(args)
    plot_trajectories(grid, {args.agent: [ep.trajectory]}, ep.trajectory[:1], ep.target[None], plot,
                      title=f"{args.agent}: {task.name}, noise {config.noise.name}")
    print(f"wrote {plot}")


def training_nav(args: argparse.Namespace) -> Any:
    """The env ``geomagnav train`` trains on, from its --noise, --noise-scales and --beta."""
    nav = env_config(args)
    if args.noise_scales:
        try:
            scales = tuple(float(x) for x in args.noise_scales.split(","))
        except ValueError:
            raise CLIError(f"--noise-scales expects numbers separated by commas, got {args.noise_scales!r}") from None
        nav = nav.replace(noise_scales=scales)
    if args.beta is not None:
        if not args.beta >= 0:
            raise CLIError(f"--beta must be a number >= 0, got {args.beta}")
        nav = nav.replace(beta=args.beta)
    if args.world:
        if args.region is not None:
            raise CLIError("--world trains on the world's training regions; give it or --region, not both")
        from geomagnav.experiments.train import world_config

        nav = world_config(nav)
    return nav


def cmd_train(args: argparse.Namespace) -> None:
    from geomagnav.experiments.train import describe, run_name, train_ppo_lstm

    if args.timesteps is not None and args.timesteps < 1:
        raise CLIError(f"--timesteps must be positive, got {args.timesteps}")
    out = Path(args.out or f"results/train/{run_name(args.algo, args.seed)}")
    nav = training_nav(args)
    if args.init is not None and (args.algo != "ppo-lstm" or args.teacher is not None):
        raise CLIError("--init starts a PPO run of --algo ppo-lstm from a trained model; not with "
                       + ("--teacher" if args.teacher is not None else f"--algo {args.algo}"))
    given = {k: getattr(args, k) for k in ("teacher_margin", "teacher_forgetting", "teacher_linearization",
                                            "teacher_weave_deg")}
    if args.teacher is None and any(v is not None for v in given.values()):
        raise CLIError("the --teacher-* options set the teacher of --teacher filter-oracle; give --teacher")
    if args.teacher is not None:
        if args.algo != "ppo-lstm":
            raise CLIError("--teacher trains a ppo-lstm student; use it with --algo ppo-lstm")
        from geomagnav.experiments.imitate import ImitationConfig, imitate

        icfg = ImitationConfig(teacher=args.teacher, **{k: v for k, v in given.items() if v is not None})
        card = imitate(out, args.timesteps, args.seed, nav, args.inputs, Path(args.config) if args.config else None,
                       icfg,
                       args.resume, on_round=lambda r, n, loss: print(f"round {r}/{n}: loss {loss:.4f}", flush=True))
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
              f"set noisy = 1 for a vehicle whose estimator reports a long-fit RMS residual (feature 33) above "
              f"{navigator.threshold_nT:g} nT at step {navigator.decide_at_step} or later, once its fit exists, "
              "and keep it for the episode")


def cmd_bench(args: argparse.Namespace) -> None:
    from geomagnav.experiments.bench import SUITES

    names = args.suite or ["field", "env", "decision"]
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
    if args.world:
        from geomagnav.paper.world import write_world_report

        command = f"geomagnav reproduce --world --tasks {args.tasks}"
        print(f"wrote {write_world_report(Path(args.out), args.tasks, command=command)}")
        return
    from geomagnav.paper.reproduce import ReproduceOptions, reproduce, reproduction_json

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


# ---------------------------------------------------------------------- parser
class OneLineParser(argparse.ArgumentParser):
    """argparse with its usage errors in one line (SPEC section 8), pointing at ``--help`` instead of
    printing the usage block; the subcommands' parsers are of this class too."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="geomagnav", description="Map-free geomagnetic navigation on IGRF-14.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, handler: Callable[[argparse.Namespace], None], help_: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(handler=handler)
        return p

    p = add("demo", cmd_demo, "the main job on embedded defaults: navigators on city pairs and random tasks")
    p.add_argument("--out", default="results/demo", help="output folder (default results/demo)")
    add_env_options(p)

    p = add("field", cmd_field, "build or load the IGRF-14 field grid; print, write or plot it")
    p.add_argument("--at", metavar="LAT,LON", help="print X, Y, Z, F, H, D, I at a point (degrees, or a place name)")
    p.add_argument("--plot", metavar="PATH", help="write the Figure 5 maps (F, X, Y, Z) as PNG")
    p.add_argument("--json", metavar="PATH", help="write the elements at --at as JSON (keys X..I)")
    add_env_options(p)

    def add_run_options(p: argparse.ArgumentParser) -> None:
        from geomagnav.agents.registry import NAVIGATORS

        p.add_argument("--agent", required=True, metavar="NAME",
                       help="; ".join(f"{s.name}: {s.summary}" + (" (privileged)" if s.privileged else "")
                                      for s in NAVIGATORS.values()))
        p.add_argument("--model", help="model file of a learned agent (default: the shipped model)")
        p.add_argument("--noise", default="none", help="none, a sigma in nT (e.g. 100) or rm3100 (default none)")
        p.add_argument("--seed", type=int, default=0, help="seed of the tasks and the env (default 0)")
        p.add_argument("--max-steps", type=int, help="step budget (default 400)")
        p.add_argument("--json", metavar="PATH", help="write the results as JSON")
        p.add_argument("--plot", metavar="PATH", help="write a trajectory map (PNG)")
        add_env_options(p)

    p = add("evaluate", cmd_evaluate, "run a navigator on many tasks and report SR, SPL and the other metrics")
    add_run_options(p)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--tasks", type=int, default=300, help="number of random tasks (default 300)")
    group.add_argument("--tasks-file", metavar="F", help="JSON task file instead of random tasks")

    p = add("navigate", cmd_navigate, "run a navigator on one task and write its trajectory map")
    add_run_options(p)
    p.add_argument("--from", dest="from_", required=True, metavar="P", help="start: a place name or LAT,LON")
    p.add_argument("--to", required=True, metavar="P", help="target: a place name or LAT,LON")

    p = add("train", cmd_train, "train a learned navigator (checkpoints, curves, model card)")
    p.add_argument("--algo", required=True, choices=("ppo", "ppo-lstm"))
    p.add_argument("--config", metavar="YAML", help="hyperparameters (default: the paper's Table 1)")
    p.add_argument("--timesteps", type=int, help="training steps (default: the config's, 1,000,000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", default="none", help="sensor noise during training (default none, as the paper)")
    p.add_argument("--noise-scales", metavar="F,F,...",
                   help="curriculum: each episode scales the noise by one of these factors, e.g. 0,0.25,0.5,1")
    p.add_argument("--beta", type=float, help="weight of the reward's heading term (default 0.1; docs/environment.md)")
    p.add_argument("--world", action="store_true",
                   help="train on the world's training regions (geomagnav.field.world: 31 boxes over the globe, "
                        "one drawn per episode) instead of one region; the held-out regions are never trained on")
    p.add_argument("--out", metavar="DIR", help="run folder (default results/train/ALGO-seedS)")
    add_env_options(p)
    p.add_argument("--resume", action="store_true", help="continue from the run folder's checkpoint")
    from geomagnav.inputs.kinds import DEFAULT_INPUTS, INPUT_KINDS

    p.add_argument("--inputs", default=DEFAULT_INPUTS, choices=tuple(INPUT_KINDS),
                   help="policy inputs: " + "; ".join(f"{k.name}: {k.summary}" for k in INPUT_KINDS.values()))
    p.add_argument("--init", metavar="MODEL",
                   help="ppo-lstm only: start PPO from this model (card path or shipped name, same --inputs), "
                        "e.g. to fine-tune a DAgger student; see actor_warmup_updates in the config")
    p.add_argument("--teacher", choices=("filter-oracle",),
                   help="ppo-lstm only: instead of PPO, DAgger from this privileged navigator; the student "
                        "sees only its --inputs (geomagnav.experiments.imitate); --timesteps counts all "
                        "rounds' samples (512k a round; default 10 rounds)")
    p.add_argument("--teacher-margin", type=float,
                   help="with --teacher filter-oracle: its aim's pull-back along its estimate's long axis, "
                        "in σ (default 1; 0 heads straight for the estimate)")
    p.add_argument("--teacher-forgetting", type=float,
                   help="with --teacher filter-oracle: its filter's forgetting per step (default 0.98)")
    p.add_argument("--teacher-weave-deg", type=float,
                   help="with --teacher filter-oracle: its end-game weave across the target's line, degrees "
                        "(default 20; 0: none)")
    p.add_argument("--teacher-linearization", choices=("trapezoid", "tangent"),
                   help="with --teacher filter-oracle: each past constraint's gradient, the mean of its own and "
                        "the current one (trapezoid, default) or its own (tangent)")

    p = add("reproduce", cmd_reproduce, "every protocol of the paper (Tables 2, 3; Figures 5, 6, 7, 10, 12) "
                                        "into one REPORT.md")
    p.add_argument("--quick", action="store_true",
                   help="use the shipped models (under 10 minutes) instead of training every learned model again")
    p.add_argument("--out", default="results/reproduce", metavar="DIR",
                   help="output folder (default results/reproduce)")
    p.add_argument("--seeds", type=int, default=3, help="evaluation seeds: task sets and env seeds 0..K-1 (default 3)")
    p.add_argument("--tasks", type=int, default=300, help="random tasks per seed in Table 2 (default 300, the paper's)")
    p.add_argument("--decision-tasks", type=int, default=200,
                   help="identical single-vehicle tasks of Figure 12 (default 200, the paper's)")
    p.add_argument("--world", action="store_true",
                   help="instead of the paper's protocols, the world protocol: the shipped navigators in the 12 "
                        "held-out regions, both sensors, noise none / 100 nT / rm3100, --tasks tasks each "
                        "-> OUT/WORLD.md (default 300 tasks; 100 is the issue's protocol)")
    p.add_argument("--json", metavar="PATH", help="also write the report's numbers as JSON")

    p = add("export", cmd_export, "export a PPO-LSTM policy to ONNX for edge devices")
    p.add_argument("--model", help="model card or shipped model name (default: the shipped ppo-lstm)")
    p.add_argument("--onnx", required=True, metavar="OUT", help="output .onnx file")

    p = add("bench", cmd_bench, "performance benchmarks, ours vs the reference libraries, as JSON")
    p.add_argument("--suite", action="append", help="run only this suite (repeatable): field, env, decision, train")
    p.add_argument("--train", action="store_true",
                   help="add the trainer suite: ours vs sb3-contrib RecurrentPPO, 20k steps each (~3 min)")
    p.add_argument("--paper-setup", action="store_true",
                   help="with the trainer suite, also sb3-contrib with one env of 2048 steps, the paper's set-up "
                        "(~4 more minutes)")
    p.add_argument("--json", metavar="PATH", help="also write the results to this file")
    def add_study_options(p: argparse.ArgumentParser, what: str) -> None:
        from geomagnav.experiments.tune.defaults import DEFAULT_STORAGE, EVAL_SEED, EVAL_TASKS, HEARTBEAT_S

        p.add_argument("--algo", required=True, choices=("ppo", "ppo-lstm"))
        p.add_argument("--timesteps", type=int, help="training steps per trial (default: the config's)")
        p.add_argument("--storage", metavar="URL", help=f"Optuna RDB URL shared by all workers, e.g. "
                       f"postgresql://user@host/db (default {DEFAULT_STORAGE})")
        p.add_argument("--study", metavar="NAME", help=f"study name; workers with the same one share it "
                       f"(default {what}-ALGO)")
        p.add_argument("--timeout", type=float, metavar="S", help="stop starting trials after S seconds")
        p.add_argument("--out", metavar="DIR", help=f"trial runs (default results/{what}/STUDY)")
        p.add_argument("--noise", default="none", help="sensor noise in training and evaluation (default none)")
        p.add_argument("--eval-tasks", type=int, default=EVAL_TASKS,
                       help=f"held-out random tasks of the objective (default {EVAL_TASKS})")
        p.add_argument("--eval-seed", type=int, default=EVAL_SEED,
                       help=f"seed of the held-out tasks and their env, never a training seed (default {EVAL_SEED})")
        p.add_argument("--heartbeat", type=int, default=HEARTBEAT_S, metavar="S",
                       help=f"worker heartbeat; a trial silent for 2*S s is failed and retried (default {HEARTBEAT_S})")
        p.add_argument("--json", metavar="PATH", help="write the study's results as JSON")
        add_env_options(p)

    p = add("tune", cmd_tune, "Optuna hyperparameter study (SQLite file by default, any RDB URL for many workers)")
    add_study_options(p, "tune")
    p.add_argument("--trials", type=int, required=True, help="the study ends with N trials complete or pruned")
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial (default 0)")
    p.add_argument("--config", metavar="YAML", help="base config the sampled values override (default Table 1)")
    p.add_argument("--sampler-seed", type=int, help="seed of the TPE sampler (default random)")

    p = add("sweep", cmd_sweep, "train one config with K seeds; mean and 95 %% CI of the held-out SR and SPL")
    add_study_options(p, "sweep")
    p.add_argument("--seeds", type=int, required=True, metavar="K", help="training seeds S..S+K-1")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first training seed (default 0)")
    p.add_argument("--config", metavar="YAML", help="the config (default Table 1), e.g. the best.yaml of a tune")
    for name in SENSOR_COMMANDS:
        _add_sensor_option(sub.choices[name])
    return parser


# Options whose value may be a southern/western "LAT,LON" such as -8.84,13.23 (or a --region such as
# -35,-25,140,150), which argparse would
# otherwise take for an option.
_LATLON_OPTIONS = ("--at", "--from", "--to", "--region")


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in _LATLON_OPTIONS:
            value = next(it, None)
            if value is not None and _is_numbers(value):
                out.append(f"{arg}={value}")
                continue
            out.append(arg)
            if value is not None:
                out.append(value)
        else:
            out.append(arg)
    return out


def _is_numbers(value: str) -> bool:
    """``-8.84,13.23``, ``-inf,13``, ``-.9e1,13``: a value starting with '-' whose comma-separated parts
    all parse as numbers (inf and nan included; the place parser then judges them)."""
    if not value.startswith("-"):
        return False
    try:
        [float(part) for part in value.split(",")]
    except ValueError:
        return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args, unknown = parser.parse_known_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # --help (0) or a usage error (2, already one line on stderr)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    if unknown:  # named by the command they were given to, not by the top-level parser
        print(f"geomagnav {args.command}: error: unrecognized arguments: {' '.join(unknown)} "
              f"(see geomagnav {args.command} --help)", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        _preflight(args)
        args.handler(args)
    except (CLIError, ValueError, OSError) as exc:  # OSError: a file system failure, not a bug
        print(f"geomagnav {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print(f"geomagnav {args.command}: error: out of memory", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"geomagnav {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
