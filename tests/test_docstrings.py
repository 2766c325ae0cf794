"""The public docstrings: their examples run, and they document every parameter.

The Examples blocks of every module of the package are run by pytest itself (``--doctest-modules``
over ``python/puio`` in pyproject.toml); the tests here make sure that stays so, that the modules
which had examples keep them, and that each public function, class and method documents each of
its parameters in a numpydoc ``Parameters`` section (the model is python-control's
``test_docstrings``: the signature read with :mod:`inspect`, ``self``/``cls`` skipped, ``*args`` and
``**kwargs`` documented as such, grouped names like ``t_end, dt : float`` allowed).
"""

from __future__ import annotations

import dataclasses
import doctest
import importlib
import inspect
import re
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import pytest

import puio

API_PAGES = Path(__file__).resolve().parent.parent / "docs" / "api"

# The modules that have had examples; each must keep at least one.
MODULES_WITH_EXAMPLES = [
    "puio.column.vle",
    "puio.column.model",
    "puio.systems.descriptor",
    "puio.systems.polytopic",
    "puio.observers.pi",
    "puio.observers.pi_design",
    "puio.observers.gain_matrices",
    "puio.observers.nonlinear_design",
    "puio.observers.design",
    "puio.studies.examples",
    "puio.column.reduced",
    "puio.simulation.loop",
    "puio.simulation.recorded",
    "puio.column.profile",
    "puio.io",
    "puio.simulation.batch",
]


@pytest.mark.parametrize("name", MODULES_WITH_EXAMPLES)
def test_module_keeps_its_examples(name):
    mod = importlib.import_module(name)
    examples = sum(len(t.examples) for t in doctest.DocTestFinder().find(mod))
    assert examples > 0, f"{name} has no docstring examples (>>> lines) left; it had some"


def test_docstring_examples_are_collected(pytestconfig):
    # The examples themselves run as pytest items (python/puio/*.py::...); losing the option or the
    # path in pyproject.toml would silently stop running them.
    assert pytestconfig.getoption("doctestmodules"), "pytest must run with --doctest-modules (pyproject addopts)"
    assert "python/puio" in pytestconfig.getini("testpaths"), "python/puio must be in pytest's testpaths"
    flags = pytestconfig.getini("doctest_optionflags")
    assert {"ELLIPSIS", "NORMALIZE_WHITESPACE"} <= set(flags), flags


def test_api_reference_covers_every_public_name():
    # mkdocs renders docs/api/*.md; a `::: puio.name` line pulls in the docstrings of `name`.
    text = "\n".join(p.read_text(encoding="utf-8") for p in sorted(API_PAGES.glob("*.md")))
    rendered = {ident.rsplit(".", 1)[-1] for ident in re.findall(r"^::: (puio(?:\.\w+)*)\s*$", text, flags=re.M)}
    missing = sorted(set(puio.__all__) - rendered - {"__version__"})
    assert not missing, f"names of puio.__all__ without a `::: puio.<name>` entry in docs/api/: {missing}"
    assert "puio.__version__" in text


# --- every parameter documented ------------------------------------------------------------------

_RULE = re.compile(r"-{3,}")
_PARAMETER_SECTIONS = ("Parameters", "Other Parameters")


def documented_names(doc: str | None, sections: tuple[str, ...] = _PARAMETER_SECTIONS) -> set[str]:
    """The names listed in the given numpydoc sections of ``doc`` (``a, b : float`` gives a and b)."""
    lines = inspect.cleandoc(doc or "").splitlines()
    names: set[str] = set()
    inside = False
    for k, line in enumerate(lines):
        if _RULE.fullmatch(line.strip()):
            continue
        if k + 1 < len(lines) and _RULE.fullmatch(lines[k + 1].strip()) and line.strip():
            inside = line.strip() in sections  # a section header
            continue
        if inside and line.strip() and not line[0].isspace():
            head = re.split(r"\s+:(?:\s|$)", line, maxsplit=1)[0]
            names.update(n.strip().replace("\\", "") for n in head.split(","))
    return names


def _key(p: inspect.Parameter) -> str:
    if p.kind is inspect.Parameter.VAR_POSITIONAL:
        return "*" + p.name
    if p.kind is inspect.Parameter.VAR_KEYWORD:
        return "**" + p.name
    return p.name


def undocumented_parameters(func: Callable[..., Any], doc: str | None = None, extra: Iterable[str] = ()) -> list[str]:
    """Parameters of ``func`` that its docstring (or ``doc``) does not list under ``Parameters``.

    ``extra`` are names documented elsewhere (a dataclass's fields under ``Attributes``).
    """
    documented = documented_names(inspect.getdoc(func) if doc is None else doc) | set(extra)
    return [
        _key(p)
        for p in inspect.signature(func).parameters.values()
        if p.name not in ("self", "cls") and _key(p) not in documented
    ]


