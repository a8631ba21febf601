"""The package stays readable in pieces: no module over :data:`MAX_MODULE_LINES` lines (the research scripts
of ``analysis/`` neither), and no function of the orchestration layers (:data:`FUNCTION_CHECKED_PARTS`) over
:data:`MAX_FUNCTION_LINES` lines.

Parsed from the source; a function's length runs from its ``def`` line to its last line inclusive (its
decorators apart), and a nested function counts within its enclosing one as well as on its own.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import geomagnav

PACKAGE = Path(geomagnav.__file__).parent
#: The research scripts, beside ``src/`` and outside the wheel.
ANALYSIS = Path(__file__).resolve().parents[1] / "analysis"
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
#: The parts of the package (folders under ``src/geomagnav``) whose functions are held to
#: :data:`MAX_FUNCTION_LINES`.
FUNCTION_CHECKED_PARTS = ("experiments", "cli")


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _name(path: Path) -> str:
    return str(path.relative_to(PACKAGE if path.is_relative_to(PACKAGE) else ANALYSIS.parent))


def _long_functions(path: Path, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int]]:
    """The functions and methods of ``path`` over ``limit`` lines: (qualified name, lines), in source order."""
    out: list[tuple[str, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                lines = (child.end_lineno or child.lineno) - child.lineno + 1
                if lines > limit:
                    out.append((name, lines))
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)), "")
    return out


@pytest.mark.parametrize("path", _modules() + sorted(ANALYSIS.glob("*.py")), ids=_name)
def test_no_module_is_too_long(path: Path) -> None:
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_MODULE_LINES, f"{_name(path)} has {lines} lines (at most {MAX_MODULE_LINES})"


@pytest.mark.parametrize("path", [p for p in _modules() if p.relative_to(PACKAGE).parts[0] in FUNCTION_CHECKED_PARTS],
                         ids=_name)
def test_no_function_of_the_orchestration_layers_is_too_long(path: Path) -> None:
    long = _long_functions(path)
    assert not long, f"{_name(path)}: " + ", ".join(f"{name} has {n} lines" for name, n in long) \
        + f" (at most {MAX_FUNCTION_LINES})"


def test_the_checked_parts_are_parts_of_the_package() -> None:
    for part in FUNCTION_CHECKED_PARTS:
        assert (PACKAGE / part).is_dir(), part


def test_the_function_check_counts_def_to_last_line(tmp_path: Path) -> None:
    source = tmp_path / "long.py"
    body = "".join(f"    x{i} = {i}\n" for i in range(60))
    source.write_text(f"@decorator\ndef long():\n{body}\n\nclass C:\n    def short(self):\n        return 1\n"
                      f"\n    def method(self):\n        def inner():\n{body.replace('    ', '            ')}"
                      "        return inner\n")
    assert _long_functions(source) == [("long", 61), ("C.method", 63), ("C.method.inner", 61)]
    assert _long_functions(source, 61) == [("C.method", 63)]
