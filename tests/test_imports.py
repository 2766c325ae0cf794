"""The import graph of the puio package has no cycles, counting imports inside functions too, and no
module reaches into another module's private names.

The graph is read from the source with ``ast``: every ``from .x import y``, ``from . import x``,
``from puio.x import y`` and ``import puio.x``, at module level or inside a function. A function-level
import is a cycle postponed, not removed, so it counts; the only imports allowed inside functions
are of optional third-party packages (slow or not installed everywhere) and of plots.py from
result.py (matplotlib is only needed when a plot is drawn).

Private names (``_name``, not dunders) are read the same way: ``obj._name`` (and ``getattr(obj,
"_name")``) where ``obj`` is not ``self`` or ``cls`` is allowed only when every definition of
``_name`` in the package is in the accessing module itself; ``from .x import _name`` never is.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "python" / "puio"


#: Function-level imports that keep start-up fast, as ``(importer, imported)``: ``puio --help`` must
#: not load the reproduce and scale stacks (matplotlib, the designs), nor the version lookup.
LAZY_FOR_SPEED = {
    ("cli", "__init__"),
    ("cli", "studies.scale"),
    ("cli", "studies.reproduce"),
    ("cli", "online.serve_cli"),  # asyncua, only for puio serve and puio plant
}

#: Third-party packages that may be imported inside functions: optional extras, or slow to import.
OPTIONAL = {
    "matplotlib",
    "pandas",
    "xarray",
    "control",
    "scipy.signal",
    "tqdm",
    "dask",
    "cvxpy",
    "asyncua",  # the opcua extra: puio serve and puio plant only
    "cryptography",  # a dependency of asyncua: the certificates of puio serve
}  # cvxpy: 1.2 s

#: puio modules that may be imported inside functions, as ``(importer, imported)``.
LAZY_INTERNAL = {
    ("simulation.result", "studies.plots"),
    # diagnose runs estimate; recorded imports puio.online, whose estimator imports the diagnosis
    ("online.diagnosis", "simulation.recorded"),
    ("online.diagnosis_members", "simulation.recorded"),  # the same cycle, for the members' runs
}


@dataclass(frozen=True)
class Import:
    importer: str  # dotted module name below puio ("column.model"), "__init__" for the package
    imported: str  # a puio module (dotted, as the importer), or the dotted name of another package
    internal: bool
    in_function: bool
    line: int


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts) or "__init__"


def _modules() -> set[str]:
    """Every module of the package, dotted below puio (subpackages by their ``__init__``)."""
    out = {_module_name(p) for p in PACKAGE.rglob("*.py")}
    out |= {p.name.split(".")[0] for p in PACKAGE.iterdir() if p.suffix in (".so", ".pyd", ".pyi")}
    return out


def _resolve(name: str, modules: set[str]) -> str:
    """The module a dotted name below puio refers to: the longest prefix that is a module."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in modules:
            return ".".join(parts[:k])
    return name


def _imports(path: Path, modules: set[str]) -> list[Import]:
    me = _module_name(path)
    is_package = path.name == "__init__.py"
    out: list[Import] = []

    def add(target: str, internal: bool, node: ast.stmt, depth: int) -> None:
        out.append(Import(me, target, internal, depth > 0, node.lineno))

    def base(level: int) -> list[str]:  # the package that a relative import of this level starts from
        pkg = [] if me == "__init__" else me.split(".")
        if not is_package:
            pkg = pkg[:-1]
        return pkg[: len(pkg) - (level - 1)] if level > 1 else pkg

    def internal_from(prefix: list[str], module: str | None, names: list[str], node: ast.stmt, depth: int) -> None:
        # from .x import y / from puio.x import y / from . import x: y (or x) may be a submodule, or
        # a name defined by the module (a package's __init__ when nothing follows the dots)
        where = [*prefix, *(module.split(".") if module else [])]
        for name in names:
            dotted = ".".join([*where, name])
            add(dotted if dotted in modules else _resolve(".".join(where), modules) or "__init__", True, node, depth)

    def visit(node: ast.AST, depth: int) -> None:
        if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
            return  # annotations only: never imported at run time
        if isinstance(node, ast.ImportFrom):
            mod = node.module
            names = [a.name for a in node.names]
            if node.level > 0:
                internal_from(base(node.level), mod, names, node, depth)
            elif mod is not None and (mod == "puio" or mod.startswith("puio.")):
                internal_from([], mod.partition(".")[2] or None, names, node, depth)
            else:
                add(mod or "", False, node, depth)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "puio" or a.name.startswith("puio."):
                    add(_resolve(a.name.partition(".")[2], modules) or "__init__", True, node, depth)
                else:
                    add(a.name, False, node, depth)
        inner = depth + isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)), 0)
    return out


def import_graph() -> list[Import]:
    modules = _modules()
    return [imp for path in sorted(PACKAGE.rglob("*.py")) for imp in _imports(path, modules)]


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
        f"{i.importer}:{i.line} imports {i.imported}{' (in a function)' if i.in_function else ''}" for i in inside
    )


def test_the_graph_is_read():  # the checker sees the imports it is meant to see
    imports = import_graph()
    edges = {(i.importer, i.imported) for i in imports if i.internal}
    assert ("simulation.loop", "column.model") in edges and ("__init__", "simulation.loop") in edges
    assert ("io", "errors") in edges and ("column.model", "column.vle") in edges
    assert any(i.importer == "simulation.result" and i.imported == "studies.plots" and i.in_function for i in imports)
    assert cycles({("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")}) == [["a", "b", "c"]]
    assert cycles({("a", "a")}) == [["a"]] and cycles({("a", "b")}) == []


