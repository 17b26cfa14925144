"""No import circle through the experiments: the reproduction and the commands import the report,
the report never imports them back (docs/architecture.md: each layer imports only those above it).

The graph is read from the source (ast), so an import deferred into a function counts as much as
one at the top of a module: a deferred import only hides a circle, it does not remove it. Imports
under ``if TYPE_CHECKING:`` do not run and are not counted.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"


def _modules(src: Path) -> dict[str, tuple[Path, bool]]:
    """Every module of otshare under ``src``: its dotted name -> (file, whether a package)."""
    out = {}
    for path in sorted((src / "otshare").rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if package else parts)] = (path, package)
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for n in ast.walk(node)}
    return skip


def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Module -> the otshare modules it imports, at module level or inside a function."""
    modules = _modules(src)

    def owner(name: str) -> str | None:  # the module a dotted name lives in
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, (path, package) in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_nodes(tree)
        targets: set[str | None] = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets |= {owner(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the package the module is in
                    pkg = name if package else name.rpartition(".")[0]
                    for _ in range(node.level - 1):
                        pkg = pkg.rpartition(".")[0]
                    base = f"{pkg}.{base}" if base else pkg
                # `from pkg import submodule` imports the submodule; `from mod import name`, mod
                targets |= {owner(f"{base}.{a.name}") if f"{base}.{a.name}" in modules
                            else owner(base) for a in node.names}
        graph[name] = {t for t in targets if t is not None and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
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
            visit(v)
    return found


def _touching(found: list[list[str]], prefixes: tuple[str, ...]) -> list[list[str]]:
    return [c for c in found if any(m.startswith(prefixes) for m in c)]


EXPERIMENTS = ("otshare.experiments", "otshare.cli")


def test_no_import_circle_through_the_experiments():
    found = _touching(cycles(import_graph()), EXPERIMENTS)
    assert not found, f"import circles (deferred imports count): {found}"


def test_the_graph_sees_the_reproduction_import_the_report():
    """The check can fail: the reproduction imports the report (inside ``reproduce``), so the
    report importing the reproduction's module again, even inside a function, is a circle."""
    graph = import_graph()
    assert "otshare.experiments.report" in graph["otshare.experiments.reproduce"]
    assert "otshare.experiments.report.build" in graph["otshare.experiments.report"]
    graph["otshare.experiments.report.build"].add("otshare.experiments.reproduce")
    assert _touching(cycles(graph), EXPERIMENTS) == [[
        "otshare.experiments.report", "otshare.experiments.report.build",
        "otshare.experiments.reproduce"]]


def test_an_import_in_a_function_counts_one_under_type_checking_does_not(tmp_path):
    pkg = tmp_path / "otshare"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from otshare.b import x\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\n"
                              "if TYPE_CHECKING:\n    from otshare import a\n")
    assert import_graph(tmp_path) == {"otshare": set(), "otshare.a": {"otshare.b"},
                                      "otshare.b": set()}
