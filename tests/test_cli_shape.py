"""The shape of ``geomagnav.cli``: one module a command (its arguments, a frozen keyword-only options
dataclass whose fields are documented, its ``run``), short functions and modules, and a parser that
loads without torch or Optuna."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import geomagnav.cli
from geomagnav.cli import COMMANDS, build_parser

CLI = Path(geomagnav.cli.__file__).parent
MAX_FUNCTION_LINES = 60
MAX_MODULE_LINES = 400
#: The modules of cli/ that are no command's.
SHARED = {"__init__", "__main__", "checks", "common", "options"}


def _modules() -> list[Path]:
    return sorted(CLI.glob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.name)
def test_no_function_is_longer_than_60_lines(path: Path) -> None:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    long = [f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
            for node in ast.walk(tree) if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"{path.name}: functions over {MAX_FUNCTION_LINES} lines: {', '.join(long)}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.name)
def test_no_module_is_longer_than_400_lines(path: Path) -> None:
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_MODULE_LINES, f"{path.name}: {lines} lines"


def test_every_command_module_is_registered_in_the_parsers_order() -> None:
    assert {p.stem for p in _modules()} - SHARED == set(COMMANDS)
    assert all(command.__name__ == f"geomagnav.cli.{name}" and command.NAME == name
               for name, command in COMMANDS.items())
    parsers = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert list(parsers) == list(COMMANDS)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_has_a_frozen_keyword_only_options_dataclass(name: str) -> None:
    command = COMMANDS[name]
    options = command.Options
    assert dataclasses.is_dataclass(options) and options.__dataclass_params__.frozen
    assert all(f.kw_only for f in dataclasses.fields(options))
    assert isinstance(inspect.getattr_static(options, "from_args"), classmethod)
    assert list(inspect.signature(command.run).parameters) == ["options"]
    assert callable(command.add_arguments)


def _undocumented_fields(path: Path) -> list[str]:
    """Fields of the dataclasses in ``path`` with no docstring right after them."""
    missing = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if not isinstance(node, ast.ClassDef) or not any("dataclass" in ast.unparse(d) for d in node.decorator_list):
            continue
        body = node.body
        for i, item in enumerate(body):
            if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                after = body[i + 1] if i + 1 < len(body) else None
                if not (isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                        and isinstance(after.value.value, str)):
                    missing.append(f"{node.name}.{item.target.id}")
    return missing


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.name)
def test_every_options_field_documents_itself(path: Path) -> None:
    assert not _undocumented_fields(path)


def test_options_of_a_parsed_command_line() -> None:
    args = build_parser().parse_args(["evaluate", "--agent", "mpsc", "--tasks", "7", "--sensor", "strapdown"])
    options = COMMANDS["evaluate"].Options.from_args(args)
    assert (options.run.agent, options.tasks, options.run.env.sensor.sensor) == ("mpsc", 7, "strapdown")
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.tasks = 8  # type: ignore[misc]


def test_bench_names_the_suites_there_are() -> None:
    from geomagnav.cli.bench import DEFAULT_SUITES
    from geomagnav.experiments.bench import SUITES

    suite = next(a for a in build_parser()._subparsers._group_actions[0].choices["bench"]._actions  # type: ignore
                 if "--suite" in a.option_strings)
    assert ", ".join(SUITES) + " (" in suite.help and set(DEFAULT_SUITES) < set(SUITES)


def test_the_parser_loads_without_torch_or_optuna() -> None:
    code = ("import sys\nfrom geomagnav.cli import build_parser\nbuild_parser()\n"
            "print(sorted(m for m in ('torch', 'optuna', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
