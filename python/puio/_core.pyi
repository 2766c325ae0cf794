"""Type stubs of the compiled core ``puio._core`` (see rust/src/python.rs)."""

import numpy as np
from numpy.typing import NDArray

__version__: str

_F = NDArray[np.float64]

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

class Column:
    def __init__(self, trays: int, feed: int, holdup: _F, vle: Vle) -> None: ...
    def rhs(self, x: _F, u: _F, d: _F) -> _F: ...
    def balances(self, x: _F, u: _F, d: _F) -> tuple[_F, _F, _F, _F]: ...
    def balance_jacobians(self, x: _F, u: _F, d: _F) -> tuple[_F, _F, _F]: ...
    def integrate(self, x0: _F, t0: float, dt: float, n_steps: int, record_every: int, u: _F, d: _F) -> _F: ...
    @staticmethod
    def _panic_for_test() -> None: ...

class ReducedColumn:
    def __init__(self, column: Column, e: _F) -> None: ...
    def solve_algebraic(self, x: _F, u: _F, d: _F) -> _F: ...
    def integrate(self, x0: _F, t0: float, dt: float, n_steps: int, record_every: int, u: _F, d: _F) -> _F: ...

class Scheduler:
    def __init__(
        self,
        axes: list[list[float]],
        vertex_of_grid: list[int],
        signals: list[tuple[str, int]],
        offset: list[float],
    ) -> None: ...
    @staticmethod
    def single() -> Scheduler: ...
    def weights(self, u: _F, y: _F) -> _F: ...

class Observer:
    def __init__(self, n: _F, g: _F, l: _F, h: _F, phi: _F, uk: _F, c: _F, m: _F, scheduler: Scheduler) -> None: ...
    def rhs(self, w: _F, s: _F, u: _F, y: _F) -> _F: ...

class DescriptorPlant:
    def __init__(self, at: _F, bt: _F, rt: _F, kt: _F, sr: _F, v: _F, scheduler: Scheduler) -> None: ...

def simulate(
    plant: Column | ReducedColumn | DescriptorPlant,
    c: _F,
    observer: Observer | None,
    x0: _F,
    s0: _F,
    u: _F,
    d: _F,
    noise: _F | None,
    dt: float,
    n_steps: int,
    record_every: int,
    held: bool,
) -> _F: ...
def estimate(observer: Observer, s0: _F, u: _F, y: _F, dt: float, n_steps: int, record_every: int) -> _F: ...
