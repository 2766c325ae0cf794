"""Where to put a column's few sensors: trays ranked for estimating the unknown feed ``(F, zF)``.

A PI observer reads the unknown input through the steady-state gain ``G = dy/dd`` from ``d`` to the
measurements: an output error ``e`` (noise, model error) becomes an unknown-input error of up to
``|e| / sigma_min(G)`` (the user guide's mathematics page prints ``sigma_min(G)`` of the paper's
column, and "Four temperature sensors" places the sensors of a 41-tray column).
:func:`sensor_layout` picks the trays by one of two criteria, greedily (one tray at a time), then
improved by single swaps:

* ``"sigma_min"``: the largest ``sigma_min(G / noise)``. Trays in a pinch have near-identical gain
  rows, and this criterion counts each copy as new information, so it can put several sensors on
  one location;
* ``"information"``: the largest smallest eigenvalue of ``G^T (R_noise + R_model)^-1 G``, where
  ``R_model`` is a model error of each sensor's reading (a relative ``model_error`` of what a change
  of the feed causes there, ``model_error * ||G_p * d||``) correlated between neighbouring trays
  (``exp(-|i - j| / correlation_length)``): a second sensor next to the first repeats the first's
  model error, so the criterion spreads the sensors over the temperature front.

Either can be over a chosen subset of the unknowns (``unknown=("zF",)`` when the feed flow is
measured), and can ask that every unknown stays observable when any one sensor is lost
(``tolerate_loss=True``: the worst case of the criterion over the layouts with one sensor removed),
and that a bank of observers can isolate every single sensor fault (``isolable=True``: the test of
:func:`puio.diagnosability` on the steady-state signatures, :mod:`.isolability`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import integer, positive, real
from ..errors import ArgumentError, DesignError, ModelError, PuioError
from .isolability import MAX_WINDOW, isolation_table, members_estimable
from .measurements import check_output, tray_list
from .model import Column

__all__ = ["CRITERIA", "SensorLayout", "check_unknown", "layout_score", "sensor_layout", "steady_state_gain"]

#: The criteria of :func:`sensor_layout`.
CRITERIA = ("sigma_min", "information")
#: The disturbances ``d = (F, zF)`` by name, in the order of ``d``.
DISTURBANCES = ("F", "zF")
#: Defaults of the ``"information"`` criterion: a model error of each reading as large as what a 0.1 %
#: change of the feed causes there, correlated over 3 trays.
MODEL_ERROR, CORRELATION_LENGTH = 1e-3, 3.0
#: Up to this many layouts, :func:`sensor_layout` scores every one (exact); above, greedy and swaps.
EXHAUSTIVE = 5000
#: ``isolable``: the detection probability per window above which an observer detects a fault (that of
#: :func:`puio.diagnosability`).
POWER = 0.5
#: ``isolable`` with ``points``: at each point, every member's gain of the unknowns must have a smallest
#: singular value of at least this fraction of the largest gain at ``(u, d)`` (else its observer's
#: integrators are undetectable to rounding there and the design's Riccati equation fails).
NODE_GAIN_FLOOR = 1e-6
#: ``isolable``, when the greedy layout is not isolable: single swaps from up to this many other starts.
RESTARTS = 8

Array = NDArray[np.float64]


def steady_state_gain(column: Column, u: ArrayLike, d: ArrayLike, *, output: str = "composition") -> Array:
    """``dy_p/dd`` at the steady state of ``(u, d)`` for a sensor on every tray ``p``: shape (N, 2).

    ``dx/dd = -J_x^-1 J_d`` from the balance Jacobians; a temperature sensor multiplies its row by
    the slope of the bubble point ``dT/dx`` at the tray's composition (``bubble_point_slope``).

    Parameters
    ----------
    column : Column
        The column.
    u, d : array_like, shape (2,)
        The operating point ``(L, V)``, ``(F, zF)``.
    output : {"composition", "temperature"}
        What a sensor reads.

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))
    >>> steady_state_gain(col, [2.0, 2.5], [1.0, 0.5]).shape
    (5, 2)
    """
    if not isinstance(column, Column):
        raise ArgumentError(f"`column` must be a puio.Column, got {type(column).__name__}")
    output = check_output(output, column.vle)
    ua, da = column.check_operating_point(u, d)
    x = column.steady_state(ua, da)
    Jx, _, Jd = column.balance_jacobians(x, ua, da)
    try:
        G = -np.linalg.solve(Jx, Jd)
    except np.linalg.LinAlgError:
        raise ModelError(
            f"the column's Jacobian at u = {ua.tolist()}, d = {da.tolist()} is singular to working precision "
            "(its ends are so pure that a change of the feed moves no tray measurably): its steady-state "
            "gains are not defined there; take a less pure operating point or fewer trays"
        ) from None
    if output == "temperature":
        G = column.vle.bubble_point_slope(np.clip(x, 0.0, 1.0))[:, None] * G  # type: ignore[union-attr]
    return G


def check_unknown(unknown: Sequence[str] | str) -> list[int]:
    """The columns of ``d = (F, zF)`` that ``unknown`` names (a name, or distinct names), in ``d``'s order."""
    names = [unknown] if isinstance(unknown, str) else unknown
    try:
        names = list(names)
    except TypeError:
        names = None  # type: ignore[assignment]
    if not names or any(n not in DISTURBANCES for n in names) or len(set(names)) != len(names):
        raise ArgumentError(f"`unknown` must name distinct inputs among 'F' and 'zF', e.g. ('zF',), got {unknown!r}")
    return sorted(DISTURBANCES.index(n) for n in names)


