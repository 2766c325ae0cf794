"""Type stubs of the compiled core ``puio._core`` (see rust/src/python/)."""

from collections.abc import Callable
from typing import final

import numpy as np
from numpy.typing import NDArray
from typing_extensions import Self

__all__ = [
    "Column",
    "DescriptorPlant",
    "NonlinearObserver",
    "Observer",
    "ReducedColumn",
    "SampledObserver",
    "Scheduler",
    "Vle",
    "__version__",
    "simulate",
    "solve_totals",
]

__version__: str

_F = NDArray[np.float64]

@final
class Vle:
    @staticmethod
    def constant_volatility(alpha: float) -> Vle: ...
    @staticmethod
    def modified_raoult(
        light: tuple[float, float, float],
        heavy: tuple[float, float, float],
        a12: float,
        a21: float,
        pressure: float,
    ) -> Vle: ...
    def eval(self, x: _F) -> tuple[_F, _F, _F]: ...
    def temperature_slope(self, x: _F) -> _F: ...

@final
class Column:
    def __new__(cls, trays: int, feed: int, holdup: _F, vle: Vle) -> Self: ...
    def rhs(self, x: _F, u: _F, d: _F) -> _F: ...
    def balances(self, x: _F, u: _F, d: _F) -> tuple[_F, _F, _F, _F]: ...
    def balance_jacobians(self, x: _F, u: _F, d: _F) -> tuple[_F, _F, _F]: ...
    @staticmethod
    def _panic_for_test() -> None: ...

@final
class ReducedColumn:
    def __new__(cls, column: Column, e: _F) -> Self: ...
    def solve_algebraic(self, x: _F, u: _F, d: _F) -> _F: ...

@final
class Scheduler:
    def __new__(
        cls,
        axes: list[list[float]],
        vertex_of_grid: list[int],
        signals: list[tuple[str, int]],
        offset: list[float],
    ) -> Self: ...
    @staticmethod
    def single() -> Scheduler: ...
    def weights(self, u: _F, y: _F, d: _F) -> _F: ...

@final
class Observer:
    def __new__(cls, n: _F, g: _F, l: _F, h: _F, phi: _F, u_offset: _F, c: _F, m: _F, scheduler: Scheduler) -> Self: ...
    def rhs(self, w: _F, s: _F, u: _F, y: _F) -> _F: ...

@final
class NonlinearObserver:
    def __new__(
        cls,
        column: Column,
        u: _F,
        m: _F,
        k: _F,
        phi: _F,
        c: _F,
        scheduler: Scheduler,
        d_lo: _F,
        d_hi: _F,
        reduced: ReducedColumn | None = None,
        temperature: bool = False,
        measured_inputs: list[int] = ...,
        profile: tuple[int, _F] | None = None,
    ) -> Self: ...

@final
class DescriptorPlant:
    def __new__(cls, at: _F, bt: _F, rt: _F, offset_t: _F, sr: _F, v: _F, scheduler: Scheduler) -> Self: ...

@final
class SampledObserver:
    """The sampled-data observer on its samples (behind ``estimate`` and ``OnlineEstimator``)."""

    def __new__(
        cls,
        observer: Observer | NonlinearObserver,
        t0: float,
        u0: _F,
        y0: _F,
        dhat0: _F,
        step_bound: float,
        z0: _F | None = None,
        xhat0: _F | None = None,
        substeps: int | None = None,
        mask: tuple[_F, bool, Column] | None = None,
    ) -> Self: ...
    @property
    def time(self) -> float: ...
    @property
    def record_dim(self) -> int: ...
    def record(self) -> _F: ...
    def run(
        self, t: _F, u: _F, y: _F, progress_every: int = 0, progress: Callable[[int], object] | None = None
    ) -> _F: ...
    def state(self) -> tuple[float, list[float], list[float], list[float], list[float], list[float], float, int]: ...
    def restore(
        self,
        t: float,
        s: list[float],
        u: list[float],
        y: list[float],
        y_last: list[float],
        masked: list[float],
        scale: float,
        steps: int,
    ) -> None: ...

def simulate(
    plant: Column | ReducedColumn | DescriptorPlant,
    c: _F,
    observer: Observer | NonlinearObserver | None,
    x0: _F,
    u: _F,
    d: _F,
    noise: _F | None,
    dt: float,
    n_steps: int,
    every: int,
    held: bool,
    z0: _F | None = None,
    xhat0: _F | None = None,
    dhat0: _F | None = None,
    progress_every: int = 0,
    progress: Callable[[int], object] | None = None,
    temperature: bool = False,
    observer_u: _F | None = None,
) -> _F: ...
def solve_totals(reset: bool = False) -> tuple[int, int, int]: ...
