"""The architecture (SPEC section 1): imports point down the chain only, and nothing imports ``analysis``.

field -> envs -> inputs -> agents -> experiments -> paper -> cli, with ``analysis`` (research scripts) on
top. Parsed from the source, so a lazy import inside a function counts like one at the top.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import geomagnav

PACKAGE = Path(geomagnav.__file__).parent
#: Layer of each top-level part of the package; a module may import from its own layer or lower ones.
LAYERS = {"atomic": 0, "reading": 0, "cache": 0, "field": 1, "envs": 2, "inputs": 3, "agents": 4, "experiments": 5,
          "paper": 6, "cli": 7, "__main__": 7, "analysis": 8}


def _part(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "geomagnav" and len(parts) > 1 else None


def _imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            if node.module == "geomagnav":  # from geomagnav import field
                out += [(node.lineno, f"geomagnav.{alias.name}") for alias in node.names]
    return out


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if p.relative_to(PACKAGE).parts[0] != "__init__.py")


def test_every_part_has_a_layer() -> None:
    parts = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in _modules()}
    assert parts <= set(LAYERS), f"parts without a layer: {parts - set(LAYERS)}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path: Path) -> None:
    own = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
    for line, module in _imports(path):
        part = _part(module)
        if part is None or part not in LAYERS:
            continue
        where = f"{path.relative_to(PACKAGE)}:{line} imports {module}"
        if own != "analysis":
            assert part != "analysis", f"{where}: nothing outside analysis/ may import it"
        assert LAYERS[part] <= LAYERS[own], f"{where}, a higher layer ({part} above {own})"


def test_the_check_catches_a_violation(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from geomagnav.experiments.evaluate import run_tasks\n")
    assert [m for _, m in _imports(bad)] == ["geomagnav.experiments.evaluate"]
    assert LAYERS[_part("geomagnav.experiments.evaluate")] > LAYERS["envs"]
