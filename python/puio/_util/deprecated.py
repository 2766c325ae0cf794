"""Deprecated names kept for one release: old keywords and attributes that still work, with a
``DeprecationWarning`` that names the replacement."""

from __future__ import annotations

import warnings
from typing import Any

from ..errors import ArgumentError

__all__ = ["renamed_keyword", "warn_renamed"]


def warn_renamed(old: str, new: str, *, stacklevel: int = 3) -> None:
    """Warns that ``old`` is deprecated in favour of ``new`` (``stacklevel`` 3: the caller of the
    function that calls this)."""
    warnings.warn(
        f"{old} is deprecated and will be removed in a future release; use {new}",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def renamed_keyword(where: str, old: str, new: str, old_value: Any, new_value: Any) -> Any:
    """The value of the keyword ``new`` of ``where``, taken from the deprecated keyword ``old``
    (with a ``DeprecationWarning``) when only that one was passed.

    Raises
    ------
    ArgumentError
        If both were passed.
    """
    if old_value is None:
        return new_value
    if new_value is not None:
        raise ArgumentError(f"`{old}` is the deprecated name of `{new}` in {where}: pass only `{new}`")
    warn_renamed(f"the keyword `{old}` of {where}", f"`{new}`", stacklevel=4)
    return old_value
