"""Argument checks shared by the public API: each names the argument and what was expected.

Numbers are numbers: :func:`real` (scalars) and :func:`as_array` (arrays) accept Python ints and
floats, numpy integer and floating scalars and arrays (float32 is converted to float64), and refuse
booleans, strings, bytes, complex values and objects that are not real numbers, so ``dt=True`` or
``u=['0.0', '0.0']`` is an :class:`~puio.ArgumentError` rather than a number in disguise. A value
too large for a float (``10**400``) is an :class:`~puio.ArgumentError` too, not an ``OverflowError``.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ArgumentError, DimensionError

#: Kinds of numpy dtypes that are real numbers (signed and unsigned integers, floats).
_REAL_KINDS = "iuf"


def _kind_name(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "a boolean"
    if isinstance(value, (str, np.str_)):
        return "a string"
    if isinstance(value, (bytes, np.bytes_)):
        return "bytes"
    if isinstance(value, (complex, np.complexfloating)):
        return "a complex number"
    return f"a {type(value).__name__}"


def _not_real(value: Any) -> bool:
    """Whether a scalar is something puio refuses as a number."""
    if isinstance(value, (bool, np.bool_, str, bytes, np.str_, np.bytes_, complex, np.complexfloating)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in _REAL_KINDS
    return not isinstance(value, (numbers.Real, np.integer, np.floating))


def real(name: str, value: Any, *, finite: bool = True) -> float:
    """``value`` as a Python float: refuses bool, strings, complex and non-numbers; accepts numpy
    scalars (float32 included) and 0-d real arrays; ``10**400`` and (by default) inf/NaN refused."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
        value = value[()]
    if _not_real(value):
        raise ArgumentError(f"`{name}` must be a real number, got {_kind_name(value)} ({value!r:.80})")
    if isinstance(value, (np.float32, np.float16)):
        value = str(value)  # the shortest decimal of the float32: np.float32(0.1) is 0.1, not 0.10000000149
    try:
        v = float(value)
    except OverflowError:
        raise ArgumentError(f"`{name}` is too large for a float (|value| > 1.8e308)") from None
    except (TypeError, ValueError):
        raise ArgumentError(f"`{name}` must be a real number, got {value!r:.80}") from None
    if finite and not np.isfinite(v):
        raise ArgumentError(f"`{name}` must be a finite number, got {v}")
    return v


_REFUSED = (bool, np.bool_, str, bytes, np.str_, np.bytes_, complex, np.complexfloating)


def _scan(name: str, value: Any, depth: int = 0) -> None:
    """Refuses bools, strings and complex values hidden in nested lists/tuples (numpy would turn
    ``[True, 1.0]`` into floats and ``[1j, 1]`` into complex). Looks at the set of element types
    (one pass in C over an object array), so long lists stay cheap."""
    if depth > 64:
        raise ArgumentError(f"`{name}` is nested more than 64 levels deep; arrays have at most 64 dimensions")
    if isinstance(value, np.ndarray) and value.dtype.kind != "O":
        if value.dtype.kind not in _REAL_KINDS:
            raise ArgumentError(f"`{name}` must hold real numbers, got an array of dtype {value.dtype}")
        return
    if not isinstance(value, (list, tuple, np.ndarray)):
        if _not_real(value):
            raise ArgumentError(f"`{name}` must hold real numbers, got {_kind_name(value)} ({value!r:.80})")
        return
    try:
        items = np.array(value, dtype=object).ravel().tolist()
    except ValueError:  # ragged: numpy refuses later; look at the items one by one
        items = list(value)
    for kind in set(map(type, items)):
        if issubclass(kind, (list, tuple, np.ndarray)) or issubclass(kind, _REFUSED) or _not_real_type(kind):
            for v in items:
                if type(v) is kind:
                    _scan(name, v, depth + 1)


def _not_real_type(kind: type) -> bool:
    return not issubclass(kind, (numbers.Real, np.integer, np.floating))


def as_array(
    name: str,
    value: Any,
    *,
    ndim: int | None = None,
    shape: tuple[int | None, ...] | None = None,
    allow_empty: bool = False,
    finite: bool = True,
) -> NDArray[np.float64]:
    """``value`` as a finite (unless ``finite=False``) float64 array of the given number of
    dimensions / shape (real numbers only: bool, string, complex and object arrays of non-numbers
    are refused; float32 and integer arrays are converted; a pandas Series or DataFrame, or an
    xarray DataArray, is taken by its values)."""
    if not isinstance(value, np.ndarray) and type(value).__module__.split(".")[0] in ("pandas", "xarray"):
        to_numpy = getattr(value, "to_numpy", None)
        if callable(to_numpy):
            value = to_numpy()
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "O":
            _scan(name, value.tolist())
        elif value.dtype.kind not in _REAL_KINDS:
            hint = " (take .real if the imaginary part is meant to be dropped)" if value.dtype.kind == "c" else ""
            raise ArgumentError(f"`{name}` must be an array of real numbers, got dtype {value.dtype}{hint}")
    else:
        _scan(name, value)
    try:
        arr = np.array(value, dtype=np.float64)
    except OverflowError:
        raise ArgumentError(f"`{name}` holds a value too large for a float (|value| > 1.8e308)") from None
    except (TypeError, ValueError) as exc:
        raise ArgumentError(f"`{name}` must be an array of real numbers ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise DimensionError(f"`{name}` must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
            dims = ["any" if s is None else str(s) for s in shape]
            want = "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"
            raise DimensionError(f"`{name}` must have shape {want}, got {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise DimensionError(f"`{name}` must not be empty, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ArgumentError(f"`{name}` must be finite; entry {tuple(int(i) for i in bad)} is {arr[tuple(bad)]}")
    return arr


def positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (or >= 0)."""
    v = real(name, value, finite=False)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise ArgumentError(f"`{name}` must be a finite number {'>=' if allow_zero else '>'} 0, got {value!r}")
    return v


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """``value`` as an int within [minimum, maximum] (bool refused; a 0-d integer array accepted)."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu":
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ArgumentError(f"`{name}` must be an integer, got {_kind_name(value)} ({value!r:.80})")
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        lo = "-inf" if minimum is None else minimum
        hi = "inf" if maximum is None else maximum
        shown = str(v) if abs(v) < 10**30 else f"an integer of {len(str(abs(v)))} digits"
        raise ArgumentError(f"`{name}` must be an integer in [{lo}, {hi}], got {shown}")
    return v


def integer_like(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """Like :func:`integer`, also accepting a real number with an integral value (``3.0``)."""
    if not isinstance(value, (bool, np.bool_)) and isinstance(value, (float, np.floating)):
        v = real(name, value)
        if not v.is_integer():
            raise ArgumentError(f"`{name}` must be an integer, got {value!r}")
        value = int(v)
    return integer(name, value, minimum=minimum, maximum=maximum)


def choice(name: str, value: Any, options: Sequence[str]) -> str:
    """``value`` if it is one of the strings ``options``."""
    if not isinstance(value, str) or value not in options:
        want = ", ".join(repr(o) for o in options)
        raise ArgumentError(f"`{name}` must be one of {want}, got {value!r:.80}")
    return value
