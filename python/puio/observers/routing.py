"""How a design front routes its keyword arguments: to the function of the chosen method (each
takes only its own parameters), refusing an option that function does not take with an error that
names the option, the method, and the methods that do take it."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from ..errors import ArgumentError

__all__ = ["chosen", "keywords", "route"]

T = TypeVar("T")


def keywords(func: Callable[..., Any]) -> set[str]:
    """The keyword parameters of ``func`` (after its first, the model).

    Parameters
    ----------
    func : callable
        A design function.

    Returns
    -------
    set of str
    """
    params = list(inspect.signature(func).parameters.values())[1:]
    return {p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}


def chosen(methods: Mapping[str, T], method: Any) -> T:
    """The entry of ``methods`` named ``method`` (an error naming ``method`` otherwise).

    Parameters
    ----------
    methods : mapping of str to object
        The table of designs.
    method : str
        The method asked for.

    Returns
    -------
    object
        ``methods[method]``.
    """
    if not isinstance(method, str) or method not in methods:
        raise ArgumentError(f"`method` must be one of {', '.join(map(repr, methods))}, got {method!r:.80}")
    return methods[method]


def route(designs: Mapping[str, Callable[..., T]], label: str, model: Any, options: Mapping[str, Any]) -> T:
    """Calls ``designs[label](model, **options)`` when that design takes every option.

    Parameters
    ----------
    designs : mapping of str to callable
        Every design of the front, by the label the errors show (``"method='lmi'"``).
    label : str
        The one chosen.
    model : object
        The design model (the first argument of every design).
    options : mapping of str to object
        The keyword arguments.

    Returns
    -------
    object
        What the design returns.

    Raises
    ------
    ArgumentError
        For an option the chosen design does not take, naming the option, the method, and the
        methods that take it.
    """
    func = designs[label]
    takes = keywords(func)
    for name in options:
        if name not in takes:
            others = [other for other, f in designs.items() if other != label and name in keywords(f)]
            hint = f"; {' and '.join(others)} take{'s' if len(others) == 1 else ''} it" if others else ""
            raise ArgumentError(f"`{name}` is not an option of {label} ({func.__name__}){hint}")
    return func(model, **options)
