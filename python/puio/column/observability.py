"""How well a column's sensors tell its unknown inputs apart, said before an observer is designed.

At a steady state, sensors read the unknown inputs through the noise-scaled steady-state gain
``G / noise`` (:func:`~puio.column.sensors.steady_state_gain`): the least-squares estimate of the
unknowns from one sample of the sensors has the covariance ``(G^T R^-1 G)^-1`` (``R = noise^2 I``),
so the standard deviation one noise standard deviation causes is
``sqrt(diag((G^T G)^-1)) * noise``. When the gain columns of ``F`` and ``zF`` are nearly parallel
(the temperature front of a well-separated column moves with the light component fed, ``F zF``),
that error is many times what either unknown alone would have: :func:`observability_report` says
so, with the way out (measure ``F``, or a further sensor), before a Riccati equation fails on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import positive, real
from ..errors import ArgumentError
from .isolability import COLLINEAR_INFLATION
from .measurements import check_output, tray_list
from .model import Column
from .sensors import DISTURBANCES, check_unknown, steady_state_gain

__all__ = ["FrequencyGain", "ObservabilityReport", "observability_report"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FrequencyGain:
    """The noise-scaled gain from the unknowns to the sensors at one frequency.

    Attributes
    ----------
    omega : float
        Angular frequency (rad/min); 0 is the steady-state gain.
    singular_values : ndarray
        Of the complex gain ``C (i omega I - A)^-1 B_d / noise``, descending.
    condition : float
        Largest over smallest singular value.
    cosine : float
        ``|g_F^H g_zF| / (|g_F| |g_zF|)`` between the gain columns of ``F`` and ``zF``.
    """

    omega: float
    singular_values: Array
    condition: float
    cosine: float


@dataclass(frozen=True)
class ObservabilityReport:
    """How well the sensors tell the unknown inputs apart at one operating point.

    Attributes
    ----------
    measured : list of int
        The sensors' trays (from 1).
    output : str
        What they read.
    noise : float
        Standard deviation of a sensor's noise (its unit).
    unknown : tuple of str
        The unknown inputs, in the order of ``d``.
    u, d : ndarray, shape (2,)
        The operating point.
    gain : ndarray, shape (len(measured), len(unknown))
        The noise-scaled steady-state gain from the unknowns to the sensors.
    singular_values : ndarray
        Of ``gain``, descending.
    condition : float
        Largest over smallest singular value (inf if the unknowns are not observable).
    std : dict of str to float
        Per unknown, the standard deviation of its steady-state least-squares estimate that one noise
        standard deviation causes, the other unknowns unknown too: ``sqrt(diag((G^T G)^-1))``.
    std_alone : dict of str to float
        The same if it were the only unknown (the others measured): ``1 / |G[:, j]|``.
    cosine : float
        Between the gain columns of ``F`` and ``zF`` at the sensors (both columns, whichever are
        unknown): near 1, the two move the sensors alike.
    better_tray : int or None
        With two unknowns, the tray whose sensor, added, most reduces the worst relative error
        ``std / |d|``; None with one unknown or no tray left.
    better_std : dict of str to float
        ``std`` with that sensor added (empty when ``better_tray`` is None).
    time_constant : float
        ``1 / |slowest eigenvalue|`` of the column's Jacobian at the steady state (min).
    dynamic : list of FrequencyGain
        The gain at the requested frequencies.
    verdict : str
        One sentence: observable or not, how well, and the way out.
    """

    measured: list[int]
    output: str
    noise: float
    unknown: tuple[str, ...]
    u: Array
    d: Array
    gain: Array
    singular_values: Array
    condition: float
    std: dict[str, float]
    std_alone: dict[str, float]
    cosine: float
    better_tray: int | None
    better_std: dict[str, float]
    time_constant: float
    dynamic: list[FrequencyGain] = field(default_factory=list)
    verdict: str = ""

    def __str__(self) -> str:
        (L, V), (F, zF) = self.u, self.d
        head = (
            f"Observability of {', '.join(self.unknown)} from {len(self.measured)} {self.output} sensors "
            f"{self.measured} (noise {self.noise:g}) at L = {L:.4g}, V = {V:.4g}, F = {F:.4g}, zF = {zF:.4g}"
        )
        lines = [head, "", "  tray " + "".join(f"{'dy/d' + n + ' / noise':>18}" for n in self.unknown)]
        for t, row in zip(self.measured, self.gain, strict=True):
            lines.append(f"  {t:4d} " + "".join(f"{v:18.4g}" for v in row))
        lines += ["", f"  {'unknown':8}{'sd, all unknown':>18}{'sd, alone':>14}"]
        for n in self.unknown:
            lines.append(f"  {n:8}{self.std[n]:18.4g}{self.std_alone[n]:14.4g}")
        sv = ", ".join(f"{s:.4g}" for s in self.singular_values)
        lines += [
            "",
            f"  singular values {sv}; condition {self.condition:.3g}; cosine(F, zF) {_cos(self.cosine)}",
            f"  slowest time constant {self.time_constant:.3g} min",
        ]
        for g in self.dynamic:
            lines.append(
                f"  at omega = {g.omega:.3g} rad/min: singular values "
                f"{', '.join(f'{s:.4g}' for s in g.singular_values)}; condition {g.condition:.3g}; "
                f"cosine {_cos(g.cosine)}"
            )
        lines += ["", self.verdict]
        return "\n".join(lines)


def _cos(c: float) -> str:
    """A cosine near 1 as ``1 - 8.1e-08`` (six decimals would show 1.000000)."""
    return f"{c:.6f}" if 1.0 - c > 1e-5 else f"1 - {1.0 - c:.2g}"


def _std(G: Array) -> Array:
    """``sqrt(diag((G^T G)^-1))``, inf where the gain has lower rank than its columns."""
    s = np.linalg.svd(G, compute_uv=False)
    if G.shape[0] < G.shape[1] or s[-1] <= 1e-13 * max(s[0], 1e-300):
        return np.full(G.shape[1], np.inf)
    return np.sqrt(np.diag(np.linalg.inv(G.T @ G)))


def _cosine(a: NDArray, b: NDArray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(abs(np.vdot(a, b)) / (na * nb)) if na > 0 and nb > 0 else 1.0


def _frequency_gain(omega: float, A: Array, Bd: Array, C: Array, cols: list[int]) -> FrequencyGain:
    """The gain ``C (i omega I - A)^-1 Bd`` over the unknowns' columns, and the cosine of both columns."""
    Gw = C @ np.linalg.solve(1j * omega * np.eye(A.shape[0]) - A, Bd.astype(complex))
    Gu = Gw[:, cols]
    s = np.asarray(np.linalg.svd(Gu, compute_uv=False), dtype=float)
    cond = float(s[0] / s[-1]) if Gu.shape[0] >= Gu.shape[1] and s[-1] > 0 else float("inf")
    return FrequencyGain(omega=float(omega), singular_values=s, condition=cond, cosine=_cosine(Gw[:, 0], Gw[:, 1]))


