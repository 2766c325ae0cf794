"""The unclear errors of the third reliability review made clear: pandas objects accepted where
arrays are, regions that no column can have refused by name, a reduced column with nothing to
measure, and the command line's ``--out ""``, ``--sensors`` beyond the trays and its dt advice."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import puio
from puio import cli
from puio.errors import ArgumentError

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
BOX = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)])


@pytest.fixture(scope="module")
def run():
    col = puio.Column(5, 3, HOLDUPS, puio.ethanol_water())
    obs = puio.design_observer(col.reduce(), region=puio.Region(**BOX), n_samples=0)
    res = puio.simulate(col, obs, t_end=1.0, dt=0.01, u=[1.17, 1.69], d=[1.05, 0.5], measurement="held")
    return obs, res


def test_pandas_series_and_dataframes_are_taken_by_their_values(run):
    obs, res = run
    a = puio.estimate(obs, res.t, res.u, res.y)
    b = puio.estimate(obs, pd.Series(res.t), pd.DataFrame(res.u, columns=["L", "V"]), pd.DataFrame(res.y))
    np.testing.assert_array_equal(a.dhat, b.dhat)


def test_float32_times_are_handled(run):
    obs, res = run
    a = puio.estimate(obs, res.t.astype(np.float32), res.u, res.y)
    assert np.all(np.isfinite(a.dhat)) and a.t.dtype == np.float64


def test_a_dataframe_of_strings_is_refused_by_name(run):
    obs, res = run
    with pytest.raises(ArgumentError, match="`y`"):
        puio.estimate(obs, res.t, res.u, pd.DataFrame([["a", "b"]] * res.t.size))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(u=[(-1.0, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)]), "range of L must be flows > 0"),
        (dict(u=[(1.1, 1.25), (0.0, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)]), "range of V"),
        (dict(u=[(1.1, 1.25), (1.62, 1.76)], d=[(0.0, 1.1), (0.5, 0.5)]), "range of F"),
        (dict(u=[(1.1, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 1.2)]), "zF must lie within"),
        (dict(u=[(1.1, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)], x=[(-5, 5)] * 5), "mole fractions"),
    ],
)
def test_regions_no_column_can_have_are_refused_by_name(kw, match):
    with pytest.raises(ArgumentError, match=match):
        puio.Region(**kw)


def test_a_reduced_column_with_nothing_to_measure_says_so():
    col = puio.Column(3, 2, 0.5, puio.ConstantVolatility(1.5))
    region = puio.Region(u=[(2.6, 2.8), (3.1, 3.3)], d=[(0.95, 1.1), (0.45, 0.55)])
    with pytest.raises(ArgumentError, match="no measured tray"):
        puio.design_observer(col.reduce([1, 2, 3]), region=region, n_samples=0)


def test_an_empty_out_is_refused(capsys):
    assert cli.main(["reproduce", "--out", ""]) == 2
    assert "--out" in capsys.readouterr().err


def test_more_sensors_than_trays_is_refused(tmp_path, capsys):
    assert cli.main(["scale", "--trays", "5", "--sensors", "6", "--out", str(tmp_path / "o")]) == 2
    assert "--sensors" in capsys.readouterr().err


def test_the_cli_dt_advice_names_its_own_option(monkeypatch, tmp_path, capsys):
    from puio.errors import SimulationError
    from puio.simulation.step_size import check_step

    def too_large(*a, **k):
        check_step(10.0, np.array([-5.0]), "plant")

    import puio.studies.reproduce

    monkeypatch.setattr(puio.studies.reproduce, "reproduce", too_large)
    with pytest.raises(SimulationError, match="check_step=False"):
        too_large()
    assert cli.main(["reproduce", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "check_step" not in err and "--dt" in err