def _model_error_covariance(G: Array, d: Array, trays: NDArray[np.intp], model_error: float, length: float) -> Array:
    """``R_model`` of sensors on ``trays`` (from 1): standard deviations ``model_error * ||G_p * d||``
    (what a relative change ``model_error`` of the feed moves the reading by), correlation
    ``exp(-|i - j| / length)`` between trays ``i`` and ``j`` (none for ``length`` 0)."""
    sd = model_error * np.linalg.norm(G[trays - 1] * d, axis=1)
    t = trays.astype(float)
    rho = np.exp(-np.abs(t[:, None] - t[None, :]) / length) if length > 0 else np.eye(t.size)
    return sd[:, None] * sd[None, :] * rho


def layout_score(
    G: Array,
    d: ArrayLike,
    trays: Sequence[int],
    *,
    criterion: str = "sigma_min",
    unknown: Sequence[str] | str = ("F", "zF"),
    noise: float = 1.0,
    model_error: float = MODEL_ERROR,
    correlation_length: float = CORRELATION_LENGTH,
) -> float:
    """The criterion of :func:`sensor_layout` for sensors on ``trays``: the larger, the better.

    ``"sigma_min"``: the smallest singular value of the noise-scaled gain ``G[trays] / noise`` over
    the unknowns' columns. ``"information"``: the square root of the smallest eigenvalue of
    ``G^T (noise^2 I + R_model)^-1 G`` (the same figure when ``model_error`` is 0). With fewer
    sensors than unknowns: the square root of the trace (the row norm of one sensor).

    Parameters
    ----------
    G : ndarray, shape (N, 2)
        ``dy/dd`` of a sensor on each tray (:func:`steady_state_gain`).
    d : array_like, shape (2,)
        The feed ``(F, zF)`` (scales the model error).
    trays : sequence of int
        The sensors' trays, from 1.
    criterion : {"sigma_min", "information"}
        The criterion.
    unknown : sequence of {"F", "zF"}
        The unknown inputs the sensors must tell apart.
    noise : float
        Standard deviation of a sensor's noise.
    model_error, correlation_length : float
        The model-error term of ``"information"`` (see :func:`sensor_layout`).

    Examples
    --------
    >>> import numpy as np
    >>> G = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    >>> round(layout_score(G, [1.0, 0.5], [1, 2]), 6), round(layout_score(G, [1.0, 0.5], [1, 2], unknown="zF"), 6)
    (1.0, 2.0)
    """
    if criterion not in CRITERIA:
        raise ArgumentError(f"`criterion` must be one of {', '.join(map(repr, CRITERIA))}, got {criterion!r}")
    cols = check_unknown(unknown)
    t = np.asarray(trays, dtype=int)
    rows = G[t - 1][:, cols] / noise
    if criterion == "sigma_min" or model_error == 0:
        if t.size < len(cols):
            return float(np.linalg.norm(rows))
        return float(np.linalg.svd(rows, compute_uv=False)[-1])
    R = np.eye(t.size) + _model_error_covariance(G, np.asarray(d, dtype=float), t, model_error, correlation_length) / (
        noise * noise
    )
    info = rows.T @ np.linalg.solve(R, rows)
    if t.size < len(cols):
        return float(np.sqrt(max(np.trace(info), 0.0)))
    return float(np.sqrt(max(np.linalg.eigvalsh(0.5 * (info + info.T))[0], 0.0)))


