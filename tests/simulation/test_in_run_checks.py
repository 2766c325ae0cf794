"""No silent blow-ups, no crash.

Physical bounds are checked during the run (not only at t = 0): a column's flows before each step,
its mole fractions after it, a linear plant's growth, the observer's state; requests whose dense
arrays would not fit in memory are refused before allocating; the time grid of recorded data and
the regularity test are scale-aware. Cases that could crash the interpreter run in a subprocess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import puio

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

CV = puio.ConstantVolatility(1.5)
U0, D0 = [2.0, 2.5], [1.0, 0.5]


@pytest.fixture(scope="module")
def col():
    return puio.Column(5, 3, 0.5, CV)


@pytest.fixture(scope="module")
def x0(col):
    return col.steady_state(U0, D0)


def _log(outcome: str) -> None:
    """With ``PUIO_ROBUSTNESS_LOG=path``, appends the outcome of a property case (for the counts of the
    issue's closing note), as ``tests/test_properties.py`` does."""
    log = os.environ.get("PUIO_ROBUSTNESS_LOG")
    if log:
        with open(log, "a") as fh:
            fh.write(f"{os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}\t{outcome}\n")


def _run_error(fn) -> str:
    with pytest.raises(puio.SimulationError) as info:
        fn()
    return str(info.value)


# --- the column: inputs that become infeasible, and states that leave [0, 1] ---------------------


def test_flows_growing_past_the_rk4_limit_stop_the_run_with_tray_time_and_cause(col):
    # the example: feasible flows (D = B = 0.5 throughout) that grow until dt = 0.1 is
    # unstable for RK4; it used to return states of 1.5e39
    msg = _run_error(lambda: puio.simulate(col, t_end=20, dt=0.1, u=lambda t: [2 + 0.9 * t, 2.5 + 0.9 * t], d=[1, 0.5]))
    assert "the column left its physical range: tray" in msg and "outside [0, 1]" in msg
    assert "at t = " in msg and "(step " in msg and "dt = 0.1 is too large for RK4" in msg
    # the step before it is still fine: the run up to there agrees with the check at the start
    step = int(msg.split("(step ")[1].split(")")[0])
    ok = puio.simulate(col, t_end=0.1 * (step - 2), dt=0.1, u=lambda t: [2 + 0.9 * t, 2.5 + 0.9 * t], d=[1, 0.5])
    assert np.all((ok.x >= -1e-3) & (ok.x <= 1 + 1e-3))


@pytest.mark.parametrize(
    ("u", "d", "needle", "t_bad"),
    [
        (U0, lambda t: [1 - 0.2 * t, 0.5], "B = L + F - V must be > 0", 2.5),  # F falls until B < 0 ...
        (U0, lambda t: [1.0, 0.5 + 0.1 * t], "zF must be in [0, 1]", 5.01),  # zF -> 1.5
        (lambda t: [2 + 0.1 * t, 2.5], D0, "D = V - L must be > 0", 5.0),  # L grows past V
        (U0, lambda t: [1.0 - 0.2 * t, 0.5] if t > 9 else [1.0, 0.5], "F must be > 0", 9.01),  # a jump to F < 0
    ],
)
def test_inputs_that_become_infeasible_after_the_start_stop_the_run(col, u, d, needle, t_bad):
    msg = _run_error(lambda: puio.simulate(col, t_end=20, dt=0.01, u=u, d=d))
    assert "infeasible column inputs" in msg and needle in msg, msg
    t = float(msg.split("at t = ")[1].split(" ")[0])
    assert t == pytest.approx(t_bad, abs=0.011)


def test_a_feed_that_jumps_negative_is_named(col):
    msg = _run_error(lambda: puio.simulate(col, t_end=2, dt=0.01, u=U0, d=lambda t: [1.0 if t < 1 else -1.0, 0.5]))
    assert "F must be > 0" in msg and "at t = 1 " in msg


def test_integrate_refuses_infeasible_starts_large_steps_and_infeasible_inputs_later(col, x0):
    with pytest.raises(puio.ModelError, match="V > L"):
        col.integrate(x0, t_end=20, dt=0.01, u=[2.6, 2.5], d=D0)  # V < L from the start
    with pytest.raises(puio.SimulationError, match="`dt` = 5.0 is too large"):
        col.integrate(x0, t_end=50, dt=5.0, u=U0, d=D0)  # used to give 1e91
    msg = _run_error(lambda: col.integrate(x0, t_end=50, dt=5.0, u=U0, d=D0, check_step=False))
    assert "left its physical range" in msg and "(step " in msg
    msg = _run_error(lambda: col.integrate(x0, t_end=20, dt=0.01, u=U0, d=lambda t: [1.0, 0.5 + 0.1 * t]))
    assert "zF must be in [0, 1]" in msg
    with pytest.raises(puio.ArgumentError, match="`x0`"):
        col.integrate(np.r_[x0[:4], 1.2], t_end=1, dt=0.01, u=U0, d=D0)
    # a feasible run is untouched: the same numbers as before the checks (steady state held)
    res = col.integrate(x0, t_end=5, dt=0.01, u=U0, d=D0, record_every=100)
    np.testing.assert_allclose(res.x[-1], x0, atol=1e-10)


def test_reduced_column_gets_the_same_checks(col, x0):
    red = col.reduce()
    with pytest.raises(puio.ModelError):
        red.integrate(x0, t_end=1, dt=0.01, u=[2.6, 2.5], d=D0)
    msg = _run_error(lambda: red.integrate(x0, t_end=20, dt=0.01, u=U0, d=lambda t: [1.0 - 0.2 * t, 0.5]))
    assert "infeasible column inputs" in msg
    msg = _run_error(lambda: puio.simulate(red, t_end=20, dt=0.01, u=lambda t: [2 + 0.1 * t, 2.5], d=D0))
    assert "D = V - L" in msg
    with pytest.raises(puio.SimulationError, match="too large"):
        red.integrate(x0, t_end=20, dt=2.0, u=U0, d=D0)
    # forced: an RK4 stage leaves the range and the algebraic solve fails there, or the state leaves it
    with pytest.raises((puio.SimulationError, puio.ConvergenceError), match=r"at t = [\d.]+ \(step \d+\)"):
        red.integrate(x0, t_end=40, dt=2.0, u=U0, d=D0, check_step=False)


def test_a_stable_run_started_on_the_boundary_is_not_stopped():
    # RK4 overshoots x = 0 by about 3e-5 here (dt at 90 % of its limit): inside the tolerance
    col = puio.Column(5, 3, 0.3, puio.ethanol_water())
    u, d = [1.5, 2.0], [1.0, 0.5]
    res = col.integrate(np.zeros(5), t_end=60.0, dt=0.02, u=u, d=d, record_every=3000)
    np.testing.assert_allclose(res.x[-1], col.steady_state(u, d), atol=1e-6)


# --- linear plants: growth past the bound ---------------------------------------------------------


def test_linear_plant_growing_past_its_bound_stops_the_run():
    # x' = 0.5 x + u, unstable: e^(0.5 t) passes 1e6 at t = 27.6 (x0 = 1, u = 0)
    sys_ = puio.DescriptorSystem([[1.0]], [[0.5]], [[1.0]], [[0.0]], [[1.0]])
    msg = _run_error(lambda: puio.simulate(sys_, t_end=60, dt=0.01, u=[0.0], d=[0.0], x0=[1.0]))
    assert "state x[0] = " in msg and "grew past 1e6 times the run's scale" in msg and "unstable plant" in msg
    t = float(msg.split("at t = ")[1].split(" ")[0])
    assert t == pytest.approx(2 * np.log(1e6), abs=0.02)  # analytic: the bound is 1e6 * max(1, |x0|, |u|)
    # the scale follows the start: x0 = 1e3 moves the bound to 1e9, reached 2 ln(1e6) later as well
    msg = _run_error(lambda: puio.simulate(sys_, t_end=60, dt=0.01, u=[0.0], d=[0.0], x0=[1e3]))
    assert float(msg.split("at t = ")[1].split(" ")[0]) == pytest.approx(2 * np.log(1e6), abs=0.02)
    # a short run of the same unstable plant is fine
    res = puio.simulate(sys_, t_end=10, dt=0.01, u=[0.0], d=[0.0], x0=[1.0])
    assert res.x[-1, 0] == pytest.approx(np.exp(5.0), rel=1e-8)


def test_descriptor_plant_with_too_large_a_step_stops_before_overflow():
    sys_ = puio.examples.paper()
    msg = _run_error(lambda: puio.simulate(sys_, t_end=2000, dt=2.0, u=[0.05, 0.0], d=[0, 0], check_step=False))
    assert "grew past 1e6" in msg


def test_the_paper_run_is_untouched():
    sys_ = puio.examples.paper()
    obs = puio.design_observer(sys_, decay=0.3, radius=30.0)
    res = puio.simulate(sys_, obs, t_end=20.0, dt=0.01, u=[0.05, 0.0], d=[0.02, 0.0], x0=[0.01, 0, 0.01, 0, 0.01])
    assert np.abs(res.error[-1]).max() < 1e-3


# --- the nonlinear observer ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def nonlinear():
    col = puio.Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], puio.ethanol_water())
    region = puio.Region(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])
    return col, puio.design_observer(col.reduce(), region=region)


