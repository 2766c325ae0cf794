"""Diagnosability before the run: for an :class:`~.diagnosis.ObserverBank` (its column, sensors,
design region and noise), which faults its windowed test detects and which the bank isolates, from
the steady-state signatures of :mod:`.diagnosis_model` and the noise.

A constant offset ``b`` of the readings leaves the stationary innovation ``S0 b`` in an observer;
over a window its test statistic is noncentral chi-square with noncentrality
``lambda = (S0 b)^T V^-1 (S0 b)``, so the probability that one window detects the fault once the
observer has settled is ``1 - ncx2.cdf(threshold, p, lambda)`` (``scipy.stats.ncx2``). A sensor
fault is isolable when the member without the sensor exists and every other member detects it; an
actuator fault (its offset ``G_u du``, ``G_u`` the steady-state gain of the readings from the input)
is told from a sensor fault when every member detects it, and named as an actuator's when its
signature in the main observer is not within any one sensor's (the part it leaves unexplained after
the best fit by ``e_i`` and ``S0 e_i`` is itself detectable).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from .._util.validate import integer, real
from ..column.isolability import MAX_WINDOW
from ..errors import ArgumentError
from .diagnosis import ObserverBank
from .diagnosis_model import input_gain
from .diagnosis_windows import unexplained

__all__ = ["Diagnosability", "diagnosability"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Diagnosability:
    """Which faults a bank detects and isolates (:func:`diagnosability`).

    Parameters
    ----------
    faults : list of str
        The faults: one offset per sensor, then the reflux and the boilup errors.
    detect : ndarray, shape (F, 1 + p)
        The probability that one window detects each fault once settled, in the main observer and
        in each member (NaN: no member).
    isolable : ndarray of bool, shape (F,)
        A sensor fault isolated to its sensor; an actuator fault named as an actuator's.
    not_sensor : ndarray of bool, shape (F,)
        An actuator fault that every member detects (so not blamed on a sensor).
    trays : list of int
        The sensors' trays.
    """

    faults: list[str]
    detect: Array
    isolable: NDArray[np.bool_]
    not_sensor: NDArray[np.bool_]
    trays: list[int]

    def __str__(self) -> str:
        head = "| fault | main | " + " | ".join(f"without tray {t}" for t in self.trays) + " | isolable |"
        rule = "|---|" + "---:|" * (1 + len(self.trays)) + "---|"
        rows = [head, rule]
        for f, det, iso, ns in zip(self.faults, self.detect, self.isolable, self.not_sensor, strict=True):
            cells = " | ".join("-" if not np.isfinite(v) else f"{v:.2f}" for v in det)
            what = "yes" if iso else ("not a sensor fault" if ns else "no")
            rows.append(f"| {f} | {cells} | {what} |")
        return "\n".join(rows)


def diagnosability(
    bank: ObserverBank,
    *,
    bias: float = 0.5,
    actuator: float = -0.03,
    window: int = 10,
    false_alarm: float = 1e-3,
    power: float = 0.5,
) -> Diagnosability:
    """Which faults the bank detects and isolates, before any run (see the module docstring).

    Parameters
    ----------
    bank : ObserverBank
        The bank (its main observer's region centre is the operating point).
    bias : float
        Size of the sensor offsets (the sensors' unit).
    actuator : float
        Relative error of the reflux and the boilup.
    window, false_alarm
        As in :func:`puio.diagnose`.
    power : float
        Detection probability per window above which an observer counts as detecting a fault.

    Returns
    -------
    Diagnosability
        ``str()`` of it is a markdown table.
    """
    if not isinstance(bank, ObserverBank):
        raise ArgumentError(f"`bank` must be a puio.ObserverBank, got {type(bank).__name__}")
    b, da = real("bias", bias), real("actuator", actuator)
    w = integer("window", window, minimum=2, maximum=MAX_WINDOW)
    alpha = real("false_alarm", false_alarm)
    if not 0 < alpha < 1:
        raise ArgumentError(f"`false_alarm` must be a probability in (0, 1), got {false_alarm!r}")
    main = bank.main
    p = main.n_outputs
    u_mid, d_mid = (np.asarray(v, float) for v in main.region.centre)
    models = bank.models(w)
    offsets: list[tuple[str, Array]] = [
        (f"sensor {i} (tray {t}) {b:+g}", b * np.eye(p)[i]) for i, t in enumerate(main.measured)
    ]
    Gu = input_gain(main, u_mid, d_mid)
    for j, name in enumerate(("L", "V")):
        offsets.append((f"{name} {da:+.0%}", Gu[:, j] * u_mid[j] * da))
    detect = np.full((len(offsets), 1 + p), np.nan)
    for k, obs in enumerate(bank.observers):
        model = models[k]
        if obs is None or model is None:
            continue
        keep = list(range(p)) if k == 0 else [i for i in range(p) if i != k - 1]
        V, S0 = _over_nodes(obs, model.V), _over_nodes(obs, model.S0)
        thr = stats.chi2.ppf(1 - alpha, len(keep))
        for f, (_, off) in enumerate(offsets):
            g = S0 @ off[keep]
            lam = float(g @ np.linalg.solve(V, g))
            detect[f, k] = float(stats.ncx2.sf(thr, len(keep), lam)) if lam > 0 else alpha
    seen = detect > power
    isolable = np.zeros(len(offsets), dtype=bool)
    not_sensor = np.zeros(len(offsets), dtype=bool)
    members = [m is not None for m in bank.members]
    V0, S00 = _over_nodes(main, models[0].V), _over_nodes(main, models[0].S0)  # type: ignore[union-attr]
    thr0 = stats.chi2.ppf(1 - alpha, p)
    for f in range(len(offsets)):
        if f < p:
            others = [j for j in range(p) if j != f and members[j]]
            isolable[f] = members[f] and seen[f, 0] and all(seen[f, 1 + j] for j in others)
        else:
            not_sensor[f] = seen[f, 0] and all(seen[f, 1 + j] for j in range(p) if members[j])
            g = S00 @ offsets[f][1]
            left = min(unexplained(np.column_stack([np.eye(p)[:, i], S00[:, i]]), V0, g)[0] for i in range(p))
            isolable[f] = bool(not_sensor[f] and stats.ncx2.sf(thr0, p, max(left, 0.0)) > power)
    return Diagnosability([n for n, _ in offsets], detect, isolable, not_sensor, list(main.measured))


def _over_nodes(obs: Any, per_node: Array) -> Array:
    """The mean over the schedule's ``(L, V)`` nodes of the model of the gains in use there at the
    middle of ``d`` (``per_node``: ``(J, p, p)``, each node's gains at the middle of ``d``): on a
    schedule along an unknown input, the blend its weights give there, not the far nodes' gains."""
    if obs.scheduler is None or not obs.scheduler.follows_estimate:
        return np.asarray(per_node.mean(axis=0))
    d_mid = np.asarray(obs.region.centre[1], dtype=float)
    states: dict[tuple[float, ...], Array] = {}
    w = []
    for u, _ in obs.nodes:
        key = tuple(np.round(u, 12))
        if key not in states:
            states[key] = obs.column.steady_state(u, d_mid)
        w.append(obs.weights(u, d_mid, states[key]))
    return np.asarray(np.einsum("j,jab->ab", np.mean(w, axis=0), per_node))
