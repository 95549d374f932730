"""The house in floors: the package's own imports obey the layer table of the README (AST, no import run).

Every ``import`` statement of every module counts, function-level and lazy ones included; only imports
under ``if TYPE_CHECKING:`` (never executed) are left out. A module may import from its own subpackage,
from lower floors, and from the foundation (errors, version, validation) — nothing above or beside it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "affmotion"

# Floor of each unit (a subpackage or a top-level module): imports only go to a lower floor or the same unit.
FLOORS = {
    "errors": 0,
    "_version": 0,
    "_validation": 0.5,  # names the errors
    "_compat": 0.5,
    "_kernel": 1,
    "model": 2,
    "objectives": 3,
    "solve": 4,
    "fitting": 5,
    "analysis": 5,
    "examples": 5,
    "io": 6,
    "export": 7,
    "plotting": 7,
    "tasks": 8,
    "demo": 8,
    "batch": 9,
    "editor": 9,
    "blender": 9,  # the add-on's packer; the add-on itself imports nothing of affmotion
    "cli": 10,
    "__main__": 11,
}

# The one upward edge: a motion shows itself in a notebook (Jupyter's _repr_html_) through the
# plotting layer, imported only when a notebook asks.
EXCEPTIONS = {("affmotion.model.motion", "affmotion.plotting.display")}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, child.end_lineno + 1))
    return lines


def _imports() -> dict[str, set[tuple[str, str]]]:
    """Module → {(imported module, imported name)} over the whole package."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    found: dict[str, set[tuple[str, str]]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_lines(tree)
        base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        edges: set[tuple[str, str]] = set()
        for node in ast.walk(tree):
            if getattr(node, "lineno", None) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    target = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] != "affmotion":
                    continue
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    edges.add((sub, "") if sub in modules else (target, alias.name))
            elif isinstance(node, ast.Import):
                edges.update((a.name, "") for a in node.names if a.name.split(".")[0] == "affmotion")
        found[name] = edges
    return found


IMPORTS = _imports()


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_unit_has_a_floor():
    units = {_unit(m) for m in IMPORTS} - {"__init__"}
    assert units <= FLOORS.keys(), f"modules outside the layer table: {sorted(units - FLOORS.keys())}"


@pytest.mark.parametrize("module", sorted(IMPORTS))
def test_imports_go_down(module):
    if module == "affmotion":
        return  # the façade re-exports the public names of every floor
    floor, unit = FLOORS[_unit(module)], _unit(module)
    wrong = []
    for target, _ in IMPORTS[module]:
        if target == "affmotion" or (module, target) in EXCEPTIONS:
            if target == "affmotion":
                wrong.append(f"{target} (the façade: import from the module that defines the name)")
            continue
        other = _unit(target)
        if other != unit and FLOORS[other] >= floor:
            wrong.append(f"{target} (floor {FLOORS[other]} >= {floor})")
    assert not wrong, f"{module} imports upward or sideways: {wrong}"


@pytest.mark.parametrize("module", sorted(IMPORTS))
def test_no_private_name_across_subpackages(module):
    wrong = []
    for target, name in IMPORTS[module]:
        if _unit(target) in (_unit(module), "_kernel") or module == "affmotion":
            continue
        private_module = any(part.startswith("_") and part != "__init__" for part in target.split(".")[2:])
        if private_module or (name.startswith("_") and not name.startswith("__")):
            wrong.append(f"{target}:{name}" if name else target)
    assert not wrong, f"{module} imports private names of another subpackage: {wrong}"


def test_no_import_cycle():
    graph = {
        m: {t for t, _ in edges if t in IMPORTS and t != m and (m, t) not in EXCEPTIONS} for m, edges in IMPORTS.items()
    }
    graph = {
        m: {t for t in targets if not (m.startswith(t + ".") and t != "affmotion")} for m, targets in graph.items()
    }
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append(path[path.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, f"import cycles: {cycles}"


def test_the_library_never_imports_the_command_line():
    users = sorted(
        m
        for m, edges in IMPORTS.items()
        if not m.startswith(("affmotion.cli", "affmotion.__main__")) and any(_unit(t) == "cli" for t, _ in edges)
    )
    assert users == []


def test_the_layer_test_sees_lazy_imports():
    # motion's notebook hook is a function-level import: the test must see it (else EXCEPTIONS is dead).
    assert "affmotion.plotting.display" in {target for target, _ in IMPORTS["affmotion.model.motion"]}


def _body_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    body = node.body
    first = body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        if len(body) == 1:
            return 0
        first = body[1]
    return body[-1].end_lineno - first.lineno + 1


def test_no_function_body_over_60_lines():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and _body_lines(node) > 60:
                long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} ({_body_lines(node)} lines)")
    assert long == []


def test_the_0_1_module_paths_import_the_moved_modules():
    import importlib
    import sys
    import warnings

    from affmotion import _compat

    for old, new in _compat.MOVED.items():
        sys.modules.pop(f"affmotion.{old}", None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            module = importlib.import_module(f"affmotion.{old}")
        assert module is importlib.import_module(f"affmotion.{new}")
        assert module.__spec__.name == f"affmotion.{new}"  # the alias leaves the module's own spec alone
        deprecations = [w for w in caught if issubclass(w.category, DeprecationWarning)]
        if old in _compat.STABLE:
            assert deprecations == [], old
        else:
            assert len(deprecations) == 1 and f"affmotion.{new}" in str(deprecations[0].message), old
            assert _compat.REMOVAL in str(deprecations[0].message)


def test_every_moved_path_is_in_the_alias_table():
    # The 0.1 layout: every module that sat in the top folder and no longer does has an alias.
    old_top = {
        "_affine", "_assembly", "_banded", "_bspline", "_fit_kernels", "_fit_numba", "_kernels", "_numba_kernels",
        "auxiliary", "baselines", "certificate", "comparison", "constraints", "display", "editing", "energy",
        "fit_plotting", "interpolation", "keyframes", "measures", "mocap", "motion", "normalization", "optimization",
        "parameterization", "pipeline", "problem", "results", "rigid", "rigidity", "rigidmode", "shapes",
        "smoothness", "sweep",
    }  # fmt: skip
    from affmotion import _compat

    assert set(_compat.MOVED) == old_top
    assert _compat.STABLE <= old_top
