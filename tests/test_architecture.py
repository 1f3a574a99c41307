"""The package's shape: imports run one way, and each concept the engines share is written once."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ident"


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module(p): p for p in PACKAGE.rglob("*.py")}


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node of ``tree`` but those under ``if TYPE_CHECKING:``, which only name types."""
    nodes, pending = [], [tree]
    while pending:
        node = pending.pop()
        nodes.append(node)
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and isinstance(child.test, ast.Name) and child.test.id == "TYPE_CHECKING":
                pending += child.orelse
            else:
                pending.append(child)
    return nodes


def _imports(path: Path) -> set[str]:
    """Every ident module ``path`` imports when it runs, at its top or inside a function."""
    found = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        found |= {name for name in names if name in MODULES}
    return found


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_no_module_imports_back_into_a_module_that_imports_it() -> None:
    # a package imports its children (lazily, by name); the cycles that matter are between modules
    graph = {m: {t for t in _imports(p) if not m.startswith(t + ".") and not t.startswith(m + ".")}
             for m, p in MODULES.items()}  # fmt: skip
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_pipeline_module_is_gone() -> None:
    assert "ident.pipeline" not in MODULES and "ident.fit.engine" in MODULES


def _definitions(name: str) -> list[str]:
    pattern = re.compile(rf"^\s*def {name}\(", re.MULTILINE)
    return sorted(_module(p) for p in PACKAGE.rglob("*.py") if pattern.search(p.read_text(encoding="utf-8")))


@pytest.mark.parametrize(
    ("function", "home"),
    [
        ("least_squares_in_box", "ident.fit.search"),  # the bounded search of both engines
        ("delay_grid", "ident.fit.delay"),
        ("default_max_delay", "ident.fit.delay"),
        ("parameter_budget", "ident.fit.validation"),  # how many parameters N frequencies determine
        ("held_out_frequencies", "ident.fit.validation"),
        ("held_out_error", "ident.fit.validation"),
        ("parameter_covariance", "ident.fit.band"),
        ("solve_scaled", "ident.fit.least_squares"),
        ("forbidden_poles", "ident.fit.credible"),  # the poles the data cannot place
        ("poles_on_bounds", "ident.fit.credible"),
        ("format_polynomial", "ident.models.formatting"),
        ("format_delay", "ident.models.formatting"),
        ("load_model", "ident.models.document"),
    ],
)
def test_a_shared_concept_is_defined_once(function: str, home: str) -> None:
    assert _definitions(function) == [home]


def test_one_search_and_one_linear_solve() -> None:
    """No fitter calls another optimiser or solves least squares of its own."""
    for module, path in MODULES.items():
        text = path.read_text(encoding="utf-8")
        if module != "ident.fit.least_squares":
            assert "linalg.lstsq" not in text and "pinv(" not in text, module
        assert (
            not re.search(r"\b(leastsq|minimize_scalar|least_squares)\(", text)
            or module == "ident.fit.channel.optimize"
        ), module


def test_no_command_is_longer_than_sixty_lines() -> None:
    for path in (PACKAGE / "cli").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef):
                assert node.end_lineno - node.lineno + 1 <= 60, f"{path.name}: {node.name}"


def test_the_front_door_is_three_names_and_its_help_has_an_example() -> None:
    import pydoc

    import ident
    from ident import FitSettings, fit, load_model

    assert ident.fit is fit and callable(fit) and FitSettings().kind == "shared" and callable(load_model)
    text = pydoc.render_doc(ident.fit, renderer=pydoc.plaintext)
    assert "Examples" in text and ">>> model = fit(" in text  # run by tests/test_doctests.py
