"""The sampled-data path behind estimate: checked against a numpy RK4 of the observers' equations
(puio.testing.reference) over irregular intervals, with substeps and missing sensors."""

import numpy as np
import pytest
from online_setup import D0, U0, irregular_times

import puio
from puio.simulation.observer_checks import observer_eigenvalues
from puio.testing import reference as ref


def counts(steps, h):
    return np.where(steps <= h, 1, np.ceil(steps / (0.95 * h))).astype(int)


def numpy_sampled(rhs, s0, t, y, h, xhat_of, n):
    """RK4 over each [t_k, t_k+1) with sample k held, ceil(dt / 0.95 h) substeps; rhs(state, k)."""
    s, out = s0.copy(), [xhat_of(s0, y[0])]
    for k, m in enumerate(counts(np.diff(t), h)):
        dt = (t[k + 1] - t[k]) / m
        for _ in range(m):
            f = lambda x, k=k: rhs(x, k)  # noqa: E731
            k1 = f(s)
            k2 = f(s + dt / 2 * k1)
            k3 = f(s + dt / 2 * k2)
            k4 = f(s + dt * k3)
            s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(xhat_of(s, y[k + 1]))
    return np.array(out), s


def test_the_pi_observer_on_irregular_samples_with_a_held_sensor(paper_obs):
    obs = paper_obs
    rng = np.random.default_rng(3)
    t = irregular_times(rng, 80, 0.15)
    y = 0.01 * rng.standard_normal((t.size, 2))
    u = np.column_stack([0.02 * np.sin(t), -0.01 * np.cos(t)])
    y[[20, 21, 50], 1] = np.nan
    res = puio.estimate(obs, t, u, y, xhat0=np.zeros(5), dhat0=np.zeros(2), missing="skip")
    held = y.copy()
    for k in np.argwhere(np.isnan(held[:, 1])).ravel():
        held[k, 1] = held[k - 1, 1]
    h = puio.rk4_max_step(observer_eigenvalues(obs))
    n = obs.n_states

    def rhs(s, k):
        uk, yk = u[k], held[k]
        w = obs.scheduler.weights(u=uk, y=yk)
        dz, dd = ref.observer_rhs(obs, w, s[:n], s[n:], uk, yk)
        return np.r_[dz, dd]

    s0 = np.r_[-obs.M @ held[0], 0.0, 0.0]  # xhat0 = 0
    xr, _ = numpy_sampled(rhs, s0, t, held, h, lambda s, yk: s[:n] + obs.M @ yk, n)
    assert res.info["substeps"] == counts(np.diff(t), h).max() > 1
    np.testing.assert_allclose(res.xhat, xr, atol=1e-10, rtol=0)
    assert (res.info["flags"][[20, 21, 50]] & puio.online.Flag.Y_MISSING).all()
    assert not (res.info["flags"][:20] & puio.online.Flag.Y_MISSING).any()


def test_the_nonlinear_observer_masks_a_missing_sensor(temp_obs, temp_record):
    obs = temp_obs
    assert not np.any(obs.M)
    t, y, x0 = temp_record
    y = y.copy()
    y[10:14, 1] = np.nan
    y[30, 0] = np.nan
    res = puio.estimate(obs, t, U0, y, xhat0=x0, dhat0=D0, missing="skip")
    h = puio.rk4_max_step(observer_eigenvalues(obs))
    n = obs.n_observer_states

    def rhs(s, k):
        yk = y[k]
        miss = np.isnan(yk)
        if miss.any():  # the masked sensor reads the observer's own prediction
            xh = ref.nonlinear_observer_estimate(obs, s[:n], s[n:], np.asarray(U0), np.zeros(yk.size))
            yk = np.where(miss, ref.observer_outputs(obs, xh), yk)
        dz, dd = ref.nonlinear_observer_rhs(obs, s[:n], s[n:], np.asarray(U0, float), yk)
        return np.r_[dz, dd]

    xr, s_end = numpy_sampled(
        rhs,
        np.r_[x0, D0],
        t,
        y,
        h,
        lambda s, yk: ref.nonlinear_observer_estimate(obs, s[:n], s[n:], U0, np.zeros(yk.size)),
        n,
    )
    np.testing.assert_allclose(res.xhat, xr, atol=1e-9, rtol=0)
    np.testing.assert_allclose(res.dhat[-1], s_end[n:], atol=1e-9, rtol=0)
    # masking differs from holding: the held run is another run
    held = puio.estimate(obs, t, U0, y, xhat0=x0, dhat0=D0, missing="hold")
    assert np.abs(held.dhat - res.dhat).max() > 1e-6


def test_times_must_increase_and_the_unit_must_be_plausible(paper_obs):
    t = np.arange(6) * 0.1
    y = np.zeros((6, 2))
    with pytest.raises(puio.ArgumentError, match=r"t\[3\].*repeated"):
        puio.estimate(paper_obs, np.r_[t[:3], t[2:5]], [0, 0], y)
    with pytest.raises(puio.ArgumentError, match=r"t\[4\].*decreasing"):
        puio.estimate(paper_obs, np.r_[t[:4], 0.25, 0.5], [0, 0], y)
    with pytest.raises(puio.ArgumentError, match="time unit looks wrong"):  # seconds mistaken for minutes, 1e8 steps
        puio.estimate(paper_obs, np.array([0.0, 1e7, 2e7, 3e7, 4e7, 5e7]), [0, 0], y)


def test_the_eigenvalues_at_the_centre_are_solved_once_per_observer(temp_obs, temp_record, monkeypatch):
    """Each run checks the observer's eigenvalues at its region's centre (the RK4 step, the plausible
    sampling interval), each a steady-state solve: an observer keeps them, so a second run solves
    none, with the same eigenvalues as a fresh copy of the observer computes."""
    import dataclasses

    t, y, x0 = temp_record
    obs = dataclasses.replace(temp_obs)  # a fresh copy: nothing kept yet
    calls = []
    solve = type(obs.column).steady_state

    def counted(self, *args, **kwargs):
        calls.append(args)
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(type(obs.column), "steady_state", counted)
    first = puio.estimate(obs, t, U0, y, xhat0=x0, dhat0=D0)
    n = len(calls)
    again = puio.estimate(obs, t, U0, y, xhat0=x0, dhat0=D0)
    assert len(calls) == n and np.array_equal(first.xhat, again.xhat)  # the second run solves none
    kept = observer_eigenvalues(obs)
    kept[:] = 0.0  # a copy: the kept ones stay
    fresh = observer_eigenvalues(dataclasses.replace(temp_obs))
    assert len(calls) == n + 1 and np.array_equal(observer_eigenvalues(obs), fresh)