def _constructor_is_ours(cls: type) -> bool:
    for base in cls.__mro__:
        if "__init__" in vars(base) or "__new__" in vars(base):
            return base.__module__.startswith("puio")
    return False


def _class_items(cls: type) -> Iterator[tuple[str, Callable[..., Any], str | None, set[str]]]:
    """The constructor (documented in the class docstring, numpydoc style) and the public methods."""
    if _constructor_is_ours(cls):
        doc = (inspect.getdoc(cls) or "") + "\n\n" + (inspect.getdoc(vars(cls).get("__init__")) or "")
        # A dataclass's constructor takes its fields, which may be documented as Attributes.
        fields = documented_names(inspect.getdoc(cls), ("Attributes",)) if dataclasses.is_dataclass(cls) else set()
        yield f"{cls.__module__}.{cls.__qualname__}", cls, doc, fields
    for name, attr in vars(cls).items():
        if name.startswith("_") or isinstance(attr, property):
            continue
        if isinstance(attr, staticmethod | classmethod) or inspect.isfunction(attr):
            yield f"{cls.__module__}.{cls.__qualname__}.{name}", getattr(cls, name), None, set()


def public_callables() -> Iterator[tuple[str, Callable[..., Any], str | None, set[str]]]:
    """``(name, callable, docstring or None for its own, names documented elsewhere)`` of the public API."""
    seen: set[int] = set()
    for name in puio.__all__:
        obj = getattr(puio, name)
        if inspect.ismodule(obj):  # puio.examples, puio.reference, puio.errors: their own public names
            members = [getattr(obj, n) for n in getattr(obj, "__all__", [])]
        else:
            members = [obj]
        for m in members:
            if id(m) in seen or not (inspect.isclass(m) or inspect.isfunction(m)):
                continue
            seen.add(id(m))
            if inspect.isclass(m):
                for base in reversed([b for b in m.__mro__ if b.__module__.startswith("puio")]):
                    if id(base) not in seen or base is m:
                        seen.add(id(base))
                        yield from _class_items(base)
            else:
                yield f"{m.__module__}.{m.__qualname__}", m, None, set()


def test_public_api_is_found():
    names = {name for name, *_ in public_callables()}
    expected_names = ["puio.simulation.loop.simulate", "puio.column.model.Column", "puio.column.model.Column.integrate"]
    expected_names += [
        "puio.observers.pi.PIObserver.error_matrix",
        "puio.column.vle._VleBase.equilibrium",
        "puio.testing.reference.rk4",
    ]
    for expected in expected_names:
        assert expected in names, f"{expected} missing from the checked callables"


def test_every_parameter_is_documented():
    missing = {
        name: undocumented
        for name, func, doc, extra in public_callables()
        if (undocumented := undocumented_parameters(func, doc, extra))
    }
    report = "\n".join(f"  {name}: {', '.join(params)}" for name, params in sorted(missing.items()))
    assert not missing, f"parameters not documented in a numpydoc Parameters section:\n{report}"


# --- the checker itself --------------------------------------------------------------------------


def _documented(t_end: float, dt: float, *args: Any, method: str = "x", **kwargs: Any) -> None:
    """A function that documents everything.

    Parameters
    ----------
    t_end, dt : float
        Grouped names.
    \\*args
        Escaped, as numpydoc writes it.
    method : {"x", "y"}
        With choices.
    **kwargs
        Plain.

    Returns
    -------
    nothing : None
        Not a parameter.
    """


def _undocumented(a: int, b: int, *args: Any, c: int = 0, **kwargs: Any) -> None:
    """Documents ``a`` only; mentions b, c and kwargs in the text.

    Parameters
    ----------
    a : int
        The only one; ``b : int`` in a description does not count.
    args
        Not ``*args``.

    Examples
    --------
    c : int
    """


def test_checker_accepts_a_documented_function():
    assert undocumented_parameters(_documented) == []


def test_checker_reports_undocumented_parameters():
    assert undocumented_parameters(_undocumented) == ["b", "*args", "c", "**kwargs"]


def test_checker_reads_the_names_of_a_section():
    assert documented_names(_documented.__doc__) == {"t_end", "dt", "*args", "method", "**kwargs"}
    assert documented_names(_documented.__doc__, ("Returns",)) == {"nothing"}
    assert documented_names(None) == set()
