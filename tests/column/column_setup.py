"""Random column inputs and profiles, and the VLE models the column tests run on (a module, not the
conftest: two conftest files are both named ``conftest`` on the import path)."""

import numpy as np

import puio


def monotone_profile(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random strictly decreasing composition profile in (0, 1), condenser first."""
    return np.sort(rng.uniform(0.001, 0.999, n))[::-1].copy()


def feasible_inputs(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random (L, V), (F, zF) with L < V < L + F."""
    F = rng.uniform(0.5, 2.0)
    L = rng.uniform(0.5, 4.0)
    V = L + rng.uniform(0.05, 0.95) * F
    return np.array([L, V]), np.array([F, rng.uniform(0.1, 0.9)])


VLES = {
    "constant-volatility": lambda: puio.ConstantVolatility(1.5),
    "ethanol-water": puio.ethanol_water,
}
