"""The import graph of the installed packages has no circle, between modules or between folders.

A circle means two modules (or two folders) that cannot be understood, tested or replaced
apart. Folders are compared when neither contains the other (``rovd.ops`` and
``rovd.runtime``; a package and its own subpackage are one unit, and the module test covers
them). Every import counts, the lazy ones inside functions too (they are still a dependency);
only imports under ``if TYPE_CHECKING:`` are left out, as they never run.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# Where each installed package lives in the repository (pyproject's package-dir).
SOURCES = {"rovd": ROOT / "rovd", "rovd.drivers": ROOT / "drivers", "rovd.hil": ROOT / "hil"}


def _modules() -> dict[str, Path]:
    found: dict[str, Path] = {}
    for prefix, folder in SOURCES.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            found[".".join([prefix, *parts])] = path
    return found


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imported(name: str, path: Path, known: set[str]) -> set[str]:
    """The repository's modules that ``name`` (at ``path``) imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()

    def resolve(target: str) -> None:
        while target and target not in known:  # ``from a.b import c``: c may be a name in a.b
            target = target.rpartition(".")[0]
        if target and target != name:
            out.add(target)

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                resolve(alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                resolve(f"{base}.{alias.name}" if base else alias.name)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {name: _imported(name, path, known) for name, path in mods.items()}


def _folder(module: str, graph: dict[str, set[str]]) -> str:
    """The folder (package) a module lives in; a package's ``__init__`` is its own folder's."""
    is_package = any(m.startswith(module + ".") for m in graph)
    return module if is_package else module.rpartition(".")[0]


def _nested(a: str, b: str) -> bool:
    """One folder inside the other."""
    return a.startswith(b + ".") or b.startswith(a + ".")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def _explain(component: list[str], graph: dict[str, set[str]]) -> str:
    members = set(component)
    edges = [f"{a} -> {b}" for a in component for b in sorted(graph[a]) if b in members]
    return "; ".join(edges)


def test_no_module_imports_itself_round_a_circle():
    graph = _graph()
    circles = [_explain(c, graph) for c in _cycles(graph)]
    assert not circles, "import circles between modules: " + " | ".join(circles)


def test_no_folder_imports_itself_round_a_circle():
    graph = _graph()
    folders: dict[str, set[str]] = {}
    for module, targets in graph.items():
        src = _folder(module, graph)
        folders.setdefault(src, set())
        for t in targets:
            dst = _folder(t, graph)
            # Between a folder and its own subfolder (rovd.hil's bench and its experiments)
            # the modules are one unit; a circle among them is the module test's to find.
            if dst != src and not _nested(src, dst):
                folders[src].add(dst)
    circles = [_explain(c, folders) for c in _cycles(folders)]
    assert not circles, "import circles between folders: " + " | ".join(circles)


def test_the_graph_sees_the_known_imports():
    """The walker finds what a glance at the code shows (else a clean result means nothing)."""
    graph = _graph()
    assert "rovd.control.controllers" in graph["rovd.control.core"]
    assert any(t.startswith("rovd.drivers") for t in graph["rovd.runtime.daemon"])


@pytest.mark.parametrize(
    "edges, expected",
    [({"a": {"b"}, "b": {"a"}}, [["a", "b"]]), ({"a": {"b"}, "b": {"c"}, "c": set()}, [])],
)
def test_the_cycle_finder_finds_a_circle_and_only_a_circle(edges, expected):
    assert _cycles(edges) == expected
