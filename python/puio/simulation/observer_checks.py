"""What :func:`~puio.simulate` and :func:`~puio.estimate` check of an observer before its run: the
eigenvalues its RK4 step must be stable on, and its start ``z0`` / ``xhat0`` / ``dhat0``."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import as_array
from ..column.profile import check_profile
from ..errors import ArgumentError
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from .step_size import check_step

__all__ = ["Observer", "observer_eigenvalues", "check_observer_step", "check_start"]

Observer = PIObserver | NonlinearObserver

#: Where a nonlinear observer keeps the eigenvalues at its region's centre (every run checks them twice:
#: the RK4 step and the plausible sampling interval; each costs a steady-state solve).
CENTRE = "_centre_eigenvalues"


def observer_eigenvalues(obs: Observer, x: Any = None, u: Any = None) -> NDArray[Any]:
    """The eigenvalues RK4 must be stable on: the vertex error matrices of an LPV observer; the frozen
    error matrix at the start (the region's centre by default) and the certified radius of a
    nonlinear one."""
    if isinstance(obs, NonlinearObserver):
        if x is None and CENTRE in obs.__dict__:  # the default's, computed once per observer
            return np.array(obs.__dict__[CENTRE])
        ud = obs.region.centre if x is None else (u, obs.region.centre[1])
        xs = obs.column.steady_state(*obs.region.centre) if x is None else x
        eigs = np.r_[np.linalg.eigvals(obs.error_matrix(xs, ud[0], ud[1])), -obs.guarantees.radius]
        if x is None:
            obs.__dict__[CENTRE] = eigs  # a frozen observer: its centre's eigenvalues do not change
        return np.array(eigs)
    return np.concatenate([np.linalg.eigvals(a) for a in obs.error_matrices()])


def check_observer_step(dt: float, obs: Observer, x: Any = None, u: Any = None) -> None:
    """Refuses a step ``dt`` at which RK4 is unstable on :func:`observer_eigenvalues`."""
    check_step(dt, observer_eigenvalues(obs, x, u), "observer")


def check_start(obs: Observer, z0: Any, xhat0: Any, dhat0: Any) -> tuple[Any, Any, Any]:
    """The observer start as arrays of the observer's sizes (``z0`` or ``xhat0``, not both); a
    nonlinear observer's ``dhat0``, when not given, the middle of its region's ``d`` (always inside
    its range ``d_bounds``)."""
    if z0 is not None and xhat0 is not None:
        raise ArgumentError("give the observer start as `z0` or as `xhat0`, not both")
    n, l_ = obs.n_states, obs.n_unknown_inputs
    nz = obs.n_observer_states if isinstance(obs, NonlinearObserver) else n
    z, xh, dh = (
        None if z0 is None else as_array("z0", z0, shape=(nz,)),
        None if xhat0 is None else as_array("xhat0", xhat0, shape=(n,)),
        None if dhat0 is None else as_array("dhat0", dhat0, shape=(l_,)),
    )
    if isinstance(obs, NonlinearObserver):
        # its estimate is clipped to [0, 1] and dhat held in its range: a start outside them would be
        # clipped silently, so it is refused
        if xh is not None:
            check_profile("xhat0", xh, obs.column.trays, physical=True)
        lo, hi = obs.d_bounds[obs.unknown_index, 0], obs.d_bounds[obs.unknown_index, 1]
        if dh is None:  # a start given as z0 or xhat0 alone: dhat from the middle of the region's d
            dh = np.clip(obs.region.centre[1][obs.unknown_index], lo, hi)
        if np.any((dh < lo) | (dh > hi)):
            i = int(np.argmax((dh < lo) | (dh > hi)))
            raise ArgumentError(
                f"`dhat0` must lie in the observer's range `d_bounds` ([{lo[i]}, {hi[i]}] for entry {i}), got {dh[i]}"
            )
    return z, xh, dh
