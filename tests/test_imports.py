"""The import graph of the puio package has no cycles, counting imports inside functions too.

The graph is read from the source with ``ast``: every ``from .x import y``, ``from . import x``,
``from puio.x import y`` and ``import puio.x``, at module level or inside a function. A function-level
import is a cycle postponed, not removed, so it counts; the only imports allowed inside functions
are of optional third-party packages (slow or not installed everywhere) and of plots.py from
result.py (matplotlib is only needed when a plot is drawn).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "python" / "puio"


#: Function-level imports that keep start-up fast, as ``(importer, imported)``: ``puio --help`` must
#: not load the reproduce and scale stacks (matplotlib, the designs), nor the version lookup.
LAZY_FOR_SPEED = {("cli", "__init__"), ("cli", "scale"), ("cli", "reproduce")}

#: Third-party packages that may be imported inside functions: optional extras, or slow to import.
OPTIONAL = {"matplotlib", "pandas", "xarray", "control", "scipy.signal", "tqdm", "dask", "cvxpy"}  # cvxpy: 1.2 s

#: puio modules that may be imported inside functions, as ``(importer, imported)``.
LAZY_INTERNAL = {("result", "plots")}


@dataclass(frozen=True)
class Import:
    importer: str  # module stem, "__init__" for the package
    imported: str  # a puio module stem, or the dotted name of another package
    internal: bool
    in_function: bool
    line: int


def _modules() -> set[str]:
    return {p.name.split(".")[0] for p in PACKAGE.iterdir() if p.suffix in (".py", ".so", ".pyd", ".pyi")}


def _imports(path: Path, modules: set[str]) -> list[Import]:
    me = path.stem
    out: list[Import] = []

    def add(target: str, internal: bool, node: ast.stmt, depth: int) -> None:
        out.append(Import(me, target, internal, depth > 0, node.lineno))

    def internal_from(module: str | None, names: list[str], node: ast.stmt, depth: int) -> None:
        if module:  # from .x import y / from puio.x import y
            add(module.split(".")[0], True, node, depth)
        else:  # from . import x, y: submodules, or names of the package's __init__
            for name in names:
                add(name if name in modules else "__init__", True, node, depth)

    def visit(node: ast.AST, depth: int) -> None:
        if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
            return  # annotations only: never imported at run time
        if isinstance(node, ast.ImportFrom):
            mod = node.module
            names = [a.name for a in node.names]
            if node.level > 0:
                internal_from(mod, names, node, depth)
            elif mod is not None and (mod == "puio" or mod.startswith("puio.")):
                internal_from(mod.partition(".")[2] or None, names, node, depth)
            else:
                add(mod or "", False, node, depth)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "puio" or a.name.startswith("puio."):
                    add(a.name.partition(".")[2].split(".")[0] or "__init__", True, node, depth)
                else:
                    add(a.name, False, node, depth)
        inner = depth + isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)), 0)
    return out


def import_graph() -> list[Import]:
    modules = _modules()
    return [imp for path in sorted(PACKAGE.glob("*.py")) for imp in _imports(path, modules)]


def cycles(edges: set[tuple[str, str]]) -> list[list[str]]:
    """The strongly connected components with a cycle (Tarjan), each sorted."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def strongconnect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph[v]:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    return found


def _describe(comp: list[str], imports: list[Import]) -> str:
    inside = [i for i in imports if i.internal and i.importer in comp and i.imported in comp]
    return "; ".join(
        f"{i.importer}.py:{i.line} imports {i.imported}{' (in a function)' if i.in_function else ''}" for i in inside
    )


def test_the_graph_is_read():  # the checker sees the imports it is meant to see
    imports = import_graph()
    edges = {(i.importer, i.imported) for i in imports if i.internal}
    assert ("simulate", "column") in edges and ("__init__", "simulate") in edges and ("io", "errors") in edges
    assert any(i.importer == "result" and i.imported == "plots" and i.in_function for i in imports)
    assert cycles({("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")}) == [["a", "b", "c"]]
    assert cycles({("a", "a")}) == [["a"]] and cycles({("a", "b")}) == []


def test_no_import_cycles_among_puio_modules():
    imports = import_graph()
    edges = {(i.importer, i.imported) for i in imports if i.internal}
    found = cycles(edges)
    assert not found, "import cycles: " + " | ".join(_describe(c, imports) for c in found)


def test_io_knows_no_puio_class():  # the classes register themselves with puio.io
    internal = {i.imported for i in import_graph() if i.importer == "io" and i.internal}
    assert internal <= {"errors", "_validate", "_files"}, internal  # helpers, no class


def test_function_level_imports_are_only_of_optional_packages():
    bad = []
    for i in import_graph():
        if not i.in_function or (i.importer, i.imported) in LAZY_FOR_SPEED:
            continue
        if i.internal:
            ok = (i.importer, i.imported) in LAZY_INTERNAL
        else:
            ok = i.imported in OPTIONAL or i.imported.split(".")[0] in OPTIONAL
        if not ok:
            bad.append(f"{i.importer}.py:{i.line} imports {i.imported} inside a function")
    assert not bad, "; ".join(bad)