def test_nonlinear_observer_that_diverges_is_stopped(nonlinear):
    col, nl = nonlinear
    msg = _run_error(
        lambda: puio.simulate(col.reduce(), nl, t_end=50.0, dt=1.0, u=[1.17, 1.69], d=[1.0, 0.5], check_step=False)
    )
    assert "the nonlinear observer diverged" in msg and "(step " in msg
    t = np.arange(0, 200.0, 1.0)
    msg = _run_error(lambda: puio.estimate(nl, t, [1.17, 1.69], np.full((t.size, 2), 0.5), check_step=False))
    assert "the nonlinear observer diverged" in msg


MEASURED = st.floats(0.0, 1.0)


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    L=st.floats(1.0, 1.35),
    V=st.floats(1.55, 1.85),
    F=st.floats(0.7, 1.3),
    zF=st.floats(0.3, 0.7),
    y=st.lists(MEASURED, min_size=2, max_size=2),
    dt=st.sampled_from([0.005, 0.01, 0.05, 0.2, 1.0]),
    check=st.booleans(),
)
def test_nonlinear_observer_never_returns_nan(nonlinear, L, V, F, zF, y, dt, check):
    """Plant + nonlinear observer (inputs inside and outside the design region), and the observer on
    constant data: either finite estimates inside their bounds or a puio error."""
    col, nl = nonlinear
    outcomes = []
    for run in (
        lambda: puio.simulate(col, nl, t_end=20 * dt, dt=dt, u=[L, V], d=[F, zF], check_step=check),
        lambda: puio.estimate(nl, np.arange(21) * dt, [L, V], np.tile(y, (21, 1)), check_step=check),
    ):
        try:
            res = run()
        except puio.PuioError as exc:
            outcomes.append(type(exc).__name__)
            assert str(exc)
            _log(type(exc).__name__)
            continue
        _log("valid")
        assert np.all(np.isfinite(res.xhat)) and np.all(np.isfinite(res.dhat))
        assert np.all((res.xhat >= 0) & (res.xhat <= 1))
        lo, hi = nl.d_bounds[:, 0], nl.d_bounds[:, 1]
        w = np.maximum(hi - lo, 1.0)
        assert np.all((res.dhat >= lo - w) & (res.dhat <= hi + w))
        outcomes.append("valid")
    assert len(outcomes) == 2


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    bad=st.one_of(st.floats(-10, -1e-9), st.floats(1 + 1e-9, 10), st.just(np.nan), st.just(np.inf)),
    where=st.integers(0, 4),
    which=st.sampled_from(["x0", "xhat0"]),
)
def test_nonlinear_observer_refuses_a_state_out_of_range(nonlinear, bad, where, which):
    col, nl = nonlinear
    x = col.steady_state([1.17, 1.69], [1.0, 0.5])
    x[where] = bad
    kw = {which: x}
    if which == "xhat0":
        kw["dhat0"] = [1.0, 0.5]
    with pytest.raises(puio.PuioError) as info:
        puio.simulate(col, nl, t_end=0.1, dt=0.01, u=[1.17, 1.69], d=[1.0, 0.5], **kw)
    assert which in str(info.value)
    _log(type(info.value).__name__)


