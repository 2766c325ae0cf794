"""The statistics of an observer's innovations, from its model (the docs page "When a sensor lies").

At each node of the observer's gain schedule (as :mod:`puio.online.uncertainty` takes them), the
error ``xi`` of the sampled-data observer (each reading held over the sampling period ``h``) obeys,
to first order, the discrete-time model

    xi_{k+1} = Ad xi_k + Bd v_k + w_k,        e_k = y_k - h(xhat_k) = Cbar xi_k + v_k,

``Ad = exp(A_e h)``, ``Bd = int_0^h exp(A_e s) ds B`` (``A_e = Abar - Kbar Cbar``, ``B`` the noise input
of the uncertainty page), ``v_k`` the measurement noise (covariance ``Sigma``) and ``w_k`` the process
noise over one period (covariance ``X - Ad X Ad^T``, ``X`` the stationary covariance under ``Q``).
A measured input the observer is given with noise (a flowmeter's reading of ``F``, held over the
period) adds ``Bdi n_k`` to the error and ``Di n_k`` to the innovation (``Di`` nonzero when eliminated
trays depend on it; ``Bdi = int_0^h exp(A_e s) ds (Bi - Kbar Di)``, ``Bi`` its Jacobian columns: the
reading moves the model, and through ``Di`` the correction): with ``Sigma_i`` its covariance,
``Bdi Sigma_i Bdi^T`` joins the driving term of ``P``, ``Di Sigma_i Di^T`` joins ``gamma_0`` and
``Cbar Ad^(j-1) Bdi Sigma_i Di^T`` joins ``gamma_j``.
``xi_k`` does not depend on ``v_k`` (the innovation of a sample is taken before the sample is used),
so with ``P`` the stationary covariance of ``xi`` the innovations have the autocovariances

    gamma_0 = Cbar P Cbar^T + Sigma,    gamma_j = Cbar Ad^j P Cbar^T + Cbar Ad^(j-1) Bd Sigma  (j >= 1):

they are coloured (a fixed-gain observer is not the Kalman filter of the sampled plant). The mean of
``W`` consecutive innovations has the covariance

    V_W = (W gamma_0 + sum_{j=1}^{W-1} (W - j) (gamma_j + gamma_j^T)) / W^2,

the stationary covariance of the window mean (the windowed test of :mod:`puio.online.diagnosis`
whitens with the one :mod:`.diagnosis_covariance` tracks along the run, equal to this one at a
fixed estimate; this one serves where that linearisation is not stabilised). A constant
offset ``b`` of the readings (a sensor bias, or the steady-state effect ``G_u du`` of an actuator
that does not apply its command) leaves the stationary innovation

    e_ss = (I + Cbar (I - Ad)^-1 Bd) b = S0 b

(``S0``, the signature matrix: the part of the offset the observer cannot explain by its states and
unknown inputs; an offset it can explain, like a change of ``F``, gives ``S0 b = 0``).

The Jacobians, and with them ``V_W`` and ``S0``, move with ``d``: a change of ``zF`` of 1e-4 can
move the readings by many noise standard deviations, so one model at the middle of the region's
``d`` does not hold across it. The model is computed at every node of a grid in ``d`` (``points``
per axis of an unknown input, default ``Region.grid``; ``Region.grid`` per axis of a measured one;
one node on an axis the region fixes) times every node of the gain schedule, and blended per
window multilinearly in ``d``, times the schedule's weights in ``u``, as the gains are blended.
The ``d`` it is blended at is the one whose steady state is nearest the estimated tray state
(:meth:`InnovationModel.equivalent_d`, on a lattice four times finer than the grid), not ``d-hat``:
a column whose own profile lags its inputs by hundreds of minutes (a front crossing the sensors)
is linearised where its state is, which can be far from the steady state of the current ``d``.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field
from typing import Any, TypeGuard

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .._util.validate import integer
from ..errors import ArgumentError
from ..observers.lmi import noise_input
from ..observers.nonlinear import NonlinearObserver
from ..simulation.measured import input_noise_std
from .diagnosis_glr import HISTORY, input_columns, node_signatures
from .uncertainty import process_matrix, schedule_nodes, stated_noise

__all__ = [
    "InnovationModel",
    "innovation_model",
    "input_gain",
    "node_model",
    "input_noise_columns",
    "split_jacobians",
    "motion_covariance",
    "moving",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class InnovationModel:
    """Per node of the schedule, at the middle of the region's ``d``: ``V`` (J, p, p), the
    covariance of the mean of ``window`` innovations; ``S0`` (J, p, p), the stationary innovation
    per constant offset of the readings; ``gamma0`` (J, p, p), the innovations' covariance.
    ``d_axes``: the grid nodes of each input of ``d`` (one node, the middle, for an input the region
    fixes); ``grid_V``, ``grid_S0`` (G, J, p, p): the model at each node of their tensor grid
    (``itertools.product`` order) and of the schedule; ``grid_x`` (G, J, N): the steady-state tray
    compositions there (NaN where there is none); ``unstable``: the ``d`` nodes where the frozen error
    matrix is not Hurwitz at some node of the schedule (the gains do not stabilise the linearisation
    there), which take the middle's model. ``sig`` (J, K, H, p), ``grid_sig`` (G, J, K, H, p): the
    innovations' responses to unit steps of the faults (:func:`.diagnosis_glr.node_signatures`) over
    ``K`` samples."""

    V: Array
    S0: Array
    gamma0: Array
    window: int
    sample_time: float
    d_axes: tuple[Array, ...] = ()
    grid_V: Array | None = field(default=None, repr=False)
    grid_S0: Array | None = field(default=None, repr=False)
    grid_x: Array | None = field(default=None, repr=False)
    unstable: tuple[tuple[float, ...], ...] = ()
    sig: Array | None = field(default=None, repr=False)
    grid_sig: Array | None = field(default=None, repr=False)

    def d_weights(self, d: Array) -> Array:
        """``(T, G)`` multilinear weights of the ``d`` grid's nodes at ``d`` (``(T, 2)``, clipped to
        the grid)."""
        da = np.atleast_2d(np.asarray(d, dtype=float))
        per_axis = []
        for a, nodes in enumerate(self.d_axes):
            if nodes.size == 1:
                per_axis.append(np.ones((da.shape[0], 1)))
                continue
            x = np.clip(da[:, a], nodes[0], nodes[-1])
            per_axis.append(np.column_stack([np.interp(x, nodes, np.eye(nodes.size)[i]) for i in range(nodes.size)]))
        w = per_axis[0]
        for more in per_axis[1:]:
            w = (w[:, :, None] * more[:, None, :]).reshape(da.shape[0], -1)
        return w

    def equivalent_d(self, weights: Array, x: Array, refine: int = 4) -> Array:
        """``(T, 2)``: per row, the ``d`` whose steady state (interpolated multilinearly over the
        grid, blended over the schedule with ``weights``, ``(T, J)``) is nearest the tray state
        ``x`` (``(T, N)``), on a lattice ``refine`` times finer than the grid.

        Parameters
        ----------
        weights : ndarray, shape (T, J)
            The schedule's weights.
        x : ndarray, shape (T, N)
            The estimated tray compositions.
        refine : int
            Lattice points per grid interval.
        """
        xa = np.atleast_2d(np.asarray(x, dtype=float))
        if self.grid_x is None:
            raise ArgumentError("this model has no steady states of its d grid")
        lat_axes = [a if a.size == 1 else np.linspace(a[0], a[-1], refine * (a.size - 1) + 1) for a in self.d_axes]
        lattice = np.array(list(itertools.product(*lat_axes)), dtype=float)
        gx = np.where(np.isfinite(self.grid_x), self.grid_x, 0.0)
        bad = ~np.all(np.isfinite(self.grid_x), axis=(1, 2))
        wl = self.d_weights(lattice)  # (L, G)
        xl = np.einsum("lg,gjn->ljn", wl, gx)  # (L, J, N): the lattice's steady states per schedule node
        w = np.broadcast_to(np.atleast_2d(weights), (xa.shape[0], xl.shape[1]))
        if xl.shape[1] == 1:  # |x - xl|^2 without |x|^2: one product per sample and lattice point
            dist = -2.0 * (xa @ xl[:, 0].T) + np.einsum("ln,ln->l", xl[:, 0], xl[:, 0])[None, :]
        else:  # blended per sample (a matrix product per chunk of samples: T x L x N memory otherwise)
            dist = np.empty((xa.shape[0], xl.shape[0]))
            flat = xl.transpose(1, 0, 2).reshape(xl.shape[1], -1)  # (J, L N)
            step = max(1, int(2e6 // (xl.shape[0] * xl.shape[2])))
            for i in range(0, xa.shape[0], step):
                blend = (w[i : i + step] @ flat).reshape(-1, xl.shape[0], xl.shape[2]) - xa[i : i + step, None, :]
                dist[i : i + step] = np.einsum("tln,tln->tl", blend, blend)
        dist[:, (wl[:, bad] > 0).any(axis=1)] = np.inf  # no steady state at a node it leans on
        return lattice[np.argmin(dist, axis=1)]

    def at(self, weights: Array, d: Array | None = None) -> tuple[Array, Array]:
        """``(V, S0)`` blended with scheduling ``weights`` (``(T, J)`` -> ``(T, p, p)``) and, when
        ``d`` (``(T, 2)``, the estimate of ``(F, zF)``) is given, multilinearly over the ``d`` grid.

        Parameters
        ----------
        weights : ndarray, shape (T, J)
            The schedule's weights.
        d : ndarray, shape (T, 2), optional
            ``(F, zF)`` per row; None: the model at the middle of the region's ``d``.
        """
        w = np.atleast_2d(weights)
        if d is None or self.grid_V is None or self.grid_S0 is None:
            return np.einsum("tj,jab->tab", w, self.V), np.einsum("tj,jab->tab", w, self.S0)
        wd = self.d_weights(d)
        return (
            np.einsum("tg,tj,gjab->tab", wd, w, self.grid_V),
            np.einsum("tg,tj,gjab->tab", wd, w, self.grid_S0),
        )

    def signature(self, weights: Array, d: Array | None = None) -> Array:
        """``(K, H, p)``: the faults' responses (``sig``) blended as :meth:`at` blends ``V``, at one
        window's schedule ``weights`` (``(J,)``) and ``d`` (``(2,)``; None: the middle's).

        Parameters
        ----------
        weights : ndarray, shape (J,)
            The schedule's weights.
        d : ndarray, shape (2,), optional
            ``(F, zF)``.
        """
        if self.sig is None:
            raise ArgumentError("this model has no fault responses")
        w = np.asarray(weights, dtype=float).ravel()
        if d is None or self.grid_sig is None:
            return np.einsum("j,jkha->kha", w, self.sig)
        wd = self.d_weights(np.asarray(d, dtype=float)[None, :])[0]
        return np.einsum("g,j,gjkha->kha", wd, w, self.grid_sig)


def _discrete(A: Array, B: Array, Q: Array, h: float) -> tuple[Array, Array, Array]:  # B: every held input
    """``(Ad, Bd, Qd)`` of ``xi' = A xi + B v + w`` with ``v`` held over ``h``; ``Qd`` from the
    stationary covariance ``X`` of the process noise alone (``A X + X A^T + Q = 0``,
    ``Qd = X - Ad X Ad^T``: no exponential of ``-A``, which overflows for fast modes)."""
    n, p = B.shape
    M = np.zeros((n + p, n + p))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * h)
    Ad, Bd = E[:n, :n], E[:n, n:]
    X = sla.solve_continuous_lyapunov(A, -Q) if np.any(Q) else np.zeros((n, n))
    Qd = X - Ad @ X @ Ad.T
    return Ad, Bd, 0.5 * (Qd + Qd.T)


def node_model(
    A: Array,
    B: Array,
    C: Array,
    Q: Array,
    cov: Array,
    h: float,
    window: int,
    inputs: tuple | None = None,
    actuators: tuple[Array, Array] | None = None,
) -> tuple:
    """``(V, S0, gamma0)`` at one node, and the faults' responses over ``HISTORY`` windows when
    ``actuators = (Bu, Cu)`` (:func:`.diagnosis_glr.input_columns`) is given; ``inputs = (Bi, Di,
    cov_i)``: the noise of the measured inputs (held over a period like the readings), entering the
    error through ``Bi`` and the innovation directly through ``Di`` (the eliminated trays' dependence
    on them)."""
    p = C.shape[0]
    if np.linalg.eigvals(A).real.max() >= 0:
        raise ArgumentError(
            "the observer's frozen error matrix is not Hurwitz at a node: its innovations have no model"
        )
    Bi, Di, ci = inputs if inputs is not None else (np.zeros((A.shape[0], 0)), np.zeros((p, 0)), np.zeros((0, 0)))
    # an input reading's error moves the model (Bi) and the correction through Di (B = -Kbar, M = 0)
    Ad, Bd_all, Qd = _discrete(A, np.hstack([B, Bi + B @ Di]), Q, h)
    Bd, Bdi = Bd_all[:, :p], Bd_all[:, p:]
    P = sla.solve_discrete_lyapunov(Ad, Bd @ cov @ Bd.T + Bdi @ ci @ Bdi.T + Qd)
    P = 0.5 * (P + P.T)
    g0 = C @ P @ C.T + cov + Di @ ci @ Di.T
    V = window * g0
    Aj = np.eye(A.shape[0])  # Ad^(j-1)
    for j in range(1, window):
        gj = C @ (Aj @ Ad) @ P @ C.T + C @ Aj @ Bd @ cov + C @ Aj @ Bdi @ ci @ Di.T
        V += (window - j) * (gj + gj.T)
        Aj = Aj @ Ad
    V /= window**2
    S0 = np.eye(p) + C @ np.linalg.solve(np.eye(A.shape[0]) - Ad, Bd)
    if actuators is None:
        return 0.5 * (V + V.T), S0, g0
    sig = node_signatures(A, B, C, *actuators, h, HISTORY * window)
    return 0.5 * (V + V.T), S0, g0, sig


def input_noise_columns(obs: NonlinearObserver, x: Array, u: Array, d: Array, na: int) -> tuple[Array, Array] | None:
    """``(Bi, Di)``: how an error of the measured inputs the observer is given enters its augmented
    error (the Jacobian's columns of those inputs) and its innovation (minus ``Cbar``'s); None when
    it measures none."""
    if not obs.measured_index:
        return None
    full = dataclasses.replace(obs.form, unknown=(0, 1))  # the Jacobians of every input of d
    return split_jacobians(obs, *full.jacobians(x, u, d))[2:]


def split_jacobians(obs: NonlinearObserver, Ab: Array, Cb: Array) -> tuple[Array, Array, Array, Array]:
    """``(Abar, Cbar, Bi, Di)`` from the augmented error's Jacobians in every input of ``d`` (``Ab``,
    ``Cb``): the observer's own (the columns of its unknown inputs) and those of its measured inputs
    (:func:`input_noise_columns`)."""
    n = Ab.shape[0] - 2
    keep = np.r_[np.arange(n), n + np.asarray(obs.unknown_index, dtype=int)]
    meas = n + np.asarray(obs.measured_index, dtype=int)
    Bi = np.zeros((keep.size, meas.size))
    Bi[:n] = -Ab[:n, meas]
    return Ab[np.ix_(keep, keep)], Cb[:, keep], Bi, -Cb[:, meas]


def innovation_model(
    obs: NonlinearObserver,
    window: int,
    *,
    noise: Any = None,
    sample_time: float | None = None,
    process: Any = None,
    input_noise: Any = None,
    points: int | None = None,
    responses: bool = False,
    motion: Array | None = None,
) -> InnovationModel:
    """The :class:`InnovationModel` of a nonlinear observer (``M = 0``, the innovation ``y - h(xhat)``)
    for windows of ``window`` samples, under the noise the design stated (or the arguments), and the
    noise of the measured inputs it is given (``input_noise``, as :func:`puio.simulate` takes it: a
    flowmeter's ``{"F": 0.002}``, each reading held over a period), on a grid of ``points`` per axis
    of an unknown input (default the region's ``grid``); with ``responses``, the faults' responses
    too (``sig``, ``grid_sig``: the main observer's, which the fit of :mod:`.diagnosis_glr` uses).
    ``motion``: the stated rates of the unknown inputs (per minute, the observer's order), whose
    steady errors' means ``mu_i = -Cbar A_e^-1 E_i r_i`` (:func:`puio.online.motion_check`) join the
    window mean's covariance, ``V + sum_i mu_i mu_i^T``, at every node."""
    if not isinstance(obs, NonlinearObserver) or np.any(obs.M):
        raise ArgumentError("diagnosis needs a puio.NonlinearObserver with M = 0 (every temperature observer)")
    cov, h, q = stated_noise(obs, noise, sample_time, process)
    if cov is None or h is None:
        raise ArgumentError(
            "diagnosis needs the sensors' noise and sampling period: design the observer with `noise=` and "
            "`sample_time=`, or pass them"
        )
    std = input_noise_std(obs, input_noise)
    ci = None if std is None else np.diag(std**2)
    nodes = schedule_nodes(obs)
    Q = process_matrix(obs, q, nodes[0][0].shape[0])

    def at_d(d: Array, steady: list[tuple[Array, Array, Array, Array]]) -> tuple[Array, Array, Array, Array | None]:
        out: list[tuple | None] = []
        for i, (Abar, Cbar, x, u) in enumerate(steady):
            k = min(i, obs.K.shape[0] - 1)
            Kbar = np.concatenate([obs.K[k], obs.Phi[k]], axis=0)
            B = noise_input(Abar[None], Kbar[None], Cbar, obs.M)[0]
            inputs = None
            if ci is not None:
                bd = input_noise_columns(obs, x, u, d, Abar.shape[0])
                inputs = None if bd is None else (*bd, ci)
            acts = input_columns(obs.form, x, u, d) if responses else None
            Ae = Abar - Kbar @ Cbar
            try:
                V, S0, g0, *sig = node_model(Ae, B, Cbar, Q * 1.0, cov, float(h), window, inputs, acts)
            except ArgumentError:
                if len(steady) == 1 or not obs.scheduler.follows_estimate:  # type: ignore[union-attr]
                    raise
                out.append(None)  # a gain of a node far along an estimated input: see below
                continue
            if moving(motion):
                V = V + motion_covariance(Ae, Cbar, motion)
            out.append((V, S0, g0, sig))
        for i, o in enumerate(out):
            if o is None:
                # a schedule along an estimated input: where a far node's gain does not stabilise the
                # plant at d, the node takes the model of the gain in use there (the largest weight)
                o = out[int(np.argmax(obs.weights(steady[i][3], d, steady[i][2])))]
                if o is None:
                    raise ArgumentError("the gain in use does not stabilise the linearisation at d")
                out[i] = o
        Vs, Ss, Gs = (np.array([o[i] for o in out]) for i in range(3))  # type: ignore[index]
        Rs = np.array([r for o in out for r in o[3]]) if responses else None  # type: ignore[index]
        return Vs, Ss, Gs, Rs

    d_mid = np.asarray(obs.region.centre[1], dtype=float)
    V0, S00, G0, R0 = at_d(
        d_mid, nodes if obs.scheduler is None or not obs.scheduler.follows_estimate else schedule_nodes(obs, d_mid)
    )
    bounds = np.asarray(obs.region.d, dtype=float)
    n_unknown = obs.region.grid if points is None else integer("points", points, minimum=2)
    axes = tuple(
        np.linspace(lo, hi, n_unknown if i in obs.unknown_index else obs.region.grid) if hi > lo else np.array([lo])
        for i, (lo, hi) in enumerate(bounds)
    )
    gV, gS, gX, gR = [], [], [], []
    unstable: list[tuple[float, ...]] = []
    for dn in itertools.product(*axes):
        d = np.array(dn, dtype=float)
        try:
            steady = schedule_nodes(obs, d)
        except Exception:  # an infeasible corner of the box (V >= L + F): the middle's model there
            gV.append(V0)
            gS.append(S00)
            gR.append(R0)
            gX.append(np.full((len(nodes), obs.column.trays), np.nan))
            continue
        gX.append(np.array([x for _, _, x, _ in steady]))
        try:
            Vd, Sd, _, Rd = at_d(d, steady)
        except ArgumentError:  # the gains do not stabilise the linearisation there: the middle's model
            unstable.append(tuple(float(v) for v in d))
            Vd, Sd, Rd = V0, S00, R0
        gV.append(Vd)
        gS.append(Sd)
        gR.append(Rd)
    return InnovationModel(
        V0, S00, G0, int(window), float(h), axes, np.array(gV), np.array(gS), np.array(gX, dtype=float),
        tuple(unstable), R0, np.array(gR) if responses else None,
    )  # fmt: skip


#: The periods, in multiples of a stated shortest period, at which a swing's innovation means are
#: covered (a grid by octaves up to 64 times it; longer swings approach the ramp's ``mu``).
SWING_PERIODS = 2.0 ** np.arange(7)


def moving(motion: Array | None) -> TypeGuard[Array]:
    """Whether stated ``motion`` (rates, or ``(l, 2)`` rates and periods) moves any unknown input."""
    if motion is None:
        return False
    m = np.asarray(motion, dtype=float)
    return bool(np.any(m[:, 0] if m.ndim == 2 else m))


def motion_covariance(Ae: Array, Cbar: Array, rates: Array) -> Array:
    """``sum_i mu_i mu_i^T``, ``mu_i = -Cbar Ae^-1 E_i r_i``: the innovations' mean under each unknown
    input moving steadily at its rate ``r_i`` (``E_i`` its column in the augmented error, the last
    ones), as a covariance (either sign, any of them). ``rates`` ``(l, 2)``: rates and shortest
    periods ``T_i`` (``inf``: a ramp only); an input that swings, ``d_i' = r_i cos(w t)``, leaves the
    mean ``Re(g e^(j w t))``, ``g = Cbar (j w I - Ae)^-1 E_i r_i``, and ``a a^T + b b^T`` (``a``, ``b``
    the real and imaginary parts of ``g``) bounds its outer product at every phase: those of the
    periods ``T_i`` times :data:`SWING_PERIODS` join (a bound at those periods and for one motion at
    a time; between them and for several at once, an approximation)."""
    m = np.asarray(rates, dtype=float)
    r, T = (m, np.full(m.shape, np.inf)) if m.ndim == 1 else (m[:, 0], m[:, 1])
    na = Ae.shape[-1]  # Ae (..., na, na) and Cbar (..., p, na): one model, or a stack of them
    E = np.zeros((na, r.size))
    E[na - r.size + np.arange(r.size), np.arange(r.size)] = r
    mu = -Cbar @ np.linalg.solve(Ae, np.broadcast_to(E, (*Ae.shape[:-2], na, r.size)))
    V = mu @ np.swapaxes(mu, -1, -2)
    eye = np.eye(na)
    for i in np.flatnonzero(np.isfinite(T)):
        w = 2.0 * np.pi / (T[i] * SWING_PERIODS)  # (k,)
        M = 1j * w[:, None, None] * eye - Ae[..., None, :, :]  # (..., k, na, na)
        g = Cbar[..., None, :, :] @ np.linalg.solve(M, np.broadcast_to(E[:, i, None], (*M.shape[:-1], 1)))
        a, b = g[..., 0].real, g[..., 0].imag  # (..., k, p)
        V = V + np.einsum("...kp,...kq->...pq", a, a) + np.einsum("...kp,...kq->...pq", b, b)
    return np.asarray(V, dtype=float)


def input_gain(obs: NonlinearObserver, u: Any, d: Any) -> Array:
    """``dy/du`` (p, 2): the steady-state change of the observer's readings per unit of ``(L, V)`` at
    the steady state of ``(u, d)`` (the plant's response an observer given the commanded input
    cannot explain)."""
    col = obs.column
    ua, da = col.check_operating_point(u, d)
    x = col.steady_state(ua, da)
    Jx, Ju, _ = col.balance_jacobians(x, ua, da)
    G = -np.linalg.solve(Jx, Ju)
    C = obs.C
    Gy = C @ G
    if obs.output == "temperature":
        slope = col.vle.bubble_point_slope(np.clip(C @ x, 0.0, 1.0))  # type: ignore[union-attr]
        Gy = slope[:, None] * Gy
    return np.asarray(Gy, dtype=float)
