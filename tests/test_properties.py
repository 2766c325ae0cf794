"""Property-based robustness tests over the public API (hypothesis), and hostile input in a subprocess.

Each property draws arguments of random shape and value (NaN, inf, negative, huge, wrong types)
and requires either a valid result (finite, in range) or a ``puio.PuioError`` — never another
exception, a crash or a hang. The number of cases per property is in ``CASES``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

import puio  # noqa: E402

CASES = 150
# derandomize: the same cases on every run, so CI is reproducible (run with a seed to explore more)
PROFILE = settings(max_examples=CASES, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
# an overflow warning means a NaN or inf may be on its way: it fails the test
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
nice = st.floats(-3, 3, allow_nan=False)
junk = st.one_of(floats, st.integers(-5, 50), st.text(max_size=3), st.none(), st.lists(nice, max_size=4))


def arrays(max_dims: int = 2, max_side: int = 6, elements=floats):
    return hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=max_dims, max_side=max_side), elements=elements)


def often(good, bad):
    """``good`` three times in four, ``bad`` otherwise."""
    return st.one_of(good, good, good, bad)


def mostly(shape, lo: float, hi: float):
    """Arrays of the right shape, mostly with values in [lo, hi] (sometimes NaN, inf, huge), and now
    and then of any shape: so that valid calls are common and hostile ones too."""
    some_bad = st.one_of(st.floats(lo, hi), st.floats(lo, hi), st.floats(lo, hi), floats)
    return st.one_of(
        hnp.arrays(np.float64, shape, elements=st.floats(lo, hi)),
        hnp.arrays(np.float64, shape, elements=some_bad),
        arrays(2, 6),
    )


def finite(*arrays_) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays_ if a is not None)


def attempt(fn):
    """Runs ``fn``; a PuioError is an accepted outcome (returns None), anything else propagates.

    With ``PUIO_ROBUSTNESS_LOG=path`` set, each outcome is appended to that file (for the counts
    quoted in the issue's closing note).
    """
    log = os.environ.get("PUIO_ROBUSTNESS_LOG")
    try:
        out = fn()
    except puio.PuioError as exc:
        assert str(exc), "a puio error must say what was wrong"
        if log:
            with open(log, "a") as fh:
                fh.write(f"{os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}\t{type(exc).__name__}\n")
        return None
    if log:
        with open(log, "a") as fh:
            fh.write(f"{os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}\tvalid\n")
    return out


@pytest.fixture(scope="module")
def paper():
    sys_ = puio.examples.paper()
    return sys_, puio.design_observer(sys_, decay=0.3, radius=30.0)


@PROFILE
@given(
    trays=often(st.integers(3, 60), st.one_of(st.integers(-2, 2), junk)),
    feed=often(st.integers(2, 30), st.one_of(st.integers(-2, 60), junk)),
    holdup=often(st.floats(0.01, 5), st.one_of(st.floats(-1, 0), junk, arrays(1))),
    alpha=often(st.floats(1.01, 5), st.one_of(st.floats(0, 1), junk)),
)
def test_column_constructor(trays, feed, holdup, alpha):
    col = attempt(lambda: puio.Column(trays, feed, holdup, puio.ConstantVolatility(alpha)))
    if col is not None:
        assert col.trays >= 3 and np.all(col.holdup > 0)


@PROFILE
@given(x=mostly(5, -0.5, 1.5), u=mostly(2, -1, 5), d=mostly(2, -1, 2), raoult=st.booleans())
def test_column_rhs_and_jacobian(x, u, d, raoult):
    col = puio.Column(5, 3, 0.5, puio.ethanol_water() if raoult else puio.ConstantVolatility(2.0))
    out = attempt(lambda: col.rhs(x, u, d))
    if out is not None:
        assert out.shape == (5,) and finite(out)
    jac = attempt(lambda: col.jacobian(x, u, d))
    if jac is not None:
        assert jac.shape == (5, 5) and finite(jac)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(L=st.floats(0.1, 4), V=st.floats(0.1, 4), F=st.floats(0.1, 2), zF=st.floats(-0.2, 1.2))
def test_steady_state_in_range_or_refused(L, V, F, zF):
    col = puio.Column(7, 4, 0.5, puio.ConstantVolatility(1.8))
    x = attempt(lambda: col.steady_state([L, V], [F, zF]))
    if x is not None:
        assert np.all((x >= 0) & (x <= 1)) and np.all(np.diff(x) <= 1e-12)  # monotone profile (Theorem 1)


@PROFILE
@given(x=st.one_of(mostly(7, -0.2, 1.2), junk))
def test_vle_equilibrium(x):
    for vle in (puio.ethanol_water(), puio.ConstantVolatility(1.5)):
        out = attempt(lambda vle=vle: vle.equilibrium(x))
        if out is not None:
            y, k, _ = out
            assert finite(y, k) and np.all((y >= 0) & (y <= 1))


@PROFILE
@given(
    E=mostly((3, 3), -2, 2),
    A=mostly((3, 3), -5, 5),
    B=mostly((3, 1), -2, 2),
    R=mostly((3, 1), -2, 2),
    C=mostly((2, 3), -2, 2),
)
def test_descriptor_system_and_checks(E, A, B, R, C):
    sys_ = attempt(lambda: puio.DescriptorSystem(E, A, B, R, C))
    if sys_ is not None:
        rep = attempt(sys_.analyze)
        assert rep is None or all(isinstance(c.passed, bool) for c in rep)


@PROFILE
@given(
    points=st.one_of(st.just(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])), arrays(2, 5)),
    signals=st.one_of(
        st.just([("u", 0), ("y", 1)]),
        st.lists(st.tuples(st.sampled_from(["u", "y", "z"]), st.integers(-1, 3)), max_size=3),
    ),
    u=mostly(2, -1, 2),
)
def test_scheduler_weights_are_convex(points, signals, u):
    s = attempt(lambda: puio.MultilinearScheduler(points, signals))
    if s is not None:
        w = attempt(lambda: s.weights(u=u, y=u))
        if w is not None:
            assert np.all(w >= -1e-12) and np.allclose(w.sum(axis=-1), 1.0)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    data=st.data(),
    n=st.integers(1, 4),
    decay=st.one_of(st.floats(-1, 2), floats),
    radius=st.one_of(st.none(), st.floats(-1, 100), floats),
)
def test_design_observer_certifies_or_explains(data, n, decay, radius):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    E = np.diag(rng.integers(0, 2, n).astype(float))
    A = rng.normal(size=(n, n)) - 2 * np.eye(n)
    C = np.eye(n)[: data.draw(st.integers(1, n))]
    sys_ = puio.DescriptorSystem(E, A, rng.normal(size=(n, 1)), rng.normal(size=(n, 1)), C)
    obs = attempt(lambda: puio.design_observer(sys_, decay=decay, radius=radius))
    if obs is not None:
        assert obs.decay >= decay and (radius is None or obs.radius <= radius)
        assert np.allclose(obs.U @ E + obs.M @ C, np.eye(n))


@PROFILE
@given(
    t_end=often(st.sampled_from([0.5, 1.0, 2.0]), junk),
    dt=often(st.sampled_from([0.01, 0.05, 0.1, 0.5]), junk),
    u=often(hnp.arrays(np.float64, 2, elements=st.floats(-0.3, 0.3)), st.one_of(mostly(2, -0.3, 0.3), junk)),
    d=often(hnp.arrays(np.float64, 2, elements=st.floats(-0.3, 0.3)), st.one_of(mostly(2, -0.3, 0.3), junk)),
    x0=st.one_of(st.none(), mostly(5, -0.1, 0.1)),
    noise=often(st.one_of(st.none(), st.floats(0, 0.01)), floats),
    record=often(st.integers(1, 5), st.integers(-1, 0)),
)
def test_simulate_paper(paper, t_end, dt, u, d, x0, noise, record):
    sys_, obs = paper
    res = attempt(
        lambda: puio.simulate(sys_, obs, t_end=t_end, dt=dt, u=u, d=d, x0=x0, noise=noise, seed=1, record_every=record)
    )
    if res is not None:
        assert finite(res.x, res.xhat, res.dhat, res.y, res.weights)


@PROFILE
@given(
    t=st.one_of(st.just(np.arange(8) * 0.01), arrays(1, 8)),
    u=st.one_of(mostly(2, -0.3, 0.3), junk),
    y=st.one_of(mostly((8, 2), -0.1, 0.1), arrays(2, 8)),
)
def test_estimate_recorded_data(paper, t, u, y):
    _, obs = paper
    res = attempt(lambda: puio.estimate(obs, t, u, y))
    if res is not None:
        assert finite(res.xhat, res.dhat)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    L=st.floats(0.5, 2.0),
    frac=st.floats(-0.2, 1.2),
    F=st.one_of(st.floats(0.2, 2.0), floats),
    zF=st.floats(-0.1, 1.1),
    x0=st.one_of(st.none(), hnp.arrays(np.float64, 5, elements=st.floats(-0.5, 1.5))),
    dt=st.floats(0.001, 0.5),
)
def test_simulate_column(L, frac, F, zF, x0, dt):
    col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(2.0))
    u, d = (L, L + frac * F if np.isfinite(F) else L), (F, zF)  # frac in (0, 1) is feasible
    res = attempt(lambda: puio.simulate(col, t_end=round(dt * 20, 12), dt=dt, u=u, d=d, x0=x0, record_every=5))
    if res is not None:
        assert finite(res.x) and np.all((res.x >= -1e-6) & (res.x <= 1 + 1e-6))


HOSTILE = textwrap.dedent(
    """
    import numpy as np, puio
    sys_ = puio.examples.paper()
    obs = puio.design_observer(sys_, decay=0.3, radius=30.0)
    col = puio.Column(5, 3, 0.5, puio.ethanol_water())
    calls = [
        lambda: puio.simulate(sys_, obs, t_end=1e9, dt=1e-9, u=[0, 0], d=[0, 0]),            # 1e18 steps
        lambda: puio.simulate(sys_, obs, t_end=10.0, dt=0.01, u=np.full((1001, 2), 1e300), d=[0, 0]),
        lambda: puio.simulate(sys_, obs, t_end=100.0, dt=0.125, u=[0, 0], d=[0, 0], check_step=False),
        lambda: puio.simulate(col, t_end=1.0, dt=0.01, u=[1.2, 1.7], d=[1.0, 0.5], x0=[np.nan] * 5),
        lambda: puio.simulate(col, t_end=1.0, dt=0.01, u=lambda t: 1 / 0, d=[1.0, 0.5]),
        lambda: puio.estimate(obs, np.arange(3.0), [0, 0], [[np.inf, 0]] * 3),
        lambda: col.rhs([1e308] * 5, [1e308, 1e308], [1e308, 1e308]),
        lambda: col.steady_state([1.0, 1.5], [1.0, 0.5], max_iter=1),
        lambda: puio.design_observer(sys_, decay=1e6, radius=1e6 + 1),
        lambda: puio.design_observer(sys_, decay=0.3, variant="paper"),
        lambda: puio.Column(10**9, 5, 0.5, puio.ConstantVolatility(1.5)),
        lambda: puio._core.Column._panic_for_test(),
    ]
    outcomes = []
    for f in calls:
        try:
            r = f()
            outcomes.append("ok")
        except puio.PuioError as e:
            outcomes.append(type(e).__name__)
    print(",".join(outcomes))
    """
)


def test_hostile_inputs_in_a_subprocess_neither_crash_nor_hang():
    run = subprocess.run([sys.executable, "-c", HOSTILE], capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr[-2000:]
    outcomes = run.stdout.strip().split(",")
    assert len(outcomes) == 12
    # a record of 1e18 samples is refused before any work; finite but huge inputs may run (their
    # results are finite) or be refused; the rest are refused with the error class that fits
    want = {
        0: {"ArgumentError"},
        1: {"ok", "SimulationError"},
        2: {"ok", "SimulationError"},
        3: {"ArgumentError"},
        4: {"ArgumentError"},
        5: {"ArgumentError"},
        6: {"ArgumentError"},
        7: {"ConvergenceError", "ok"},
        8: {"DesignError"},
        9: {"DesignError"},
        10: {"ArgumentError"},
        11: {"InternalError"},
    }
    for i, got in enumerate(outcomes):
        assert got in want[i], (i, got, outcomes)


def test_huge_design_bounds_are_refused_not_passed_to_the_solver():
    """Found by the property above (radius 9e307 overflowed inside cvxpy)."""
    sys_ = puio.DescriptorSystem(np.eye(1), [[-1.0]], [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(puio.ArgumentError, match="radius"):
        puio.design_observer(sys_, decay=0.0, radius=8.98846567431158e307)
    with pytest.raises(puio.ArgumentError, match="decay"):
        puio.design_observer(sys_, decay=1e300)


def test_a_long_run_stops_on_ctrl_c():
    """The compiled loop looks for Ctrl-C every 1 % of its steps: a run of minutes stops at once."""
    import signal
    import time

    code = textwrap.dedent(
        """
        import sys, puio
        col = puio.Column(41, 21, 0.5, puio.ethanol_water())
        x0 = col.steady_state([2.70629, 3.20629], [1.0, 0.5])
        print("running", flush=True)
        puio.simulate(col, t_end=1e5, dt=0.01, u=[2.72, 3.20629], d=[1.0, 0.5], x0=x0, record_every=10**6)
        print("finished", flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "running"
    time.sleep(1.0)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert time.perf_counter() - t0 < 30, "the run did not stop promptly"
    assert "finished" not in out and "KeyboardInterrupt" in err
