"""The packages' modules import one another without circles, so their layers read bottom-up.

The imports are read from the source with ``ast`` (nothing is executed): module-level imports, and,
counted apart, imports inside functions (lazy imports); ``if TYPE_CHECKING:`` blocks are left out, since
they never run. Strongly connected components of more than one module are the circles.
Run ``python tests/test_import_layers.py`` to print both lists.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]
PACKAGES = ("nnwarmstart", "optimizer", "eval")


def modules(root: Path = ROOT) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, whether it is a package's ``__init__``)."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return out


def _type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def imports(name: str, path: Path, is_pkg: bool, known: dict) -> tuple[set[str], set[str]]:
    """(module-level, function-level) imports of ``name`` among ``known`` modules."""
    package = name if is_pkg else name.rpartition(".")[0]
    top: set[str] = set()
    lazy: set[str] = set()

    def owner(module: str) -> str | None:
        while module and module not in known:
            module = module.rpartition(".")[0]
        return module or None

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child):
                for stmt in child.orelse:
                    visit_one(stmt, in_function)
                continue
            visit_one(child, in_function)

    def visit_one(node: ast.AST, in_function: bool) -> None:
        inner = in_function or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        found: list[str] = []
        if isinstance(node, ast.Import):
            found = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base_module = ".".join(base + ([node.module] if node.module else []))
            else:
                base_module = node.module or ""
            for alias in node.names:
                sub = f"{base_module}.{alias.name}"
                found.append(sub if sub in known else base_module)
        for module in found:
            target = owner(module)
            if target and target != name:
                (lazy if inner else top).add(target)
        visit(node, inner)

    visit(ast.parse(path.read_text()), False)
    return top, lazy


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), sorted."""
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
    return sorted(found)


def graphs(root: Path = ROOT) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module-level import graph, the same with function-level imports added)."""
    known = modules(root)
    top, both = {}, {}
    for name, (path, is_pkg) in known.items():
        t, lazy = imports(name, path, is_pkg, known)
        top[name], both[name] = t, t | lazy
    return top, both


def test_the_finder_sees_a_circle(tmp_path):
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "nnwarmstart" / "a.py").write_text("from .b import x\n")
    (tmp_path / "nnwarmstart" / "b.py").write_text("def f():\n    from . import a\n")
    (tmp_path / "eval" / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                            "    from eval import d\n")
    (tmp_path / "eval" / "d.py").write_text("import eval.c\n")
    top, both = graphs(tmp_path)
    assert cycles(top) == []
    assert cycles(both) == [["nnwarmstart.a", "nnwarmstart.b"]]


def test_no_import_cycles_at_module_level():
    top, _ = graphs()
    assert "nnwarmstart.grid" in top and "optimizer.refine" in top and "eval.run" in top
    assert cycles(top) == []


def test_no_import_cycles_through_function_level_imports():
    _, both = graphs()
    assert cycles(both) == []


def test_core_imports_neither_optimizer_nor_eval():
    """docs/design.md's dependency rule: the core imports neither; ``optimizer`` only the core. The facade
    (planner, planning, workers, commands, distributed) joins them lazily and is left out here."""
    facade = ("nnwarmstart.planner", "nnwarmstart.planning", "nnwarmstart.workers", "nnwarmstart.commands",
              "nnwarmstart.distributed", "nnwarmstart.cli", "nnwarmstart.__main__")
    top, _ = graphs()
    for name, targets in top.items():
        if name.startswith("nnwarmstart") and not name.startswith(facade):
            assert not {t for t in targets if t.split(".")[0] in ("optimizer", "eval")}, name
        if name.startswith("optimizer"):
            assert not {t for t in targets if t.split(".")[0] == "eval"}, name


if __name__ == "__main__":
    top_graph, all_graph = graphs(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT)
    print("module-level cycles:", cycles(top_graph))
    print("cycles with function-level imports:", cycles(all_graph))
