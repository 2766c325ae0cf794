"""Bad input to the column core gets a puio error that subclasses ValueError and names the argument."""

import numpy as np
import pytest

import puio
from puio import _core

CV = puio.ConstantVolatility(1.5)


@pytest.mark.parametrize(
    ("kwargs", "arg"),
    [
        (dict(trays=2, feed_tray=2, holdup=1.0, vle=CV), "trays"),
        (dict(trays=5, feed_tray=1, holdup=1.0, vle=CV), "feed_tray"),
        (dict(trays=5, feed_tray=5, holdup=1.0, vle=CV), "feed_tray"),
        (dict(trays=5, feed_tray=3, holdup=0.0, vle=CV), "holdup"),
        (dict(trays=5, feed_tray=3, holdup=-1.0, vle=CV), "holdup"),
        (dict(trays=5, feed_tray=3, holdup=np.nan, vle=CV), "holdup"),
        (dict(trays=5, feed_tray=3, holdup=np.inf, vle=CV), "holdup"),
        (dict(trays=5, feed_tray=3, holdup=[1.0, 2.0], vle=CV), "holdup"),
        (dict(trays=5, feed_tray=3, holdup=1.0, vle="ideal"), "vle"),
        (dict(trays=5.5, feed_tray=3, holdup=1.0, vle=CV), "trays"),
    ],
)
def test_bad_column_arguments(kwargs, arg):
    with pytest.raises(puio.ArgumentError, match=f"`{arg}`") as exc:
        puio.Column(**kwargs)
    assert isinstance(exc.value, ValueError)


@pytest.mark.parametrize("alpha", [1.0, 0.5, -2.0, np.nan, np.inf])
def test_bad_alpha(alpha):
    with pytest.raises(puio.ArgumentError, match="`alpha`"):
        puio.ConstantVolatility(alpha)


def test_bad_state_and_inputs():
    col = puio.Column(5, 3, 1.0, CV)
    good = np.linspace(0.9, 0.1, 5)
    for bad, arg in [(good[:4], "x"), (np.r_[good[:4], np.nan], "x"), (np.r_[good[:4], np.inf], "x")]:
        with pytest.raises(puio.ArgumentError, match=f"`{arg}`"):
            col.rhs(bad, [1, 2], [1, 0.5])
    with pytest.raises(puio.ArgumentError, match="`u`"):
        col.rhs(good, [1, 2, 3], [1, 0.5])
    with pytest.raises(puio.ArgumentError, match="`d`"):
        col.rhs(good, [1, 2], [np.nan, 0.5])
    for dt in (0.0, -0.1, np.nan):
        with pytest.raises(puio.ArgumentError, match="`dt`"):
            col.integrate(good, t_end=1.0, dt=dt, u=[1, 2], d=[1, 0.5])
    with pytest.raises(puio.ArgumentError, match="`x0`"):
        col.integrate(np.r_[good[:4], 1.5], t_end=1.0, dt=0.1, u=[1, 2], d=[1, 0.5])
    with pytest.raises(puio.DimensionError, match="`u`"):
        col.integrate(good, t_end=1.0, dt=0.1, u=np.ones((3, 2)), d=[1, 0.5])
    with pytest.raises(puio.ArgumentError, match="`record_every`"):
        col.integrate(good, t_end=1.0, dt=0.1, u=[1, 2], d=[1, 0.5], record_every=0)


def test_compiled_core_validates_on_its_own():
    """The core refuses bad data even when the Python checks are bypassed."""
    vle = _core.Vle.constant_volatility(1.5)
    with pytest.raises(puio.ArgumentError, match="trays"):
        _core.Column(2, 0, np.ones(1), vle)
    with pytest.raises(puio.ArgumentError, match="feed_tray"):
        _core.Column(5, 4, np.ones(1), vle)
    with pytest.raises(puio.ArgumentError, match="alpha"):
        _core.Vle.constant_volatility(0.9)
    col = _core.Column(5, 2, np.ones(1), vle)
    with pytest.raises(puio.ArgumentError, match="x"):
        col.rhs(np.ones(3), np.ones(2), np.ones(2))
    x0, u, c = np.full(5, 0.5), np.ones((1, 2)), np.zeros((0, 5))
    with pytest.raises(puio.ArgumentError, match="dt"):
        _core.simulate(col, c, None, x0, u, u, None, -1.0, 10, 1, False)
    with pytest.raises(puio.ArgumentError, match="record_every"):
        _core.simulate(col, c, None, x0, u, u, None, 0.1, 10, 0, False)
    with pytest.raises(puio.ArgumentError, match="x0"):
        _core.simulate(col, c, None, np.r_[x0[:4], 1.5], u, u, None, 0.1, 10, 1, False)
    with pytest.raises(puio.ArgumentError, match="plant"):
        _core.simulate("not a plant", c, None, x0, u, u, None, 0.1, 10, 1, False)


def test_no_rust_panic_reaches_python():
    with pytest.raises(puio.InternalError) as exc:
        _core.Column._panic_for_test()
    assert isinstance(exc.value, RuntimeError)
    assert "deliberate panic" in str(exc.value)
    # A PanicException derives from BaseException, not Exception: it must not be what we got.
    assert isinstance(exc.value, Exception)


def test_error_hierarchy_subclasses_builtins():
    assert issubclass(puio.ArgumentError, ValueError)
    assert issubclass(puio.DimensionError, puio.ArgumentError)
    assert issubclass(puio.ConvergenceError, ArithmeticError)
    assert issubclass(puio.SimulationError, RuntimeError)
    for cls in (puio.ArgumentError, puio.ModelError, puio.DesignError, puio.SimulationError, puio.InternalError):
        assert issubclass(cls, puio.PuioError)
