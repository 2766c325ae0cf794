"""The steady-state solver of the column: pseudo-transient continuation on the compiled
right-hand side and its tridiagonal Jacobian (:meth:`puio.Column.steady_state` chooses the starts
and, should they all fail, the integration towards the steady state)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .. import _core
from ..errors import ConvergenceError

__all__ = ["pseudo_transient"]

Array = NDArray[np.float64]


def _implicit_euler_step(bands: NDArray[np.float64], tau: float, f: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(I / tau - J)^-1 f`` for the tridiagonal ``J`` given by its ``bands`` (rows lower, diagonal,
    upper, as the compiled core returns them), by LAPACK's banded solver: O(N)."""
    n = f.size
    ab = np.zeros((3, n))
    ab[0, 1:] = -bands[2, :-1]  # J[p, p + 1]
    ab[1] = 1.0 / tau - bands[1]
    ab[2, :-1] = -bands[0, 1:]  # J[p + 1, p]
    return sla.solve_banded((1, 1), ab, f, check_finite=False)


def pseudo_transient(
    core: _core.Column, holdup: Array, x: Array, ua: Array, da: Array, tol: float, max_iter: int
) -> Array:
    """The steady state of the compiled column ``core`` (tray holdups ``holdup``) at ``(ua, da)``,
    from the start ``x``: implicit-Euler steps ``(I/tau - J) dx = f`` with ``tau`` growing as the
    residual falls, so that the iteration ends as Newton's method.

    The compiled core is called directly: the iterates stay in [0, 1] (fraction to the boundary),
    and the arguments were checked by :meth:`puio.Column.steady_state`.

    Raises
    ------
    ConvergenceError
        If ``max |g| < tol max(1, F)`` is not reached in ``max_iter`` iterations (and no stalled
        iterate is below the round-off floor ``1e-8 max(1, F)``).
    """
    scale = tol * max(1.0, da[0])
    f = core.rhs(x, ua, da)
    gn = np.linalg.norm(f * holdup)
    tau = 0.1 * float(holdup.min())
    floor = 1e-8 * max(1.0, da[0])
    best, best_x, stalled = np.inf, x, 0
    for _ in range(max_iter):
        res = np.max(np.abs(f * holdup))
        if res < scale:
            return x
        # Long, very pure columns have Jacobians so ill-conditioned that Newton's method stalls
        # at its round-off floor above a tight `tol`; accept that floor when it is below 1e-8 F.
        if res < best:
            best_x = x
        best, stalled = (res, 0) if res < 0.9 * best else (min(best, res), stalled + 1)
        if stalled >= 30 and res < floor:
            return x
        bands = core.balance_jacobians(x, ua, da)[0] / holdup
        # An implicit-Euler step of length tau (stable for any tau on this stable system), on the
        # tridiagonal Jacobian (a banded solve: O(N), where a dense one was most of the design time
        # of a 161-tray observer) ...
        dx = _implicit_euler_step(bands, tau, f)
        # fraction to the boundary: at most 90 % of the way to 0 or 1 (mole fractions of very
        # pure trays are tiny; clipping them to 0 would stall the iteration)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # tiny dx: room inf
            room = np.where(dx < 0, -x / dx, np.where(dx > 0, (1 - x) / dx, np.inf))
        frac = min(1.0, 0.9 * float(np.min(room)))
        if not (np.all(np.isfinite(dx)) and frac >= 0.0):  # a singular step: shorten tau and retry
            tau *= 0.5
            continue
        x_new = x + frac * dx
        f_new = core.rhs(x_new, ua, da)
        gn_new = np.linalg.norm(f_new * holdup)
        # ... accepted unless the residual jumps; tau at least doubles on every accepted full
        # step (so the iteration turns into Newton's method), shrinks with a step cut short
        # at the boundary (the step was too long), and halves on a rejected one.
        if np.isfinite(gn_new) and gn_new < 2.0 * gn:
            if frac < 1.0:
                tau *= max(0.1, frac)
            else:
                tau = min(1e12, tau * max(2.0, min(1e3, gn / max(gn_new, 1e-300))))
            x, f, gn = x_new, f_new, gn_new
        else:
            tau *= 0.5
    if best < floor:
        return best_x
    raise ConvergenceError(
        f"steady state of (L, V) = {np.asarray(ua).tolist()}, (F, zF) = {np.asarray(da).tolist()} not found in "
        f"{max_iter} iterations: residual max|g| = {np.max(np.abs(f * holdup)):.3e}"
    )
