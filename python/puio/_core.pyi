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
