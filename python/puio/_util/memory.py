"""Memory estimates before allocating: a request whose dense arrays would not fit is refused with
an :class:`~puio.errors.ArgumentError` that says how much it needs and what to do, instead of
aborting the interpreter ("memory allocation of ... bytes failed") or waking the OOM killer."""

from __future__ import annotations

import os

from ..errors import ArgumentError

__all__ = ["ENV_CAP", "FRACTION", "FALLBACK_BYTES", "SMALL_BYTES", "available_bytes", "check_fits"]

#: Share of the available memory one request may take (the rest is left to everything else).
FRACTION = 0.8
#: Available memory assumed where the system does not say (no ``/proc/meminfo``, no sysconf): 4 GiB.
FALLBACK_BYTES = 4 * 2**30


#: Requests up to this many bytes are not checked against the system's memory (reading it costs more
#: than such an allocation); ``$PUIO_MAX_MEMORY``, when set, still applies to them.
SMALL_BYTES = 2**20

#: Environment variable that caps the memory puio assumes available (bytes; e.g. ``2e9``).
ENV_CAP = "PUIO_MAX_MEMORY"


def available_bytes() -> int:
    """Memory available to a new allocation: ``MemAvailable`` of ``/proc/meminfo`` (Linux), else the
    free physical pages (``os.sysconf``), else :data:`FALLBACK_BYTES`; at most ``$PUIO_MAX_MEMORY``
    bytes when that is set."""
    avail = _system_available()
    cap = os.environ.get(ENV_CAP)
    if cap:
        try:
            avail = min(avail, int(float(cap)))
        except ValueError:
            raise ArgumentError(f"${ENV_CAP} must be a number of bytes, got {cap!r}") from None
    return avail


def _system_available() -> int:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return FALLBACK_BYTES


def _size(n: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 2**10:.3g} KiB"


def check_fits(what: str, n_bytes: float, hint: str) -> None:
    """Raises :class:`ArgumentError` if ``n_bytes`` exceed :data:`FRACTION` of the available memory
    (not read for requests up to :data:`SMALL_BYTES` unless ``$PUIO_MAX_MEMORY`` is set).

    ``what`` names the request (e.g. "`Column.jacobian` of 100000 trays (a dense 100000 x 100000
    matrix)"), ``hint`` what to do instead.
    """
    if n_bytes <= SMALL_BYTES and not os.environ.get(ENV_CAP):
        return
    limit = FRACTION * available_bytes()
    if n_bytes > limit:
        raise ArgumentError(
            f"{what} needs about {_size(n_bytes)} of memory, more than {FRACTION:.0%} of the "
            f"{_size(limit / FRACTION)} available; {hint}"
        )
