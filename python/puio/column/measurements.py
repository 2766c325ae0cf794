"""Checks of a sensor layout: the measured trays and what they read (used by the reduced column
and the observers)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from .._util.validate import integer_like
from ..errors import ArgumentError

__all__ = ["OUTPUTS", "check_output", "tray_list"]

#: What a sensor reads: the tray's light-component mole fraction, or its bubble-point temperature.
OUTPUTS = ("composition", "temperature")


def check_output(output: Any, vle: Any) -> str:
    """``output`` validated against the VLE (temperatures need a bubble point)."""
    if output not in OUTPUTS:
        raise ArgumentError(f"`output` must be 'composition' or 'temperature', got {output!r}")
    if output == "temperature" and not hasattr(vle, "bubble_point"):
        raise ArgumentError(
            "`output='temperature'` needs a VLE with a bubble-point temperature (puio.ModifiedRaoult, e.g. "
            f"puio.ethanol_water()); the column's {type(vle).__name__} has none"
        )
    return str(output)


def tray_list(name: str, trays: Sequence[int], n: int) -> list[int]:
    """Distinct tray numbers in 1..n (integers, or floats that are integers; not bools or strings)."""
    if isinstance(trays, (str, bytes)) or not isinstance(trays, Iterable):
        raise ArgumentError(f"`{name}` must be a sequence of tray numbers (integers from 1), got {trays!r:.80}")
    values = list(trays)
    out = [integer_like(name, m) for m in values]
    if not out or any(m < 1 or m > n for m in out) or len(set(out)) != len(out):
        raise ArgumentError(f"`{name}` must be distinct trays in 1..{n}, got {values}")
    return out
