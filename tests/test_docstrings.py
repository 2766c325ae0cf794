"""The public docstrings' examples run, and the modules that had examples keep them.

The Examples blocks of every module of the package are run by pytest itself (``--doctest-modules``
over ``python/puio`` in pyproject.toml); the tests here make sure that stays so.
"""

from __future__ import annotations

import doctest
import importlib

import pytest

# The modules that have had examples; each must keep at least one.
MODULES_WITH_EXAMPLES = [
    "puio.vle",
    "puio.column",
    "puio.descriptor",
    "puio.polytopic",
    "puio.observer",
    "puio.examples",
    "puio.reduction",
    "puio.simulate",
    "puio.io",
    "puio.batch",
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
