"""The online estimator with a measured feed flow: an observer designed with
``unknown_inputs=("zF",)`` is given F at every sample; one sample at a time gives the numbers of
``estimate`` on the whole record, ``dhat`` is in the full ``(F, zF)`` layout with F as given, and
the measured values must be passed."""

import numpy as np
import pytest
from online_setup import U0, irregular_times, region

import puio
from puio.errors import ArgumentError, DimensionError


@pytest.fixture(scope="module")
def measured_case():
    col = puio.Column(11, 6, 0.5, puio.ConstantVolatility(1.5))
    obs = puio.design_observer(
        col, region=region(), measured=[3, 9], unknown_inputs=("zF",), noise=1e-3, sample_time=0.5, n_samples=0
    )
    rng = np.random.default_rng(5)
    t = irregular_times(rng, 60, 0.5)
    f = 1.0 + 0.04 * (t > 10)  # the measured feed flow steps
    zf = 0.5 + 0.02 * (t > 15)
    res = puio.simulate(col, t_end=30.0, dt=0.01, u=U0, d=lambda s: [1.0 + 0.04 * (s > 10), 0.5 + 0.02 * (s > 15)])
    y = np.array([np.interp(t, res.t, res.y[:, j]) for j in range(2)]).T + 1e-4 * rng.standard_normal((t.size, 2))
    return obs, t, y, f, zf


def test_one_sample_at_a_time_gives_the_batch_numbers_with_f_measured(measured_case):
    obs, t, y, f, _ = measured_case
    batch = puio.estimate(obs, t, U0, y, d=f[:, None])
    np.testing.assert_array_equal(batch.dhat[:, 0], f)  # the measured input, as given
    est = puio.OnlineEstimator(obs, t[0], U0, y[0], d0=[f[0]])
    for k in range(1, t.size):
        e = est.update(t[k], U0, y[k], d=[f[k]])
        assert e.dhat.shape == (2,) and e.dhat[0] == f[k]
        np.testing.assert_allclose(e.xhat, batch.xhat[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(e.dhat, batch.dhat[k], rtol=0, atol=1e-12)
        assert e.dhat_std is not None and e.dhat_std[0] == 0.0 and e.dhat_std[1] > 0.0
    np.testing.assert_allclose(batch.info["dhat_std"][-1], e.dhat_std, rtol=1e-12)


def test_the_measured_inputs_must_be_given_online(measured_case):
    obs, t, y, f, _ = measured_case
    with pytest.raises(ArgumentError, match="`d0` is required"):
        puio.OnlineEstimator(obs, t[0], U0, y[0])
    est = puio.OnlineEstimator(obs, t[0], U0, y[0], d0=[f[0]])
    with pytest.raises(ArgumentError, match="`d` is required"):
        est.update(t[1], U0, y[1])
    with pytest.raises(DimensionError, match="`d`"):
        est.update(t[1], U0, y[1], d=[1.0, 0.5])
    both = puio.design_observer(obs.column, region=region(), measured=[3, 9], n_samples=0)
    with pytest.raises(ArgumentError, match="measures no input"):
        puio.OnlineEstimator(both, t[0], U0, y[0], d0=[1.0])