@dataclass(frozen=True)
class SensorLayout:
    """Trays chosen for estimating the unknown feed inputs, with the figures that ranked them.

    Attributes
    ----------
    trays : list of int
        The chosen trays (from 1), sorted.
    sigma_min : float
        ``sigma_min`` of the noise-scaled steady-state gain from the unknowns to the chosen sensors:
        the larger, the smaller the unknown-input error per unit of output error.
    feed_error : float
        ``1 / sigma_min``: the worst unknown-input error (in units of ``d``) that one standard
        deviation of output noise can cause at steady state.
    gain : ndarray, shape (N, 2)
        ``dy/dd`` of a sensor on each tray (in the sensors' unit per unit of ``d``).
    ranking : list of int
        Every candidate tray, best first by its own sensitivity ``||dy_p/dd||``.
    output : str
        What the sensors read.
    criterion : str
        The criterion the trays were chosen by (see :func:`sensor_layout`).
    score : float
        Its value at the chosen trays (with ``tolerate_loss``: the worst over losing one sensor).
    unknown : tuple of str
        The unknown inputs the sensors tell apart.
    tolerate_loss : bool
        Whether the layout was chosen to keep every unknown observable when any one sensor is lost.
    isolable : bool
        Whether the layout was chosen so that every single sensor fault is isolable.
    isolation : float
        The smallest steady-state detection probability of a sensor's bias in the observer with every
        sensor and in each member that keeps that sensor (:mod:`puio.column.isolability`; NaN when not
        asked for).
    """

    trays: list[int]
    sigma_min: float
    feed_error: float
    gain: Array
    ranking: list[int]
    output: str
    criterion: str = "sigma_min"
    score: float = float("nan")
    unknown: tuple[str, ...] = DISTURBANCES
    tolerate_loss: bool = False
    isolable: bool = False
    isolation: float = float("nan")

    def __repr__(self) -> str:
        extra = "" if self.criterion == "sigma_min" else f", criterion={self.criterion!r}, score={self.score:.4g}"
        if self.unknown != DISTURBANCES:
            extra += f", unknown={self.unknown!r}"
        if self.tolerate_loss:
            extra += ", tolerate_loss=True"
        if self.isolable:
            extra += f", isolable=True, isolation={self.isolation:.3g}"
        return (
            f"SensorLayout(trays={self.trays}, output={self.output!r}, sigma_min={self.sigma_min:.4g}, "
            f"feed_error={self.feed_error:.4g}{extra})"
        )


def _swaps(cand: list[int], chosen: list[int], score: Callable[[Sequence[int]], float]) -> list[int]:
    """``chosen`` improved by single swaps with the other candidates until none helps."""
    k = len(chosen)
    improved = True
    while improved:
        improved = False
        base = score(chosen)
        for i in range(k):
            for c in cand:
                if c in chosen:
                    continue
                trial = [*chosen[:i], c, *chosen[i + 1 :]]
                if score(trial) > base + 1e-9 * abs(base):
                    chosen, base, improved = trial, score(trial), True
    return chosen