def observability_report(
    column: Column,
    u: ArrayLike,
    d: ArrayLike,
    *,
    measured: Sequence[int],
    output: str = "temperature",
    noise: float = 0.05,
    unknown: Sequence[str] | str = ("F", "zF"),
    frequencies: Sequence[float] | str | None = None,
) -> ObservabilityReport:
    """How well the sensors on ``measured`` tell the ``unknown`` inputs apart at the steady state
    of ``(u, d)``: the noise-scaled steady-state gain, its singular values and condition, the error
    one noise standard deviation causes in each unknown, the collinearity of ``F`` and ``zF``, and
    a verdict with the way out.

    Parameters
    ----------
    column : Column
        The column.
    u, d : array_like, shape (2,)
        The operating point ``(L, V)``, ``(F, zF)``.
    measured : sequence of int
        The sensors' trays (from 1).
    output : {"temperature", "composition"}
        What a sensor reads.
    noise : float
        Standard deviation of a sensor's noise (its unit: degC for the temperatures of
        :func:`puio.ethanol_water`).
    unknown : sequence of {"F", "zF"}
        The unknown inputs (the others measured).
    frequencies : sequence of float or "auto", optional
        Angular frequencies (rad/min) at which to give the gain from the unknowns to the sensors too
        (from the column's Jacobian); ``"auto"``: ``1 / tau`` and ``10 / tau`` with ``tau`` the
        slowest time constant.

    Returns
    -------
    ObservabilityReport
        Printing it gives a table.

    Raises
    ------
    ArgumentError
        A tray, output, noise, unknown or frequency out of range.

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    >>> rep = observability_report(col, [2.7, 3.2], [1.0, 0.5], measured=[3, 8, 10])
    >>> sorted(rep.std), rep.condition > 1
    (['F', 'zF'], True)
    """
    if not isinstance(column, Column):
        raise ArgumentError(f"`column` must be a puio.Column, got {type(column).__name__}")
    output = check_output(output, column.vle)
    trays = tray_list("measured", measured, column.trays)
    sd = positive("noise", noise)
    cols = check_unknown(unknown)
    names = tuple(DISTURBANCES[c] for c in cols)
    ua, da = column.check_operating_point(u, d)
    G_all = steady_state_gain(column, ua, da, output=output) / sd  # (N, 2), noise-scaled
    idx = np.asarray(trays) - 1
    G = G_all[idx][:, cols]
    s = np.linalg.svd(G, compute_uv=False)
    cond = float(s[0] / s[-1]) if G.shape[0] >= G.shape[1] and s[-1] > 0 else float("inf")
    std = dict(zip(names, (float(v) for v in _std(G)), strict=True))
    norms = np.linalg.norm(G, axis=0)
    alone = {n: float(1.0 / v) if v > 0 else float("inf") for n, v in zip(names, norms, strict=True)}
    cos = _cosine(G_all[idx, 0], G_all[idx, 1])
    better, better_std = None, {}
    if len(cols) == 2:
        scale = np.abs(da[cols])
        rest = [t for t in range(1, column.trays + 1) if t not in trays]
        trial = {t: _std(G_all[np.r_[idx, t - 1]][:, cols]) for t in rest}
        if trial:
            better = min(trial, key=lambda t: float(np.max(trial[t] / scale)))
            better_std = dict(zip(names, (float(v) for v in trial[better]), strict=True))
    x = column.steady_state(ua, da)
    A = column.jacobian(x, ua, da)
    lam = np.linalg.eigvals(A)
    tau = float(1.0 / np.min(np.abs(lam.real)))
    if frequencies is None:
        omegas: list[float] = []
    elif isinstance(frequencies, str):
        if frequencies != "auto":
            raise ArgumentError(f"`frequencies` must be a sequence of rad/min or 'auto', got {frequencies!r}")
        omegas = [1.0 / tau, 10.0 / tau]
    else:
        omegas = [real("frequencies", w) for w in frequencies]
        if any(w < 0 for w in omegas):
            raise ArgumentError(f"`frequencies` must be >= 0 (rad/min), got {omegas}")
    dynamic = []
    if omegas:
        _, _, Jd = column.balance_jacobians(x, ua, da)
        C = np.zeros((len(trays), column.trays))
        C[np.arange(len(trays)), idx] = 1.0
        if output == "temperature":
            C = C * column.vle.bubble_point_slope(np.clip(x, 0.0, 1.0))[None, :]  # type: ignore[union-attr]
        for w in omegas:
            dynamic.append(_frequency_gain(w, A, Jd / column.holdup[:, None], C / sd, cols))
    verdict = _verdict(names, std, alone, cond, cos, better, better_std, da, trays)
    return ObservabilityReport(
        measured=trays,
        output=output,
        noise=sd,
        unknown=names,
        u=ua,
        d=da,
        gain=G,
        singular_values=s,
        condition=cond,
        std=std,
        std_alone=alone,
        cosine=cos,
        better_tray=better,
        better_std=better_std,
        time_constant=tau,
        dynamic=dynamic,
        verdict=verdict,
    )


