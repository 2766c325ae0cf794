"""Runs the Examples blocks of the public docstrings (numpydoc style), so they stay true."""

import doctest
import importlib

import pytest

MODULES = [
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


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0, f"{name} has no examples"
    assert res.failed == 0