# --- the time grid of recorded data ------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_obs():
    return puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)


@pytest.mark.parametrize("offset", [0.0, 1e5, 1e10, 1e14])
def test_estimate_refuses_zero_length_steps_at_any_offset(paper_obs, offset):
    t = offset + np.array([0, 0.01, 0.01, 0.02, 0.03])
    with pytest.raises(puio.ArgumentError, match="`t`"):
        puio.estimate(paper_obs, t, u=[0, 0], y=np.zeros((5, 2)))


def test_estimate_spacing_is_relative_to_the_step(paper_obs):
    y = np.zeros((5, 2))
    ok = puio.estimate(paper_obs, 1e5 + np.arange(5) * 0.01, u=[0, 0], y=y)
    assert ok.t.size == 5
    uneven = puio.estimate(paper_obs, np.array([0, 0.01, 0.02, 0.03, 0.0400001]), u=[0, 0], y=y)
    assert uneven.t[-1] == 0.0400001  # any spacing: the observer integrates over the actual intervals
    with pytest.raises(puio.ArgumentError, match="subtract the start time"):
        puio.estimate(paper_obs, 1e14 + np.arange(5) * 0.01, u=[0, 0], y=y)
    with pytest.raises(puio.ArgumentError, match="increasing"):
        puio.estimate(paper_obs, np.array([0, 0.01, 0.02, 0.01, 0.0]), u=[0, 0], y=y)


