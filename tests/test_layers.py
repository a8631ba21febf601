"""The architecture (SPEC section 1): imports point down the chain only, and nothing imports ``analysis``.

field -> envs -> inputs -> agents -> experiments -> paper -> cli inside the package, with the research
scripts of the top-level ``analysis/`` (not shipped) on top: they import ``geomagnav`` and nothing else of
the repository, and ``geomagnav`` never imports them. Parsed from the source, so a lazy import inside a
function counts like one at the top.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import geomagnav

PACKAGE = Path(geomagnav.__file__).parent
ROOT = Path(__file__).resolve().parents[1]
#: The research scripts: a folder of the repository beside ``src/``, outside the wheel.
ANALYSIS = ROOT / "analysis"
#: Layer of each top-level part of the package; a module may import from its own layer or lower ones.
LAYERS = {"atomic": 0, "reading": 0, "cache": 0, "field": 1, "envs": 2, "inputs": 3, "agents": 4, "experiments": 5,
          "paper": 6, "cli": 7, "__main__": 7}
#: The repository's own top-level folders of code besides the package: the research scripts import none.
NOT_FOR_ANALYSIS = ("src", "tests", "benchmarks", "examples")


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
        where = f"{path.relative_to(PACKAGE)}:{line} imports {module}"
        assert module.split(".")[0] != "analysis", f"{where}: the package never imports the research scripts"
        part = _part(module)
        if part is None or part not in LAYERS:
            continue
        assert LAYERS[part] <= LAYERS[own], f"{where}, a higher layer ({part} above {own})"


def _analysis_scripts() -> list[Path]:
    return sorted(ANALYSIS.glob("*.py"))


def test_the_research_scripts_lie_outside_the_package() -> None:
    assert {p.stem for p in _analysis_scripts()} >= {"__init__", "success_check", "heading_world"}
    assert not list(PACKAGE.glob("analysis/*.py")), "the research scripts are not part of the wheel"


@pytest.mark.parametrize("path", _analysis_scripts(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_research_scripts_import_only_the_package(path: Path) -> None:
    for line, module in _imports(path):
        where = f"{path.relative_to(ROOT)}:{line} imports {module}"
        assert module.split(".")[0] not in NOT_FOR_ANALYSIS, f"{where}: the scripts import geomagnav, not {module}"
        part = _part(module)
        assert part is None or part in LAYERS, f"{where}: not a part of the package"


def test_the_check_catches_a_violation(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from geomagnav.experiments.evaluate import run_tasks\n")
    assert [m for _, m in _imports(bad)] == ["geomagnav.experiments.evaluate"]
    assert LAYERS[_part("geomagnav.experiments.evaluate")] > LAYERS["envs"]
    (tmp_path / "up.py").write_text("import analysis.gradient_gap\nfrom benchmarks import lstm_kernels\n")
    assert [m.split(".")[0] for _, m in _imports(tmp_path / "up.py")] == ["analysis", "benchmarks"]
    assert "benchmarks" in NOT_FOR_ANALYSIS


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (``from a import b`` names a.b where b is a module, else a;
    relative imports resolved; imports under ``if TYPE_CHECKING`` and inside functions count too)."""
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                edges |= {a.name for a in node.names if a.name in paths}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
                for alias in node.names:
                    target = f"{base}.{alias.name}"
                    edges.add(target if target in paths else base)
        graph[name] = {e for e in edges if e in paths and e != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while (member := stack.pop()) != node:
                        component.append(member)
                    component.append(node)
                    if len(component) > 1:
                        out.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                work.append((child, iter(sorted(graph[child]))))
            elif child in stack:
                low[node] = min(low[node], index[child])
    return out


def test_no_module_imports_itself_through_others() -> None:
    assert _cycles(_import_graph()) == []


def test_the_circle_check_finds_a_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
