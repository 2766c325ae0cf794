"""Shared set-ups of the online-estimator tests: a short ethanol-water column with a temperature
observer (M = 0: a missing sensor is masked), the paper's PI observer (a missing sensor is held),
and records of them."""

import numpy as np
import pytest
from online_setup import U0, irregular_times, region

import puio


@pytest.fixture(scope="session")
def ew():
    return puio.Column(11, 6, 0.5, puio.ethanol_water())


@pytest.fixture(scope="session")
def temp_obs(ew):
    return puio.design_observer(
        ew, region=region(), measured=[3, 8, 10], output="temperature", noise=0.05, sample_time=0.2, n_samples=0
    )


@pytest.fixture(scope="session")
def paper_obs():
    return puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)


@pytest.fixture(scope="session")
def temp_record(ew, temp_obs):
    """Temperatures of the column after a step of F, sampled at irregular times, with noise."""
    rng = np.random.default_rng(11)
    plant = puio.simulate(ew, t_end=12.0, dt=0.01, u=U0, d=lambda t: [1.0 if t < 2 else 1.04, 0.5])
    t = irregular_times(rng, 50, 0.2)
    t = t[t <= 12.0]
    x = np.array([np.interp(t, plant.t, plant.x[:, i]) for i in range(ew.trays)]).T
    T = ew.vle.bubble_point(x[:, [2, 7, 9]].ravel()).reshape(-1, 3) + 0.05 * rng.standard_normal((t.size, 3))
    return t, T, x[0]


@pytest.fixture(scope="session")
def plant_bank():
    """The observer bank of the diagnosis plant (``diagnosis_setup.SPEC``)."""
    from diagnosis_setup import design_bank

    return design_bank()


@pytest.fixture(scope="session")
def observer_file(tmp_path_factory):
    """The observer of the ``puio serve`` tests' plant (``serve_setup.SPEC``), saved (read only)."""
    from serve_setup import SPEC

    path = tmp_path_factory.mktemp("serve") / "observer.npz"
    SPEC.design_observer().save(path)
    return path
