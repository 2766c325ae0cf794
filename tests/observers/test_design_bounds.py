"""Bounded designs: a nonlinear design estimated beyond the stated limit is refused before any
work with the ways out, and a design waits for its worker interruptibly (Ctrl-C reaches the caller
while the solver runs)."""

import _thread
import threading

import numpy as np
import pytest

import puio
from puio._util.interrupt import interruptible
from puio.errors import DesignError
from puio.observers import design as front
from puio.observers.design_cost import MAX_DESIGN_SECONDS, estimated_seconds
from puio.observers.nonlinear_design import design_nonlinear_riccati

REGION = dict(u=[(2.6, 2.8), (3.1, 3.3)], d=[(0.95, 1.1), (0.45, 0.55)])


@pytest.fixture
def no_design(monkeypatch):
    def boom(model, *, region=None, measured=None, output=None, n_samples=None, schedule=None):
        raise AssertionError("the design started")

    for key in list(front._NONLINEAR_DESIGNS):
        monkeypatch.setitem(front._NONLINEAR_DESIGNS, key, boom)


def test_a_1000_tray_design_with_every_tray_a_state_is_refused_before_starting(no_design):
    col = puio.Column(1000, 500, 0.5, puio.ConstantVolatility(1.5))
    with pytest.raises(DesignError, match="refused before starting") as info:
        puio.design_observer(col, region=puio.Region(**REGION), measured=[100, 300, 700, 900])
    msg = str(info.value)
    assert "compartment" in msg and "grid" in msg and "1002 states" in msg


def test_the_same_column_as_a_compartment_model_is_within_the_limit(no_design):
    col = puio.Column(1000, 500, 0.5, puio.ConstantVolatility(1.5))
    red = col.reduce([1, 100, 300, 500, 700, 900, 1000], measured=[100, 300, 700, 900])
    with pytest.raises(AssertionError, match="the design started"):  # passed the cost check
        puio.design_observer(red, region=puio.Region(**REGION))


def test_the_estimate_grows_with_the_cube_of_the_size_for_riccati():
    a = estimated_seconds(200, 10, 2, 4, 4, 0, False)
    b = estimated_seconds(400, 10, 2, 4, 4, 0, False)
    steady = 2**4 * 2e-6 * 10**2
    np.testing.assert_allclose((b - steady) / (a - steady), 8.0)
    assert estimated_seconds(7, 5, 3, 9, 9, 2000, False) < 1e-3 * MAX_DESIGN_SECONDS


def test_a_design_through_the_worker_gives_what_the_design_gives():
    col = puio.Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], puio.ethanol_water())
    region = puio.Region(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)])
    a = puio.design_observer(col.reduce(), region=region, n_samples=0)
    b = design_nonlinear_riccati(col.reduce(), region=region, n_samples=0)
    np.testing.assert_array_equal(a.K, b.K)
    np.testing.assert_array_equal(a.Phi, b.Phi)


def test_an_error_in_the_worker_reaches_the_caller():
    with pytest.raises(DesignError, match="inside"):
        interruptible(lambda: (_ for _ in ()).throw(DesignError("inside")))


def test_ctrl_c_reaches_the_caller_while_the_worker_is_still_busy():
    release, finished = threading.Event(), threading.Event()

    def busy():
        release.wait(60)  # stands for a solver that does not return for a minute
        finished.set()

    timer = threading.Timer(0.2, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            interruptible(busy)
        assert not finished.is_set()  # the caller got Ctrl-C before the work was done
    finally:
        release.set()
        timer.cancel()
