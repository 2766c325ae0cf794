"""``import puio`` stays light: the heavy optional machinery is imported where it is used."""

import subprocess
import sys

import pytest

# cvxpy takes over a second to import (it is needed only when the LMIs are built); matplotlib only
# for figures, pandas/xarray only for the conversions, tqdm only for progress bars.
LAZY = ["cvxpy", "matplotlib", "pandas", "xarray", "tqdm", "control", "dask"]


def _modules_after(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", code + "\nimport sys; print('\\n'.join(sys.modules))"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return {m.split(".")[0] for m in out.split()}


@pytest.mark.parametrize("statement", ["import puio", "import puio.cli; puio.cli._parser()"])
def test_import_does_not_load_heavy_dependencies(statement):
    loaded = _modules_after(statement)
    assert "puio" in loaded
    heavy = sorted(m for m in LAZY if m in loaded)
    assert not heavy, f"`{statement}` imported {heavy}; import them inside the functions that need them"


def test_design_imports_cvxpy_when_it_runs():
    loaded = _modules_after("import puio; puio.design_observer(puio.examples.paper(), decay=0.2, radius=30.0)")
    assert "cvxpy" in loaded