# --- regularity, scale-aware -------------------------------------------------------------------


Z = np.zeros((2, 1))


@pytest.mark.parametrize(
    ("E", "A"),
    [
        (np.diag([1.0, 1e16]), -np.eye(2)),
        (np.eye(2), np.diag([-1.0, -1e16])),
        (np.diag([1.0, 0.0]), np.array([[-1.0, 1e16], [1.0, -1.0]])),
        (np.diag([1.0, 0.0]), np.diag([-1e16, -1.0])),
        (np.diag([1e-16, 1e16]), np.array([[0.0, 1e16], [0.0, 0.0]])),
    ],
)
def test_badly_scaled_regular_pencils_are_regular(E, A):
    sys_ = puio.DescriptorSystem(E, A, Z, Z, np.eye(2))
    # independent check: det(sE - A) at s = 2 is far from zero relative to the entries' products
    assert abs(np.linalg.det(2 * E - A)) > 0
    chk = sys_.check_regular()
    assert chk.passed, str(chk)


@pytest.mark.parametrize(
    ("E", "A"),
    [
        (np.zeros((2, 2)), np.diag([1.0, 0.0])),
        (np.diag([1e16, 0.0]), np.diag([1.0, 0.0])),  # a common zero row and column
        (np.diag([1.0, 0.0]), np.array([[0.0, 1.0], [0.0, 0.0]])),
        (np.array([[1.0, 1e16], [1e-16, 1.0]]), np.array([[1e-16, 1.0], [1e-32, 1e-16]])),  # A = 1e-16 E
    ],
)
def test_singular_pencils_stay_singular(E, A):
    sys_ = puio.DescriptorSystem(E, A, Z, Z, np.eye(2))
    chk = sys_.check_regular()
    assert not chk.passed and "det(sE - A) = 0 for every s" in str(chk)


# --- memory: refused before allocating, never an abort (subprocess) ------------------------------------

MEMORY = textwrap.dedent(
    """
    import json, sys, time, numpy as np, puio
    took = {}
    big = puio.Column(100000, 50000, 0.5, puio.ConstantVolatility(1.5))
    x = np.full(100000, 0.5)
    sys_ = puio.examples.paper()
    calls = {
        "jacobian": lambda: big.jacobian(x, [2.0, 2.5], [1.0, 0.5]),
        "balance_jacobians": lambda: big.balance_jacobians(x, [2.0, 2.5], [1.0, 0.5]),
        "steady_state": lambda: big.steady_state([2.0, 2.5], [1.0, 0.5]),
        "record": lambda: puio.simulate(sys_, t_end=1e8, dt=1e-3, u=[0, 0], d=[0, 0], check_step=False),
        "noise": lambda: puio.simulate(sys_, t_end=1e8, dt=1e-3, u=[0, 0], d=[0, 0], noise=0.1,
                                       record_every=10**11, check_step=False),
        "polytope": lambda: puio.Column(2000, 1000, 0.5, puio.ConstantVolatility(1.5)).reduce().polytope(
            L=np.linspace(2.0, 2.1, 10), V=np.linspace(2.5, 2.6, 10), d=(1.0, 0.5)),
        "reduce": lambda: big.reduce(),
        "region_grid": lambda: puio.Region(u=[(1.1, 1.2), (1.6, 1.7)], d=[(1, 1), (.5, .5)], grid=400)
            .operating_points(),
    }
    out = {}
    for name, f in calls.items():
        t0 = time.perf_counter()
        try:
            f()
            out[name] = "ok"
        except puio.PuioError as e:
            out[name] = type(e).__name__ + ": " + str(e)
        took[name] = time.perf_counter() - t0
    print(json.dumps(took), file=sys.stderr)
    print(json.dumps(out))
    """
)


def test_requests_that_do_not_fit_are_refused_without_crashing():
    # a cap of 1 GB on the memory puio assumes available: the same outcome on any machine, and the
    # requests that pass (the 2000-tray ReducedColumn, 32 MB) stay small
    env = dict(os.environ, PUIO_MAX_MEMORY="1e9")
    r = subprocess.run([sys.executable, "-c", MEMORY], capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out.pop("noise").startswith("DimensionError: `noise` for 100000000000 steps would need more than 8 GiB")
    for name, outcome in out.items():
        assert outcome.startswith("ArgumentError"), (name, outcome)
        assert "of memory, more than" in outcome, (name, outcome)
    assert "100000 x 100000" in out["jacobian"] and "use fewer trays" in out["jacobian"]
    assert "record less often" in out["record"]
    assert "of the 954 MiB available" in out["jacobian"]  # the cap of $PUIO_MAX_MEMORY
