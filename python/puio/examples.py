"""Built-in examples: the paper's section IV four-vertex LPV descriptor model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .polytopic import MultilinearScheduler, PolytopicSystem

__all__ = [
    "paper",
    "PAPER_VERTICES_LV",
    "PAPER_CENTRE_LV",
    "PaperPulse",
    "PAPER_PULSE",
    "PaperScenario",
    "PAPER_SCENARIO",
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


def paper() -> PolytopicSystem:
    """The paper's four-vertex LPV descriptor model of a 5-tray ethanol–water column.

    The matrices are exactly as printed in section IV. The model is in deviation variables
    around the centre of the (L, V) box whose corners are the vertices, so ``u`` is the
    deviation of (L, V) from :data:`PAPER_CENTRE_LV` and the bilinear scheduler runs on
    ``rho = centre + u``. The affine terms are zero (the paper gives none).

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
    return PolytopicSystem(_E, _C, _A, _B, _R, scheduler=sched)
