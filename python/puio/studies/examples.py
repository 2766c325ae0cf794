"""Built-in examples: the paper's section IV four-vertex LPV descriptor model, the nonlinear
5-tray ethanol–water column behind its matrices (decoded from them), and a 41-tray ethanol–water
column at a well-separated operating point as a plant would run it (and at the pinched point the
guide used before)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..column.model import Column
from ..column.operating_point import OperatingPoint, operating_point, operating_point_at
from ..column.vle import Antoine, ModifiedRaoult, VanLaar, ethanol_water
from ..errors import ArgumentError
from ..systems.polytopic import MultilinearScheduler, PolytopicSystem

__all__ = [
    "paper",
    "paper_absolute",
    "paper_column",
    "paper_points",
    "PAPER_HOLDUPS",
    "PAPER_PRESSURE",
    "PAPER_B4_PRINTED",
    "PAPER_VERTICES_LV",
    "PAPER_CENTRE_LV",
    "PaperPulse",
    "PAPER_PULSE",
    "PaperScenario",
    "PAPER_SCENARIO",
    "ColumnPreset",
    "ethanol_water_column",
    "pinched_ethanol_water_column",
]

# Section IV of the paper, transcribed as printed. State x = (x1 condenser, x2, x3 feed, x4, x5
# reboiler); x2, x4 are algebraic (zero rows of E). u = (L, V), d = (F, zF).
_E = np.diag([0.073, 0.0, 0.69, 0.0, 189.4])
_C = np.array([[0, 1, 0, 0, 0], [0, 0, 0, 1, 0]], dtype=float)

_A = np.array(
    [
        [
            [-1.9354, 2.2216, 0, 0, 0],
            [0.9468, -3.1684, 2.4797, 0, 0],
            [0, 0.9468, -4.4265, 2.7913, 0],
            [0, 0, 1.9468, -4.7381, 4.2455],
            [0, 0, 0, 1.9468, -4.2569],
        ],
        [
            [-1.5668, 1.7686, 0, 0, 0],
            [0.9468, -2.7154, 1.9655, 0, 0],
            [0, 0.9468, -3.9123, 2.1737, 0],
            [0, 0, 1.9468, -4.1205, 3.4688],
            [0, 0, 0, 1.9468, -3.8488],
        ],
        [
            [-1.5668, 1.7225, 0, 0, 0],
            [1.3154, -3.0379, 1.8830, 0, 0],
            [0, 1.3154, -4.1984, 2.0484, 0],
            [0, 0, 2.3154, -4.3638, 3.4532],
            [0, 0, 0, 2.3154, -4.2018],
        ],
        [
            [-1.9354, 2.1583, 0, 0, 0],
            [1.3154, -3.4737, 2.3722, 0, 0],
            [0, 1.3154, -4.6876, 2.6292, 0],
            [0, 0, 2.3154, -4.9446, 4.2669],
            [0, 0, 0, 2.3154, -4.6469],
        ],
    ]
)

_B = np.array(
    [
        [[0, 0], [0.0903, -0.0442], [0.0980, -0.0261], [0.0753, -0.0757], [0.1842, -0.3018]],
        [[0, 0], [0.0812, -0.0491], [0.1023, -0.0247], [0.0684, -0.0850], [0.2100, -0.3032]],
        [[0, 0], [0.0663, -0.0557], [0.1032, -0.0266], [0.0659, -0.0974], [0.2468, -0.3025]],
        [[0, 0], [0.0745, -0.0506], [0.0996, -0.0280], [0.0740, -0.0986], [0.2217, -0.3026]],
    ]
)

_R = np.array(
    [
        [[0, 0], [0, 0], [-0.0424, 1], [0.0753, 0], [0.1842, 0]],
        [[0, 0], [0, 0], [-0.0582, 1], [0.0684, 0], [0.2100, 0]],
        [[0, 0], [0, 0], [-0.0940, 1], [0.0659, 0], [0.2468, 0]],
        [[0, 0], [0, 0], [-0.0769, 1], [0.0740, 0], [0.2217, 0]],
    ]
)

#: B4[4, 2] (1-based: vertex 4, row 4, column V) as the paper prints it. It is ``y5 - y4`` at the
#: vertex's point; the printed value makes ``y4 / x4`` disagree with ``K4 = A4[4, 5] / V`` by 0.02
#: (the other entries of vertex 4 agree to 1e-4), and -0.0886 makes vertex 4 consistent with all
#: its other entries: a misprint (one digit). :func:`paper` keeps the printed value unless
#: ``corrected=True``; :func:`paper_points` decodes with the corrected one.
PAPER_B4_PRINTED = -0.0986
_B4_CORRECTED = -0.0886
_B_CORRECTED = _B.copy()
_B_CORRECTED[3, 3, 1] = _B4_CORRECTED

#: (L, V) of each vertex, read off the printed A_i (A_i[0, 0] = -V, A_i[1, 0] = L).
PAPER_VERTICES_LV = np.array([[0.9468, 1.9354], [0.9468, 1.5668], [1.3154, 1.5668], [1.3154, 1.9354]])
#: Centre of the (L, V) box: the origin of the deviation variables of :func:`paper`.
PAPER_CENTRE_LV = PAPER_VERTICES_LV.mean(axis=0)
_CENTRE = tuple(float(c) for c in PAPER_CENTRE_LV)


@dataclass(frozen=True)
class PaperPulse:
    """The paper's unknown input: a pulse of ``magnitude`` on ``start <= t <= end`` (min).

    Parameters
    ----------
    magnitude : float
        Height of the pulse (kmol/min in the feed flow).
    start, end : float
        Where it is on (min).
    """

    magnitude: float = 0.08
    start: float = 120.0
    end: float = 140.0

    def __call__(self, t: float) -> float:
        return self.magnitude if self.start <= t <= self.end else 0.0


PAPER_PULSE = PaperPulse()


@dataclass(frozen=True)
class PaperScenario:
    """The operating-point programme of the reproduction (paper's Fig. 2; the paper does not print
    its input signals): absolute ``(L, V)`` in kmol/min, moved by 5-minute ramps between levels
    that visit every corner region of the vertex box, over ``t_end`` = 300 min.

    Call :meth:`absolute` for ``(L, V)`` at ``t`` and :meth:`deviation` for the input of
    :func:`paper` (deviations from :data:`PAPER_CENTRE_LV`).

    Parameters
    ----------
    times : tuple of float
        Start of each ramp to the next level (min; the first is 0).
    levels : tuple of (float, float)
        The ``(L, V)`` levels, one per entry of ``times``.
    ramp : float
        Duration of each ramp (min).
    t_end : float
        Length of the scenario (min).
    """

    times: tuple[float, ...] = (0.0, 50.0, 100.0, 170.0, 230.0)
    levels: tuple[tuple[float, float], ...] = ((1.00, 1.70), (1.25, 1.70), (1.25, 1.88), (1.00, 1.88), (1.13, 1.75))
    ramp: float = 5.0
    t_end: float = 300.0

    def absolute(self, t: float) -> np.ndarray:
        """``(L, V)`` at time ``t`` (min).

        Parameters
        ----------
        t : float
            Time (min).
        """
        L, V = self.levels[0]
        for t0, prev, nxt in zip(self.times[1:], self.levels[:-1], self.levels[1:], strict=True):
            if t > t0:  # plain floats: this is sampled once per step
                frac = min((t - t0) / self.ramp, 1.0)
                L += frac * (nxt[0] - prev[0])
                V += frac * (nxt[1] - prev[1])
        return np.array((L, V))

    def deviation(self, t: float) -> np.ndarray:
        """``(L, V)`` at ``t`` minus :data:`PAPER_CENTRE_LV` (the input of :func:`paper`).

        Parameters
        ----------
        t : float
            Time (min).
        """
        L, V = self.absolute(t)
        return np.array((L - _CENTRE[0], V - _CENTRE[1]))


PAPER_SCENARIO = PaperScenario()


def paper(*, corrected: bool = False) -> PolytopicSystem:
    """The paper's four-vertex LPV descriptor model of a 5-tray ethanol–water column.

    The matrices are exactly as printed in section IV (with ``corrected=True``, B4[4, 2] is
    -0.0886 instead of the misprinted -0.0986, see :data:`PAPER_B4_PRINTED`). The model is in deviation variables
    around the centre of the (L, V) box whose corners are the vertices, so ``u`` is the
    deviation of (L, V) from :data:`PAPER_CENTRE_LV` and the bilinear scheduler runs on
    ``rho = centre + u``. The affine terms are zero (the paper gives none).

    Parameters
    ----------
    corrected : bool
        Use the corrected entry B4[4, 2] = -0.0886.

    Returns
    -------
    PolytopicSystem

    Examples
    --------
    >>> sys = paper()
    >>> sys.weights(u=[0.0, 0.0]).round(3).tolist()
    [0.25, 0.25, 0.25, 0.25]
    >>> sys.weights(u=PAPER_VERTICES_LV[2] - PAPER_CENTRE_LV).round(3).tolist()
    [0.0, 0.0, 1.0, 0.0]
    """
    sched = MultilinearScheduler(PAPER_VERTICES_LV, signals=[("u", 0), ("u", 1)], offset=PAPER_CENTRE_LV)
    return PolytopicSystem(_E, _C, _A, _B_CORRECTED if corrected else _B, _R, scheduler=sched)


# --- the nonlinear column behind the printed matrices --------------------------------------------

#: Tray holdups (kmol) of :func:`paper_column`, condenser first. The paper gives only the
#: aggregated ``E = diag(0.073, 0, 0.69, 0, 189.4)`` of its reduced model (29); puio's reduction
#: gives each tray's holdup to the nearest dynamic tray (half each on a tie), so trays 2 and 4
#: (0.046 kmol each, a choice: the paper does not give them) pass half their holdup to their
#: neighbours and ``paper_column().reduce().E`` is the paper's ``E`` exactly.
PAPER_HOLDUPS = (0.05, 0.046, 0.644, 0.046, 189.377)

#: Column pressure (mmHg) of :func:`paper_column`, fitted by puio: the pressure that makes the
#: K-value form of the column at the four decoded points closest to the printed A_i (least
#: largest entry difference, 0.0127; at 760 mmHg it is 0.062). The paper does not state its
#: pressure.
PAPER_PRESSURE = 1670.0


def _decode_vertex(A: np.ndarray, B: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, u, d)`` of one printed vertex, read off its entries (docs/paper.md, "The paper decoded").

    ``A[0, 0] = -V``, ``A[1, 0] = L``, ``A[3, 2] = L + F``; ``K_p = A[p-1, p] / V``; the B column of
    V holds ``y_{p+1} - y_p`` and ``x5 - y5``, the column of L ``x_{p-1} - x_p``, and
    ``R[2, 0] = zF - x3``. So ``x5 = -B[4, 1] / (K5 - 1)``, then up the column.
    """
    V, L = -A[0, 0], A[1, 0]
    F = A[3, 2] - L
    K5 = A[3, 4] / V
    x = np.zeros(5)
    x[4] = -B[4, 1] / (K5 - 1.0)
    for p in (3, 2, 1, 0):  # x_p = x_{p+1} + (x_p - x_{p+1}), the L column of B one row down
        x[p] = x[p + 1] + B[p + 1, 0]
    zF = x[2] + R[2, 0]
    return x, np.array([L, V]), np.array([F, zF])


