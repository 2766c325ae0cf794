"""Whether the unknown inputs' expected motion is within an observer's stated intensities, before
the run (the docs page "When a sensor lies", section "Moving unknowns").

The windowed test of :mod:`puio.online.diagnosis` whitens the innovations with the covariance its
model predicts from the stated noise, the unknown inputs being random walks of the design's
intensities. A truth that moves steadily is not a random walk: an unknown input moving at the rate
``r`` leaves, to first order at a steady state of the region, the constant error

    xi = -A_e^-1 E r,        A_e = Abar - Kbar Cbar,

(``E`` the columns of the unknown inputs in the augmented error: the observer's copy of the model
follows the truth's states, and only the unknown's motion drives the error), so the innovations
have the mean ``mu = Cbar xi`` and each window's statistic the noncentrality
``lambda = mu^T V_W^-1 mu`` (``V_W`` of :mod:`.diagnosis_model` at that steady state): its mean is
``p + lambda``. Where ``A_e`` has a slow mode that the motion excites (a sensor on the steep front
of a profile, whose estimate the gains correct only through the unknown input), ``lambda`` is large
and windows whitened with the stationary covariance alarm with nothing wrong. (The test tracks its
covariance along the run, :mod:`.diagnosis_covariance`, which expects much of such an error; a bank
told the motion adds its ``mu mu^T`` there too. ``lambda`` is the first-order, stationary measure of
the motion's effect, not a prediction of the alarms.) :func:`motion_check` tabulates ``lambda`` and the slowest
decay of ``A_e`` on a grid of the region's ``d``, finer along the unknown inputs (where a front
crosses a sensor within a small change of them) than along the measured ones.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from .._util.validate import integer
from ..column.isolability import MAX_WINDOW
from ..errors import ArgumentError, PuioError
from ..observers.lmi import noise_input
from ..observers.nonlinear import NonlinearObserver
from ..simulation.measured import input_noise_std
from .diagnosis_model import input_noise_columns, node_model
from .uncertainty import process_matrix, schedule_nodes, stated_noise

__all__ = ["MotionCheck", "motion_check"]

Array = NDArray[np.float64]

_NAMES = ("F", "zF")


@dataclass(frozen=True)
class MotionCheck:
    """The noncentrality a steady motion of the unknown inputs gives the window test, over the
    region (:func:`motion_check`).

    Attributes
    ----------
    d : ndarray, shape (G, 2)
        The ``(F, zF)`` points of the grid.
    noncentrality : ndarray, shape (G, J)
        ``lambda`` at each point and node of the gain schedule (the worst of the rates' signs; NaN:
        no steady state there).
    decay : ndarray, shape (G, J)
        The slowest decay rate (1/min) of the frozen error dynamics there.
    rate : ndarray, shape (l,)
        The rates of the unknown inputs (per minute).
    window : int
        Samples per window.
    threshold : float
        The window test's chi-square threshold at the ``false_alarm`` asked.
    false_alarm : ndarray, shape (G, J)
        The probability that one window alarms with the truth moving at ``rate``.
    mean : ndarray, shape (G, J, p)
        The innovations' mean ``mu`` with every unknown input rising at its rate.
    """

    d: Array
    noncentrality: Array
    decay: Array
    rate: Array
    window: int
    threshold: float
    false_alarm: Array
    mean: Array

    @property
    def worst(self) -> tuple[Array, float, float]:
        """``(d, lambda, decay)`` at the grid point of largest noncentrality."""
        lam = np.where(np.isfinite(self.noncentrality), self.noncentrality, -np.inf).max(axis=1)
        g = int(np.argmax(lam))
        return self.d[g], float(lam[g]), float(np.nanmin(self.decay[g]))

    def __repr__(self) -> str:
        d, lam, dec = self.worst
        return (
            f"MotionCheck(rate {self.rate.tolist()}/min, {self.d.shape[0]} points: largest noncentrality "
            f"{lam:.3g} at F={d[0]:.4g}, zF={d[1]:.4g} (slowest decay there {dec:.3g}/min); "
            f"per-window alarm probability up to {np.nanmax(self.false_alarm):.2g})"
        )


def motion_check(
    obs: NonlinearObserver,
    rate: Any,
    *,
    window: int = 10,
    false_alarm: float = 1e-3,
    points: int = 21,
    input_noise: Any = None,
) -> MotionCheck:
    """The window test's noncentrality (and the error's slowest decay) when the unknown inputs move
    at ``rate``, on a grid of the region's ``d``.

    A ramp of the unknown inputs at the expected rate is within the observer's stated intensities
    when the noncentrality stays below about 1 wherever the plant goes (the statistic's mean then
    within one of its degrees of freedom); where it does not, raise the intensities (``q_x`` where
    the decay is slow: the states corrected directly rather than through the unknown input; ``q_zF``
    where it is not) and check again.

    Parameters
    ----------
    obs : NonlinearObserver
        The observer (``M = 0``, designed with ``noise`` and ``sample_time``).
    rate : float or dict
        The largest expected rate of change of each unknown input (per minute): one number for
        every unknown input, or ``{"zF": 8e-5}`` (an unknown input left out does not move).
    window, false_alarm : int, float
        The window test's settings, as :func:`puio.diagnose` takes them.
    points : int
        Grid points along each unknown input's range in the region (3 along a measured input's,
        1 along one the region fixes).
    input_noise : float or dict, optional
        The noise of the measured inputs, as :meth:`puio.ObserverBank.design` takes it.

    Returns
    -------
    MotionCheck

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    >>> region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    >>> obs = puio.design_observer(col, region=region, measured=[3, 8, 10], output="temperature", noise=0.05,
    ...                            sample_time=0.5, process=(1e-8, 1e-5, 1e-7), unknown_inputs=("zF",),
    ...                            n_samples=0)
    >>> check = puio.online.motion_check(obs, {"zF": 1e-4}, points=5)
    >>> check.noncentrality.shape
    (15, 1)
    """
    if not isinstance(obs, NonlinearObserver) or np.any(obs.M):
        raise ArgumentError("`obs` must be a puio.NonlinearObserver with M = 0 (every temperature observer)")
    w = integer("window", window, minimum=2, maximum=MAX_WINDOW)
    n_pts = integer("points", points, minimum=2)
    if not 0 < float(false_alarm) < 1:
        raise ArgumentError(f"`false_alarm` must be a probability in (0, 1), got {false_alarm!r}")
    unknown = [_NAMES[i] for i in obs.unknown_index]
    r = rates(rate, unknown)
    cov, h, q = stated_noise(obs, None, None, None)
    if cov is None or h is None:
        raise ArgumentError(
            "`obs` must be designed with `noise=` and `sample_time=` (the test's covariance needs them)"
        )
    std = input_noise_std(obs, input_noise)
    ci = None if std is None else np.diag(std**2)
    bounds = np.asarray(obs.region.d, dtype=float)
    axes = [
        np.array([lo]) if hi <= lo else np.linspace(lo, hi, n_pts if i in obs.unknown_index else 3)
        for i, (lo, hi) in enumerate(bounds)
    ]
    grid = np.array(list(itertools.product(*axes)), dtype=float)
    J = obs.K.shape[0] if obs.scheduler is not None else 1
    lam = np.full((grid.shape[0], J), np.nan)
    dec = np.full((grid.shape[0], J), np.nan)
    mean = np.full((grid.shape[0], J, obs.n_outputs), np.nan)
    signs = [np.array((1.0, *s)) for s in itertools.product((1.0, -1.0), repeat=r.size - 1)]
    for g, d in enumerate(grid):
        try:
            steady = schedule_nodes(obs, d)
        except (PuioError, ValueError, np.linalg.LinAlgError):  # no steady state there (V >= L + F)
            continue
        for j, (Abar, Cbar, x, u) in enumerate(steady):
            # the gains in use at the node's (L, V) and d: the node's own, or on a schedule along an
            # unknown input the blend its weights give there (the steady state of d its estimate)
            Kbar = np.tensordot(obs.weights(u, d, x), np.concatenate([obs.K, obs.Phi], axis=1), axes=1)
            Ae = Abar - Kbar @ Cbar
            dec[g, j] = -float(np.linalg.eigvals(Ae).real.max())
            if dec[g, j] <= 0:
                lam[g, j] = np.inf
                continue
            B = noise_input(Abar[None], Kbar[None], Cbar, obs.M)[0]
            inputs = None
            if ci is not None:
                bd = input_noise_columns(obs, x, u, d, Abar.shape[0])
                inputs = None if bd is None else (*bd, ci)
            Q = process_matrix(obs, q, Abar.shape[0])
            V = node_model(Ae, B, Cbar, Q, cov, float(h), w, inputs)[0]
            E = np.zeros((Ae.shape[0], r.size))
            E[Ae.shape[0] - r.size + np.arange(r.size), np.arange(r.size)] = 1.0
            lag = -Cbar @ np.linalg.solve(Ae, E)  # the innovations' mean per unit rate
            mean[g, j] = lag @ r
            lam[g, j] = max(float(m @ np.linalg.solve(V, m)) for m in (lag @ (r * s) for s in signs))
    p = obs.n_outputs
    thr = float(stats.chi2.ppf(1.0 - float(false_alarm), p))
    with np.errstate(invalid="ignore"):
        fa = np.where(np.isfinite(lam), stats.ncx2.sf(thr, p, np.nan_to_num(lam, posinf=0.0)), np.nan)
    fa = np.where(np.isposinf(lam), 1.0, fa)
    return MotionCheck(grid, lam, dec, r, w, thr, fa, mean)


def rates(rate: Any, unknown: list[str], name: str = "rate", periods: bool = False) -> Array:
    """The rates of the unknown inputs (in the observer's order) from a number or a dict. With
    ``periods``, a dict's value may also be a pair ``(rate, shortest period)`` (min): the result is
    then ``(l, 2)``, rates and periods (``inf`` where none is given: a steady ramp)."""
    if isinstance(rate, dict):
        bad = [k for k in rate if k not in unknown]
        if bad:
            raise ArgumentError(f"`{name}` names {bad}, not unknown inputs of the observer ({unknown})")
        pairs = [_pair(rate.get(k, 0.0), name, periods) for k in unknown]
        r, T = np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])
    else:
        try:
            r, T = np.full(len(unknown), float(rate)), np.full(len(unknown), np.inf)
        except (TypeError, ValueError):
            raise ArgumentError(
                f"`{name}` must be a number or a dict of the unknown inputs' rates, got {rate!r}"
            ) from None
    if not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ArgumentError(f"`{name}` must be finite and >= 0 (per minute), got {rate!r}")
    if not np.all(T > 0):
        raise ArgumentError(f"`{name}`'s shortest periods must be > 0 (min), got {rate!r}")
    return np.column_stack([r, T]) if np.isfinite(T).any() else np.abs(r)


def _pair(value: Any, name: str, periods: bool) -> tuple[float, float]:
    """``(rate, shortest period)`` of one input's entry: a number (period ``inf``), or, with
    ``periods``, a pair."""
    if periods and isinstance(value, (tuple, list, np.ndarray)) and np.ndim(value) == 1:
        if len(value) != 2:
            raise ArgumentError(f"`{name}`'s entry must be a rate or a pair (rate, shortest period), got {value!r}")
        try:
            return float(value[0]), float(value[1])
        except (TypeError, ValueError):
            raise ArgumentError(f"`{name}`'s pair must be two numbers, got {value!r}") from None
    try:
        return float(value), np.inf
    except (TypeError, ValueError):
        what = "a rate or a pair (rate, shortest period)" if periods else "a rate"
        raise ArgumentError(f"`{name}`'s entry must be {what}, got {value!r}") from None
