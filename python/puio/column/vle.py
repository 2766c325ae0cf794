"""Vapour–liquid equilibrium models of a binary mixture (light component first).

The equilibrium curve ``y(x)`` and its slope ``dy/dx`` are evaluated in the compiled core; these
classes hold and check the constants.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._util.validate import as_array, positive, real
from ..errors import ArgumentError

__all__ = ["Antoine", "VanLaar", "ConstantVolatility", "ModifiedRaoult", "ethanol_water"]


@dataclass(frozen=True)
class Antoine:
    """Antoine vapour pressure ``log10(Psat) = a - b / (c + T)``.

    Parameters
    ----------
    a, b, c : float
        The constants, in the units of ``units`` (pressure unit, temperature unit).
    units : str
        Description of the units, e.g. ``"mmHg, degC"``. The total pressure of a
        :class:`ModifiedRaoult` model must be in the same pressure unit.

    Examples
    --------
    >>> water = Antoine(8.07131, 1730.63, 233.426)
    >>> round(water.boiling_point(760.0), 2)
    100.0
    """

    a: float
    b: float
    c: float
    units: str = "mmHg, degC"

    def __post_init__(self) -> None:
        for name in ("a", "b", "c"):
            object.__setattr__(self, name, real(name, getattr(self, name)))
        if not isinstance(self.units, str):
            raise ArgumentError(f"`units` must be a string, got {type(self.units).__name__}")

    def psat(self, temperature: ArrayLike) -> NDArray[np.float64]:
        """Vapour pressure at ``temperature``.

        Parameters
        ----------
        temperature : array_like
            In the temperature unit of ``units``.
        """
        t = as_array("temperature", temperature, allow_empty=True)
        return 10.0 ** (self.a - self.b / (self.c + t))

    def boiling_point(self, pressure: float) -> float:
        """Temperature at which the vapour pressure equals ``pressure``.

        Parameters
        ----------
        pressure : float
            In the pressure unit of ``units``.
        """
        return float(self.b / (self.a - np.log10(positive("pressure", pressure))) - self.c)


@dataclass(frozen=True)
class VanLaar:
    """Van Laar activity model of a binary liquid.

    ``ln g1 = a12 (a21 (1-x) / D)^2``, ``ln g2 = a21 (a12 x / D)^2``, ``D = a12 x + a21 (1-x)``.
    (The paper's eq. (26) prints ``(1-x)`` in ``ln g2``; that is a slip.)

    Parameters
    ----------
    a12, a21 : float
        The Van Laar constants (light component = 1); ``VanLaar(0, 0)`` is an ideal liquid.

    Examples
    --------
    >>> lg1, lg2 = VanLaar(1.6798, 0.9227).ln_gamma(0.0)
    >>> round(float(lg1), 4), float(lg2)
    (1.6798, 0.0)
    """

    a12: float
    a21: float

    def __post_init__(self) -> None:
        for name in ("a12", "a21"):
            object.__setattr__(self, name, real(name, getattr(self, name)))

    def ln_gamma(self, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(ln g1, ln g2)`` at liquid fractions ``x``.

        Parameters
        ----------
        x : array_like
            Liquid mole fractions of the light component.
        """
        x = as_array("x", x, allow_empty=True)
        if self.a12 == 0 and self.a21 == 0:
            return np.zeros_like(x), np.zeros_like(x)
        den = self.a12 * x + self.a21 * (1 - x)
        return self.a12 * (self.a21 * (1 - x) / den) ** 2, self.a21 * (self.a12 * x / den) ** 2


#: The compiled equilibrium model (``_core`` is also the attribute name inside the classes).
CompiledVle: TypeAlias = _core.Vle


def _fractions(x: ArrayLike) -> NDArray[np.float64]:
    """``x`` as a 1-D array of mole fractions in [0, 1]."""
    xa = as_array("x", np.atleast_1d(x), ndim=1)
    if np.any((xa < 0) | (xa > 1)):
        raise ArgumentError(f"`x` must hold mole fractions in [0, 1], got min {xa.min()}, max {xa.max()}")
    return xa


class _VleBase:
    _core: _core.Vle

    @property
    def core(self) -> CompiledVle:
        """The compiled equilibrium model of ``puio._core`` (read-only) that a :class:`~puio.Column` is built on."""
        return self._core

    def equilibrium(self, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(y, dy/dx, T)`` at liquid fractions ``x`` in [0, 1] (``T`` is NaN where undefined).

        Parameters
        ----------
        x : array_like
            Liquid mole fractions of the light component, in [0, 1].

        Examples
        --------
        >>> y, k, _ = ConstantVolatility(2.0).equilibrium([0.5])
        >>> round(float(y[0]), 4), round(float(k[0]), 4)
        (0.6667, 0.8889)
        """
        return self._core.eval(_fractions(x))

    def y(self, x: ArrayLike) -> NDArray[np.float64]:
        """Vapour fraction of the light component in equilibrium with liquid ``x``.

        Parameters
        ----------
        x : array_like
            Liquid mole fractions of the light component, in [0, 1].
        """
        return self.equilibrium(x)[0]


class ConstantVolatility(_VleBase):
    """Ideal VLE with constant relative volatility, ``y = alpha x / (1 + (alpha - 1) x)``.

    Parameters
    ----------
    alpha : float
        Relative volatility of the light component, > 1.

    Raises
    ------
    ArgumentError
        If ``alpha`` is not a finite number > 1.

    Examples
    --------
    >>> vle = ConstantVolatility(1.5)
    >>> float(vle.y(0.5)[0])
    0.6
    """

    def __init__(self, alpha: float) -> None:
        a = positive("alpha", alpha)
        if a <= 1:
            raise ArgumentError(f"`alpha` must be a relative volatility > 1, got {alpha!r}")
        self.alpha = a
        self._core = _core.Vle.constant_volatility(a)

    def __repr__(self) -> str:
        return f"ConstantVolatility(alpha={self.alpha!r})"

    def __reduce__(self) -> tuple:  # pickled as its parameters (the compiled core is rebuilt)
        return (ConstantVolatility, (self.alpha,))


class ModifiedRaoult(_VleBase):
    """Modified Raoult's law ``y P = x g1(x) P1sat(T)`` at the bubble point ``T`` of ``x``.

    The bubble point solves ``x g1 P1sat(T) + (1 - x) g2 P2sat(T) = P`` by a safeguarded Newton
    iteration on ``ln`` of the left side (it falls back to bisection, and converges for every
    ``x`` in [0, 1], pure components included).

    Parameters
    ----------
    light, heavy : Antoine
        Vapour pressures of the light and heavy component (same units).
    activity : VanLaar
        Liquid activity model; ``VanLaar(0, 0)`` gives ideal Raoult's law.
    pressure : float
        Total pressure, in the Antoine pressure unit.

    Examples
    --------
    >>> vle = ethanol_water()
    >>> y, dydx, T = vle.equilibrium([0.1])
    >>> 0.4 < float(y[0]) < 0.5 and 80 < float(T[0]) < 90
    True
    """

    def __init__(self, light: Antoine, heavy: Antoine, activity: VanLaar, pressure: float) -> None:
        if not isinstance(light, Antoine) or not isinstance(heavy, Antoine):
            raise ArgumentError("`light` and `heavy` must be puio.Antoine objects")
        if not isinstance(activity, VanLaar):
            raise ArgumentError("`activity` must be a puio.VanLaar object")
        self.light, self.heavy, self.activity = light, heavy, activity
        self.pressure = positive("pressure", pressure)
        self._core = _core.Vle.modified_raoult(
            (light.a, light.b, light.c), (heavy.a, heavy.b, heavy.c), activity.a12, activity.a21, self.pressure
        )

    def __reduce__(self) -> tuple:  # pickled as its parameters (the compiled core is rebuilt)
        return (ModifiedRaoult, (self.light, self.heavy, self.activity, self.pressure))

    def bubble_point(self, x: ArrayLike) -> NDArray[np.float64]:
        """Bubble-point temperature of liquid ``x``.

        Parameters
        ----------
        x : array_like
            Liquid mole fractions of the light component, in [0, 1].
        """
        return self.equilibrium(x)[2]

    def bubble_point_slope(self, x: ArrayLike) -> NDArray[np.float64]:
        """``dT/dx`` of the bubble point at liquid ``x`` (analytic, from the bubble-point equation):
        what a temperature sensor's reading changes by per unit of mole fraction.

        Parameters
        ----------
        x : array_like
            Liquid mole fractions of the light component, in [0, 1].

        Examples
        --------
        >>> vle = ethanol_water()
        >>> bool(vle.bubble_point_slope([0.05])[0] < 0)  # more ethanol boils cooler
        True
        """
        return self._core.temperature_slope(_fractions(x))

    def __repr__(self) -> str:
        return (
            f"ModifiedRaoult(light={self.light!r}, heavy={self.heavy!r}, activity={self.activity!r}, "
            f"pressure={self.pressure!r})"
        )


def ethanol_water(pressure: float = 760.0) -> ModifiedRaoult:
    """Ethanol (light) – water (heavy) at ``pressure`` mmHg (default: 1 atm).

    Constants and their sources:

    * Van Laar ``A12 = 1.6798``, ``A21 = 0.9227`` (ethanol = 1, water = 2): Perry's Chemical
      Engineers' Handbook, 7th ed. (1999), Table 13-? of Van Laar constants, as quoted in the
      puio design notes.
    * Antoine, ``log10(P/mmHg) = A - B / (C + T/degC)``: ethanol ``A = 8.20417, B = 1642.89,
      C = 230.300`` (fitted for -57..80 degC); water ``A = 8.07131, B = 1730.63, C = 233.426``
      (fitted for 1..100 degC). Both are the widely tabulated Dortmund Data Bank fits (e.g. the
      example table of the Wikipedia article "Antoine equation"). They reproduce the normal
      boiling points 78.3 degC and 100.0 degC; the column works between those temperatures, a
      little above the ethanol fit's range.

    The Van Laar fit predicts the ethanol–water azeotrope near x = 0.89 at 1 atm.

    Parameters
    ----------
    pressure : float
        Total pressure in mmHg.

    Examples
    --------
    >>> vle = ethanol_water()
    >>> round(float(vle.bubble_point([1.0])[0]), 1)
    78.3
    """
    return ModifiedRaoult(
        light=Antoine(8.20417, 1642.89, 230.300),
        heavy=Antoine(8.07131, 1730.63, 233.426),
        activity=VanLaar(1.6798, 0.9227),
        pressure=pressure,
    )