def paper_points() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The four operating points ``(x, u, d)`` at which the paper formed its vertex matrices,
    decoded from the printed entries (B4[4, 2] corrected, :data:`PAPER_B4_PRINTED`).

    They have ``F = 1``, ``zF = 0.470``, the reboiler at ``x5 = 0.25`` and ``(L, V)`` at the corners
    of the box ``{0.9468, 1.3154} x {1.5668, 1.9354}``; they are not steady states of the column
    (the reboiler balance is off by up to 0.23 kmol/min). The paper's ``A_i`` are the K-value form
    of its eq. (29) there (:meth:`puio.ReducedColumn.kvalue_form`), not Jacobians.

    Returns
    -------
    list of (ndarray, ndarray, ndarray)
        Per vertex, in the order of :func:`paper`: ``x`` (5 tray fractions, condenser first),
        ``u = (L, V)``, ``d = (F, zF)``.

    Examples
    --------
    >>> x, u, d = paper_points()[0]
    >>> x.round(4).tolist(), u.tolist(), d.round(3).tolist()
    ([0.7006, 0.6103, 0.5123, 0.437, 0.2528], [0.9468, 1.9354], [1.0, 0.47])
    """
    return [_decode_vertex(_A[i], _B_CORRECTED[i], _R[i]) for i in range(_A.shape[0])]


def paper_column() -> Column:
    """The nonlinear 5-tray ethanol–water column behind the paper's matrices (eq. (27)/(28)).

    Feed on tray 3, holdups :data:`PAPER_HOLDUPS` (aggregated by :meth:`Column.reduce` into the
    paper's ``E``), VLE modified Raoult with Van Laar activity (eq. (25)/(26)):

    * Van Laar ``A12 = 1.6798``, ``A21 = 0.9227``: Perry's Chemical Engineers' Handbook (1999), the
      source the paper names (as in :func:`puio.ethanol_water`);
    * Antoine constants of ethanol and water: the Dortmund Data Bank fits of
      :func:`puio.ethanol_water` (mmHg, degC); the column runs at 100-120 degC, above their fitted
      ranges (to 80 and 100 degC);
    * pressure :data:`PAPER_PRESSURE` = 1670 mmHg: **fitted** by puio to the decoded points
      (:func:`paper_points`): the K-value form of this column there reproduces the printed ``A_i``
      within 0.013, ``B_i`` and ``R_i`` within 0.005 (at 760 mmHg: 0.062 and 0.008).

    Returns
    -------
    Column

    Examples
    --------
    >>> col = paper_column()
    >>> np.diag(col.reduce().E).round(3).tolist()
    [0.073, 0.0, 0.69, 0.0, 189.4]
    >>> red = col.reduce()
    >>> x, u, d = paper_points()[0]
    >>> A, B, R = red.kvalue_form(x, u, d)
    >>> bool(np.abs(A - paper().A[0]).max() < 0.05)
    True
    """
    vle = ModifiedRaoult(
        light=Antoine(8.20417, 1642.89, 230.300),
        heavy=Antoine(8.07131, 1730.63, 233.426),
        activity=VanLaar(1.6798, 0.9227),
        pressure=PAPER_PRESSURE,
    )
    return Column(5, 3, list(PAPER_HOLDUPS), vle)


def paper_absolute() -> PolytopicSystem:
    """The paper's LPV model in absolute variables, ready to run beside :func:`paper_column`.

    The printed matrices (B4[4, 2] corrected), each vertex made exact at its decoded point
    ``(x_i, u_i, d_i)`` (:func:`paper_points`) by the affine term
    ``offset_i = g(x_i, u_i, d_i) - A_i x_i - B_i u_i - R_i d_i`` (``g`` the balances of
    :func:`paper_column`), so that ``E x' = A_i (x - x_i) + B_i (u - u_i) + R_i (d - d_i) + g_i``;
    the bilinear scheduler runs on the absolute ``(L, V)``. The observer LMIs see the same
    ``A_i``, ``R_i``, ``E``, ``C`` as in :func:`paper`, so the same design gives the same gains.

    Returns
    -------
    PolytopicSystem

    Examples
    --------
    >>> sys = paper_absolute()
    >>> sys.weights(u=PAPER_VERTICES_LV[1]).round(3).tolist()
    [0.0, 1.0, 0.0, 0.0]
    """
    col = paper_column()
    offs = []
    for i, (x, u, d) in enumerate(paper_points()):
        offs.append(col.balances(x, u, d) - _A[i] @ x - _B_CORRECTED[i] @ u - _R[i] @ d)
    sched = MultilinearScheduler(PAPER_VERTICES_LV, signals=[("u", 0), ("u", 1)])
    return PolytopicSystem(_E, _C, _A, _B_CORRECTED, _R, offset=np.array(offs), scheduler=sched)


# --- a column as plants run it -------------------------------------------------------------------


@dataclass(frozen=True)
class ColumnPreset:
    """A column with the operating point it runs at and the split of its feed into measured and
    unknown inputs.

    Attributes
    ----------
    column : Column
        The column.
    u : ndarray, shape (2,)
        ``(L, V)`` (kmol/min).
    d : ndarray, shape (2,)
        ``(F, zF)``.
    x : ndarray, shape (N,)
        The steady state at ``(u, d)``.
    point : OperatingPoint
        The steady state with its products (``xD``, ``xB``, ``D``, ``B``, reflux ratio).
    measured_inputs : tuple of str
        The inputs of ``d`` a plant measures (a flowmeter on the feed: ``("F",)``).
    unknown_inputs : tuple of str
        The inputs left to estimate (``("zF",)``).
    """

    column: Column
    u: np.ndarray
    d: np.ndarray
    x: np.ndarray
    point: OperatingPoint
    measured_inputs: tuple[str, ...] = ("F",)
    unknown_inputs: tuple[str, ...] = ("zF",)

    def __repr__(self) -> str:
        p = self.point
        return (
            f"ColumnPreset({self.column.trays} trays, L={p.u[0]:.5g}, V={p.u[1]:.5g}, F={p.d[0]:g}, zF={p.d[1]:g}, "
            f"xD={p.xD:.4g}, xB={p.xB:.3g}, measured={self.measured_inputs}, unknown={self.unknown_inputs})"
        )


def ethanol_water_column(
    *,
    trays: int = 41,
    feed_tray: int | None = None,
    holdup: float = 0.5,
    F: float = 1.0,
    zF: float = 0.2,
    xD: float = 0.84,
    xB: float = 0.002,
    V: float | None = 0.75,
) -> ColumnPreset:
    """A well-separated ethanol–water column (1 atm) as a plant runs it: a feed of ``F`` = 1 kmol/min at
    ``zF`` = 0.2, product specifications ``xD`` >= 0.84 (the mixture's azeotrope is at 0.915) and
    ``xB`` <= 0.002, the feed flow measured and its composition the unknown
    (:attr:`ColumnPreset.unknown_inputs`).

    The distillate ``D = F (zF - xB) / (xD - xB)`` closes the material balance of the specifications;
    the boil-up ``V`` = 0.75 (``L = V - D``) gives them with a margin: ``xD`` = 0.8465 (all the
    ethanol fed goes up), ``xB`` about 2e-16, a temperature front from 79.8 to 99.8 degC on trays 19
    to 25. With ``V=None`` the column runs at the least boil-up that meets both specifications
    exactly (:meth:`Column.operating_point`: ``V`` = 0.690), where the stripping section pinches
    (trays 21–35 at 82.05 degC).

    Parameters
    ----------
    trays : int
        Trays, condenser and reboiler included.
    feed_tray : int, optional
        Feed tray (default: the middle one, ``trays // 2 + 1``).
    holdup : float
        Liquid holdup of every tray (kmol).
    F, zF : float
        The feed (kmol/min) and its ethanol fraction.
    xD, xB : float
        Ethanol fractions the distillate must reach and the bottoms must not exceed.
    V : float or None
        The boil-up (kmol/min), or None for the least one that meets ``xD`` and ``xB``.

    Returns
    -------
    ColumnPreset

    Raises
    ------
    ArgumentError
        A ``V`` at which the column misses a specification (the message gives the least ``V``).

    Examples
    --------
    >>> plant = ethanol_water_column()
    >>> plant.u.round(4).tolist(), round(plant.point.xD, 4), plant.point.xB < 1e-12
    ([0.5137, 0.75], 0.8465, True)
    >>> at_spec = ethanol_water_column(V=None)
    >>> round(float(at_spec.point.u[1]), 4), round(at_spec.point.xD, 4), round(at_spec.point.xB, 4)
    (0.6903, 0.84, 0.002)
    """
    col = Column(trays, trays // 2 + 1 if feed_tray is None else feed_tray, holdup, ethanol_water())
    if V is None:
        op = operating_point(col, d=[F, zF], xD=xD, xB=xB)
    else:
        D = F * (zF - xB) / (xD - xB)
        op = operating_point_at(col, [V - D, V], [F, zF])
        if op.xD < xD or op.xB > xB:
            least = operating_point(col, d=[F, zF], xD=xD, xB=xB).u[1]
            raise ArgumentError(
                f"`V` = {V}: the column gives xD = {op.xD:.4g}, xB = {op.xB:.3g}, short of xD >= {xD}, xB <= {xB}; "
                f"the least boil-up that meets both is V = {least:.4g}"
            )
    return ColumnPreset(column=col, u=op.u, d=op.d, x=op.x, point=op)


def pinched_ethanol_water_column() -> ColumnPreset:
    """The 41-tray ethanol–water column at ``(L, V) = (2.7, 3.2)``, ``(F, zF) = (1, 0.5)``: a
    **pinched** operating point, kept for the results obtained on it.

    It copies the flows of the 41-tray constant-volatility benchmark column onto ethanol–water. With
    ``D = V - L = 0.5`` and the distillate capped below the azeotrope (``xD`` about 0.87), the
    material balance forces ``xB`` about 0.12: trays 21–33 sit in a pinch at ``x`` = 0.642 and
    79.03 degC, with near-identical steady-state gains from ``(F, zF)``, so that a layout by
    ``sigma_min`` puts several sensors on one location. A plant would not run there: see
    :func:`ethanol_water_column`. Both ``F`` and ``zF`` are treated as unknown.

    Returns
    -------
    ColumnPreset

    Examples
    --------
    >>> old = pinched_ethanol_water_column()
    >>> old.u.tolist(), old.d.tolist(), round(old.point.D, 3)
    ([2.7, 3.2], [1.0, 0.5], 0.5)
    """
    col = Column(41, 21, 0.5, ethanol_water())
    op = operating_point_at(col, [2.7, 3.2], [1.0, 0.5])
    return ColumnPreset(column=col, u=op.u, d=op.d, x=op.x, point=op, measured_inputs=(), unknown_inputs=("F", "zF"))