def _verdict(
    names: tuple[str, ...],
    std: dict[str, float],
    alone: dict[str, float],
    cond: float,
    cos: float,
    better: int | None,
    better_std: dict[str, float],
    d: Array,
    trays: list[int],
) -> str:
    errors = ", ".join(f"±{std[n]:.3g} in {n}" for n in names)
    if len(names) == 1:
        n = names[0]
        if not np.isfinite(std[n]):
            return f"{n} is not seen by the sensors on trays {trays} (zero gain): move them to where the profile moves"
        return f"{n} is observable from these sensors: one noise standard deviation gives {errors} at steady state"
    if not np.isfinite(cond):
        way = f", or add a sensor at tray {better}" if better is not None else ""
        return f"F and zF cannot be told apart by these sensors (a gain of rank < 2): measure F{way}"
    inflation = max(std[n] / alone[n] for n in names)
    if inflation >= COLLINEAR_INFLATION:
        way = (
            f", or add a sensor at tray {better} (then {', '.join(f'±{better_std[n]:.3g} in {n}' for n in names)})"
            if better is not None
            else ""
        )
        return (
            f"F and zF are nearly collinear here (condition {cond:.3g}, cosine {_cos(cos)}): one noise standard "
            f"deviation gives {errors}, {inflation:.3g} times what either alone would; measure F "
            f"(unknown=('zF',): then ±{alone['zF']:.3g} in zF){way}"
        )
    return (
        f"F and zF can be told apart here (condition {cond:.3g}, cosine {_cos(cos)}): one noise standard deviation "
        f"gives {errors} at steady state, {inflation:.3g} times what either alone would"
    )
