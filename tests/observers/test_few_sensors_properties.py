"""Properties of the few-sensor observers (hypothesis): for random sensor layouts, outputs,
formulations, noise levels and starts, the design gives an observer or a ``puio.PuioError``, and a run
gives finite estimates inside their bounds or a ``puio.PuioError``: never another exception, a NaN or
a crash."""

from __future__ import annotations

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import puio  # noqa: E402

PROFILE = settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
COLUMN = puio.Column(11, 6, 0.5, puio.ethanol_water())
REGION = puio.Region(u=[(2.67, 2.73), (3.17, 3.23)], d=[(0.95, 1.1), (0.45, 0.55)], grid=2)

layouts = st.one_of(
    st.lists(st.integers(1, 11), min_size=1, max_size=4, unique=True),
    st.lists(st.integers(-2, 14), min_size=0, max_size=3),  # now and then out of range or empty
)


@PROFILE
@given(
    meas=layouts,
    output=st.sampled_from(["composition", "temperature"]),
    form=st.sampled_from(["dynamic", "compartment"]),
    noise=st.sampled_from([1e-3, 0.05, 0.5]),
    offset=st.floats(-0.05, 0.05),
    d=st.tuples(st.floats(0.9, 1.15), st.floats(0.4, 0.6)),
)
def test_few_sensor_observers_design_and_run_or_refuse(meas, output, form, noise, offset, d):
    try:
        model = COLUMN if form == "dynamic" else COLUMN.reduce(measured=meas, output=output)
        obs = puio.design_observer(
            model,
            region=REGION,
            measured=meas if form == "dynamic" else None,
            output=output,
            noise=noise,
            n_samples=0,
        )
    except puio.PuioError:
        return
    x0 = COLUMN.steady_state([2.7, 3.2], [1.0, 0.5])
    try:
        res = puio.simulate(
            COLUMN,
            obs,
            t_end=2.0,
            dt=0.01,
            u=[2.7, 3.2],
            d=list(d),
            x0=x0,
            xhat0=np.clip(x0 + offset, 0, 1),
            dhat0=[1.0, 0.5],
            noise=noise,
            seed=0,
        )
    except puio.PuioError:
        return
    assert np.all(np.isfinite(res.xhat)) and np.all(np.isfinite(res.dhat))
    assert res.xhat.min() >= 0.0 and res.xhat.max() <= 1.0
    lo, hi = obs.d_bounds[:, 0], obs.d_bounds[:, 1]
    assert np.all(res.dhat >= lo - 1e-9) and np.all(res.dhat <= hi + 1e-9)