def _greedy_then_swaps(cand: list[int], k: int, score: Callable[[Sequence[int]], float]) -> list[int]:
    """``k`` of ``cand`` chosen greedily by ``score``, then improved by single swaps until none helps."""
    chosen: list[int] = []
    for _ in range(k):  # greedy
        best = max((c for c in cand if c not in chosen), key=lambda c: score([*chosen, c]))
        chosen.append(best)
    return _swaps(cand, chosen, score)


def _restarts(cand: list[int], k: int, score: Callable[[Sequence[int]], float], best: list[int]) -> list[int]:
    """``best`` unless single swaps from a block of ``k`` neighbouring candidates (up to ``RESTARTS``
    blocks spread over the candidates) reach a better layout: the isolable layouts may all lie in a
    part of the column that single swaps from the greedy layout do not reach."""
    starts = sorted({round(s) for s in np.linspace(0, len(cand) - k, min(RESTARTS, len(cand) - k + 1))})
    for s in starts:
        trial = _swaps(cand, cand[s : s + k], score)
        if score(trial) > score(best):
            best = trial
    return best


def sensor_layout(
    column: Column,
    u: ArrayLike,
    d: ArrayLike,
    *,
    n_sensors: int = 4,
    output: str = "composition",
    noise: float = 1.0,
    candidates: Sequence[int] | None = None,
    criterion: str = "sigma_min",
    unknown: Sequence[str] | str = ("F", "zF"),
    tolerate_loss: bool = False,
    isolable: bool = False,
    points: Sequence[tuple[ArrayLike, ArrayLike]] | None = None,
    bias: float = 0.5,
    window: int = 10,
    false_alarm: float = 1e-3,
    model_error: float = MODEL_ERROR,
    correlation_length: float = CORRELATION_LENGTH,
) -> SensorLayout:
    """Chooses ``n_sensors`` trays that make the unknown feed inputs best distinguishable at the
    steady state of ``(u, d)``: the best value of ``criterion`` on the steady-state gain from ``d``
    to the sensors (see :func:`steady_state_gain` and :func:`layout_score`), found greedily and
    improved by single swaps until no swap helps.

    Parameters
    ----------
    column : Column
        The column.
    u, d : array_like, shape (2,)
        The operating point ``(L, V)``, ``(F, zF)``.
    n_sensors : int
        Sensors to place (at least one per unknown, one more with ``tolerate_loss``, two more with
        ``isolable``).
    output : {"composition", "temperature"}
        What a sensor reads.
    noise : float
        Standard deviation of a sensor's noise (its unit): scales ``sigma_min`` and ``feed_error``.
    candidates : sequence of int, optional
        Trays that may carry a sensor (from 1); default every tray.
    criterion : {"sigma_min", "information"}
        ``"sigma_min"``: the largest smallest singular value of the noise-scaled gain (near-identical
        rows of trays in a pinch each count as new information). ``"information"``: the largest
        smallest eigenvalue of ``G^T (R_noise + R_model)^-1 G``, with a model error of each reading
        correlated between neighbouring trays, so that sensors spread over the front.
    unknown : sequence of {"F", "zF"}
        The inputs the sensors must tell apart: both (the default), or ``("zF",)`` when the feed flow
        is measured (the criterion then on the gain of ``zF`` only).
    tolerate_loss : bool
        Maximise the worst case of the criterion over losing any one sensor: every unknown stays
        observable with one sensor lost.
    isolable : bool
        Only layouts on which a bank of observers (:class:`puio.ObserverBank`) isolates every single
        sensor fault: at the steady state, a bias ``bias`` of any sensor ``i`` is detected with
        probability above 0.5 per window of ``window`` samples (false-alarm probability
        ``false_alarm``, noise ``noise``) by the observer with every sensor and by every member
        without one sensor ``j != i`` (the test of :func:`puio.diagnosability`, on the steady-state
        signatures: :mod:`puio.column.isolability`), and the unknowns stay estimable without any one
        sensor (implies ``tolerate_loss``; with both unknowns, gains not so nearly collinear that a
        member's design would refuse them). Among those, the best by ``criterion``.
    points : sequence of (u, d), optional
        ``isolable``: operating points at each of which the steady-state gain of the unknowns must
        keep full rank without any one sensor: the points where the observers' gains are designed
        (each ``(L, V)`` node of the design region's grid, with the middle of its ``d``), where a
        member whose sensors are blind to an unknown is refused. An infeasible point is skipped. A gain
        of full rank is not enough: every member's smallest singular value there must reach
        ``NODE_GAIN_FLOOR`` times the largest gain at ``(u, d)`` (a section stripped to a pure
        component at one point leaves its sensors a tiny gain of full rank, the augmented pair's
        integrators undetectable to rounding, and the main observer's Riccati design fails).
    bias, window, false_alarm : float, int, float
        ``isolable``: the bias to isolate (the sensors' unit), the window and its false-alarm
        probability (as :func:`puio.diagnosability` and :func:`puio.diagnose` take them).
    model_error : float
        ``"information"``: a sensor's model error is the reading change that this relative change of
        the feed causes there (``model_error * ||G_p * d||``).
    correlation_length : float
        ``"information"``: the model errors of trays ``i`` and ``j`` correlate as
        ``exp(-|i - j| / correlation_length)`` (0: independent).

    Returns
    -------
    SensorLayout

    Raises
    ------
    DesignError
        No ``n_sensors`` of the candidates can tell the unknowns apart there (a gain of rank less
        than the number of unknowns; with ``tolerate_loss``, after losing any one sensor; with
        ``isolable``, no layout of that size found on which every sensor fault is isolable).

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    >>> lay = sensor_layout(col, [2.70629, 3.20629], [1.0, 0.5], n_sensors=4)
    >>> len(lay.trays), lay.sigma_min > 0
    (4, True)
    """
    cols = check_unknown(unknown)
    n_u = len(cols)
    iso = bool(isolable)
    spare = bool(tolerate_loss) or iso
    least = n_u + (2 if iso else int(spare))
    k = integer("n_sensors", n_sensors, minimum=least, maximum=column.trays if isinstance(column, Column) else None)
    sd = positive("noise", noise)
    if criterion not in CRITERIA:
        raise ArgumentError(f"`criterion` must be one of {', '.join(map(repr, CRITERIA))}, got {criterion!r}")
    me = real("model_error", model_error)
    ell = real("correlation_length", correlation_length)
    if me < 0 or ell < 0:
        raise ArgumentError(f"`model_error` and `correlation_length` must be >= 0, got {me} and {ell}")
    b_iso, w_iso, a_iso = (
        real("bias", bias),
        integer("window", window, minimum=2, maximum=MAX_WINDOW),
        real("false_alarm", false_alarm),
    )
    if iso and (b_iso == 0 or not 0 < a_iso < 1):
        raise ArgumentError(f"`bias` must be nonzero and `false_alarm` in (0, 1), got {bias!r} and {false_alarm!r}")
    G = steady_state_gain(column, u, d, output=output)
    _, da = column.check_operating_point(u, d)
    cand = list(range(1, column.trays + 1)) if candidates is None else tray_list("candidates", candidates, column.trays)
    if len(cand) < k:
        raise ArgumentError(f"`candidates` holds {len(cand)} trays, fewer than `n_sensors` = {k}")
    names = tuple(DISTURBANCES[c] for c in cols)
    opts = dict(criterion=criterion, unknown=names, noise=sd, model_error=me, correlation_length=ell)

    def plain(trays: Sequence[int]) -> float:
        return layout_score(G, da, trays, **opts)  # type: ignore[arg-type]

    tiny = 1e-12 * max(1.0, float(np.abs(G[:, cols] / sd).max()))
    # at a design point, a member's gain must be resolvable, not only of full rank relative to itself
    floor = NODE_GAIN_FLOOR * float(np.abs(G[:, cols]).max())
    others: list[Array] = []
    where: list[str] = []
    for up, dp in points if (iso and points is not None) else ():
        try:
            others.append(steady_state_gain(column, up, dp, output=output))
        except PuioError:  # an infeasible point (e.g. V >= L + F): not one the column runs at
            continue
        where.append(f"(L, V) = ({', '.join(f'{v:g}' for v in np.ravel(up))})")

    def lost(trays: Sequence[int]) -> str:
        """Where the unknowns are lost without some sensor ('' if nowhere)."""
        if not members_estimable(G, trays, cols):
            return " and loses the unknowns without some sensor"
        bad = [
            w
            for g, w in zip(others, where, strict=True)
            if not members_estimable(g, trays, cols, collinear=False, floor=floor)
        ]
        if bad:
            return (
                f" and at {', '.join(bad)} loses the unknowns without some sensor (a member's gain below "
                f"{floor:.3g}: there its observer's Riccati design fails, the integrators of the unknowns undetectable)"
            )
        return ""

    def isolation(trays: Sequence[int]) -> tuple[float, float]:
        """The smallest detection probability of the table, and its entries' mean shortfall below POWER."""
        if len(trays) < n_u + 2:
            return 0.0, 1.0
        tab = isolation_table(G, trays, cols, noise=sd, bias=abs(b_iso), window=w_iso, false_alarm=a_iso)
        v = tab[np.isfinite(tab)]
        return float(v.min()), float(np.mean(1.0 - np.minimum(v, POWER) / POWER))

    def robust(trays: Sequence[int]) -> float:
        if not spare or len(trays) <= n_u:
            return plain(trays)
        return min(plain([*trays[:i], *trays[i + 1 :]]) for i in range(len(trays)))

    def score(trays: Sequence[int]) -> float:
        # isolable: a layout that isolates every fault scores its criterion (> 0), any other minus the
        # mean shortfall of its detection probabilities below POWER (< 0), so that the search climbs
        # towards isolability first
        if not iso or len(trays) < k:  # greedy's partial layouts: by the criterion
            return robust(trays)
        m, short = isolation(trays)
        r = robust(trays)
        ok = r > tiny and members_estimable(G, trays, cols)
        ok = ok and all(members_estimable(g, trays, cols, collinear=False, floor=floor) for g in others)
        if m > POWER and ok:
            return r
        return -max(short, 1e-6) - (not ok)  # a member that cannot be designed: worse still

    if math.comb(len(cand), k) <= EXHAUSTIVE:  # few layouts: every one
        chosen = list(max(itertools.combinations(cand, k), key=lambda c: score(list(c))))
    else:
        chosen = _greedy_then_swaps(cand, k, score)
        if iso and score(chosen) <= 0:
            chosen = _restarts(cand, k, score, chosen)
    value = score(chosen)
    Gs = G[:, cols] / sd
    if iso and value <= 0:
        raise DesignError(
            f"no layout of {k} of the candidate trays found on which every single sensor fault is isolable and "
            f"the unknowns stay estimable without any one sensor (a {b_iso:g} bias detected with probability > "
            f"{POWER} per window of {w_iso} samples by the observer with every sensor and by every member that "
            f"keeps the sensor): the best found, {sorted(chosen)}, "
            f"detects some of them with probability {isolation(chosen)[0]:.3g}"
            f"{lost(chosen)}; try more sensors, other candidates or a larger `bias`"
        )
    if not (np.isfinite(value) and value > 1e-12 * max(1.0, float(np.abs(Gs).max()))):
        what = "tell F from zF" if n_u == 2 else f"see {names[0]}"
        raise DesignError(
            f"no {k} of the candidate trays can {what} at this operating point"
            f"{' when any one of them is lost' if spare else ''} (criterion {criterion!r}: {value:.3g} for the best "
            "found): e.g. zF = 0 or 1, or trays in a pinch; try other candidates or another operating point"
        )
    s_min = layout_score(G, da, chosen, criterion="sigma_min", unknown=names, noise=sd)
    ranking = sorted(cand, key=lambda c: -float(np.linalg.norm(Gs[c - 1])))
    return SensorLayout(
        trays=sorted(chosen),
        sigma_min=s_min,
        feed_error=float(1.0 / s_min) if s_min > 0 else float("inf"),
        gain=G,
        ranking=ranking,
        output=output,
        criterion=criterion,
        score=value,
        unknown=names,
        tolerate_loss=spare,
        isolable=iso,
        isolation=isolation(chosen)[0] if iso else float("nan"),
    )
