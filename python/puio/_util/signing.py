"""Signing of saved files: an HMAC-SHA256 over every array of a file (names, dtypes, shapes and
bytes, the header included), with the standard library only (:mod:`hmac`, :mod:`hashlib`).

The key is never stored: :func:`puio.save` ``(obj, path, key=...)`` writes the tag as the array
``__hmac__``, and :func:`puio.load` ``(path, key=...)`` refuses a file without a tag or whose tag
does not match. A file signed with a key loads without one too (then it is checked as any file is).
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import ArgumentError

__all__ = ["TAG", "check_key", "sign", "verify"]

#: The name of the array that holds the tag (hex digits).
TAG = "__hmac__"
#: Shortest key accepted, in bytes (HMAC-SHA256 is meant for keys of 32 bytes or more).
MIN_KEY_BYTES = 16


def check_key(key: Any) -> bytes:
    """``key`` (bytes, or a str taken as UTF-8) as bytes of at least :data:`MIN_KEY_BYTES`."""
    if isinstance(key, str):
        key = key.encode("utf-8")
    if not isinstance(key, (bytes, bytearray)):
        raise ArgumentError(f"`key` must be bytes or a str, got {type(key).__name__}")
    if len(key) < MIN_KEY_BYTES:
        raise ArgumentError(
            f"`key` must hold at least {MIN_KEY_BYTES} bytes, got {len(key)} (e.g. secrets.token_bytes(32))"
        )
    return bytes(key)


def _digest(key: bytes, arrays: Mapping[str, np.ndarray]) -> str:
    mac = hmac.new(key, digestmod=hashlib.sha256)
    for name in sorted(arrays):
        if name == TAG:
            continue
        a = np.asarray(arrays[name])
        # each part length-prefixed, so that no two different files feed the same bytes
        for part in (name.encode("utf-8"), a.dtype.str.encode(), repr(a.shape).encode(), a.tobytes(order="C")):
            mac.update(len(part).to_bytes(8, "little"))
            mac.update(part)
    return mac.hexdigest()


def sign(key: bytes, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
    """The tag of ``arrays`` under ``key``, as the 0-d string array to store as :data:`TAG`."""
    return np.array(_digest(key, arrays))


def verify(key: bytes, arrays: Mapping[str, np.ndarray], where: str) -> None:
    """Refuses ``arrays`` (read from the file ``where``) unless they carry the tag ``key`` gives."""
    tag = arrays.get(TAG)
    if tag is None:
        raise ArgumentError(f"{where} is not signed (no {TAG} array) but a `key` was given: refused")
    if tag.dtype.kind != "U" or tag.ndim != 0:
        raise ArgumentError(f"{where}: its signature {TAG} is not a single string")
    if not hmac.compare_digest(str(tag), _digest(key, arrays)):
        raise ArgumentError(
            f"{where}: its signature does not match this key: the file was altered after it was signed, "
            "or signed with another key"
        )