def test_no_import_cycles_among_puio_modules():
    imports = import_graph()
    edges = {(i.importer, i.imported) for i in imports if i.internal}
    found = cycles(edges)
    assert not found, "import cycles: " + " | ".join(_describe(c, imports) for c in found)


def test_io_knows_no_puio_class():  # the classes register themselves with puio.io
    internal = {i.imported for i in import_graph() if i.importer == "io" and i.internal}
    assert internal <= {"errors", "_util.validate", "_util.files", "_util.signing"}, internal  # helpers, no class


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
            bad.append(f"{i.importer}:{i.line} imports {i.imported} inside a function")
    assert not bad, "; ".join(bad)


def test_the_column_model_and_its_reduction_import_one_way():
    # model.py builds a ReducedColumn in Column.reduce (a module-level import); reduced.py uses only the
    # public side of a Column (core, balances, steady states) and column.profile's checks, and imports
    # model.py for annotations only (under TYPE_CHECKING, which the graph skips)
    pair = {"column.model", "column.reduced"}
    edges = {(i.importer, i.imported, i.in_function) for i in import_graph() if {i.importer, i.imported} == pair}
    assert edges == {("column.model", "column.reduced", False)}, edges


# --- private names ------------------------------------------------------------------------------------

#: Private names that a module may still reach across, as ``(module or subpackage, expression)`` mapped
#: to the reason (and the public name that will replace it). Every entry is a debt, so this stays small:
#: the test fails when an entry is no longer needed. None today.
PRIVATE_ACCESS_PENDING: dict[tuple[str, str], str] = {}


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _is_self(node: ast.AST) -> bool:
    return isinstance(node, ast.Name) and node.id in ("self", "cls")


def _trees() -> dict[str, ast.Module]:
    return {_module_name(p): ast.parse(p.read_text(encoding="utf-8"), str(p)) for p in sorted(PACKAGE.rglob("*.py"))}


def private_owners(trees: dict[str, ast.Module]) -> dict[str, set[str]]:
    """For each private name, the modules that define it: at module level, in a class body, or as
    ``self._name = ...`` / ``cls._name = ...``."""
    owners: dict[str, set[str]] = {}
    for me, tree in trees.items():

        def own(name: str, me: str = me) -> None:
            if _private(name):
                owners.setdefault(name, set()).add(me)

        bodies = [tree.body] + [n.body for n in ast.walk(tree) if isinstance(n, ast.ClassDef)]
        for body in bodies:
            for node in body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    own(node.name)
                targets = node.targets if isinstance(node, ast.Assign) else []
                if isinstance(node, (ast.AnnAssign, ast.AugAssign)):
                    targets = [node.target]
                for t in targets:
                    if isinstance(t, ast.Name):
                        own(t.id)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and _is_self(node.value):
                own(node.attr)
    return owners


def private_reaches(trees: dict[str, ast.Module]) -> list[tuple[str, int, str]]:
    """``(module, line, expression)`` of every use of another module's private name."""
    owners = private_owners(trees)
    found = []
    for me, tree in trees.items():
        for node in ast.walk(tree):
            name = None
            if isinstance(node, ast.Attribute) and _private(node.attr) and not _is_self(node.value):
                name = node.attr
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "hasattr", "setattr", "delattr")
                and len(node.args) >= 2
                and isinstance(node.args[1], ast.Constant)
                and isinstance(node.args[1].value, str)
                and _private(node.args[1].value)
                and not _is_self(node.args[0])
            ):
                name = node.args[1].value
            elif isinstance(node, ast.ImportFrom):
                for a in node.names:
                    if _private(a.name) and a.name != "_core":  # the compiled core is puio's own extension
                        found.append((me, node.lineno, f"from {'.' * node.level}{node.module or ''} import {a.name}"))
                continue
            if name is not None and owners.get(name) != {me}:
                found.append((me, node.lineno, ast.unparse(node)))
    return found


def _pending(module: str, expression: str) -> tuple[str, str] | None:
    for where, expr in PRIVATE_ACCESS_PENDING:
        if expr == expression and (module == where or module.startswith(where + ".")):
            return where, expr
    return None


def test_the_private_name_checker_sees_what_it_is_meant_to_see():
    trees = {
        "a": ast.parse(
            "class A:\n    def __init__(self):\n        self._x = 1\n    def f(self, other):\n        return other._x\n"
        ),
        "b": ast.parse(
            "from .a import A, _helper\ndef g(a):\n    return a._x + getattr(a, '_x') + a.__class__.__name__\n"
        ),
    }
    found = sorted(private_reaches(trees))
    assert found == [("b", 1, "from .a import _helper"), ("b", 3, "a._x"), ("b", 3, "getattr(a, '_x')")], found


def test_no_module_touches_another_modules_private_names():
    found = private_reaches(_trees())
    bad = [f"{m}:{line} {expr}" for m, line, expr in found if _pending(m, expr) is None]
    assert not bad, "private names of other modules: " + "; ".join(bad)
    used = {_pending(m, expr) for m, _, expr in found}
    stale = sorted(set(PRIVATE_ACCESS_PENDING) - used)
    assert not stale, f"PRIVATE_ACCESS_PENDING entries no longer needed (remove them): {stale}"
