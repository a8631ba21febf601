"""Checks before any work: every command's parsed arguments go through :func:`preflight` before its
``run``: a bad output path, an output that is also an input, a seed or a size that cannot work
ends in one line before the first step."""

from __future__ import annotations

import argparse
from pathlib import Path

from geomagnav.cli.navigate import map_path
from geomagnav.cli.options import CLIError, disturbances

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
    from geomagnav.agents.registry import navigator_names, split_wrappers

    learned = navigator_names("learned")
    algo = getattr(args, "algo", None) or getattr(args, "agent", None)
    algo = split_wrappers(algo)[0] if algo else algo  # mpsc+hard-iron reads what mpsc reads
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
        files.append(("the default map", map_path(args.plot, args.agent)))
    if args.command == "field" and args.plot and args.field == "wmmhr":
        from geomagnav.experiments.figures import crust_map_path

        files.append(("the crust map of --plot", str(crust_map_path(args.plot))))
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


def preflight(args: argparse.Namespace) -> None:
    """Every check of a command's parsed arguments, in order: numbers, disturbances, paths."""
    check_numbers(args)
    disturbances(args)  # --external, --speed, --bias
    check_paths(args)


