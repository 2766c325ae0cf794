"""The file format of an :class:`~.diagnosis.ObserverBank` (``puio.save(bank, path)``; a saved
:class:`~puio.OnlineEstimator` with diagnosis stores its bank the same way, and the state of its
monitor as :mod:`.diagnosis_online` says).

A bank stores its main observer and every member as the observer files store them (each loaded and
checked as :func:`puio.load` checks an observer), the members' design refusals and the noise of the
measured inputs; loading builds the bank again (its checks: each member on the main observer's
sensors but one, the same unknown inputs). ``load(..., verify=True)`` re-runs every observer's design.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import io
from ..errors import ArgumentError
from ..observers import nonlinear_file
from .diagnosis import ObserverBank

__all__ = ["bank_arrays", "bank_from_arrays"]


def _sub(data: io.Stored, prefix: str) -> io.Stored:
    return io.Stored({k[len(prefix) :]: v for k, v in data.items() if k.startswith(prefix)})


def bank_arrays(bank: ObserverBank, *, main: bool = True) -> dict[str, np.ndarray]:
    """The arrays of ``bank`` (without ``main.*`` when ``main`` is False: a file that stores the
    main observer already)."""
    out: dict[str, np.ndarray] = {}
    if main:
        out.update({f"main.{k}": v for k, v in nonlinear_file.to_arrays(bank.main).items()})
    for i, m in enumerate(bank.members):
        if m is not None:
            out.update({f"member{i}.{k}": v for k, v in nonlinear_file.to_arrays(m).items()})
    out["bank"] = io.encode_json(
        {
            "members": [m is not None for m in bank.members],
            "reasons": list(bank.reasons),
            "input_noise": bank.input_noise,
            "model_points": bank.model_points,
            "motion": bank.motion,
        }
    )
    return out


def bank_from_arrays(data: io.Stored, main: Any = None) -> ObserverBank:
    """The bank of :func:`bank_arrays` (``main``: the main observer, when the file stores it elsewhere)."""
    spec = data.json("bank")
    if (
        not isinstance(spec, dict)
        or not isinstance(spec.get("members"), list)
        or not isinstance(spec.get("reasons"), list)
    ):
        raise ArgumentError("the array 'bank' must hold a JSON object with the lists 'members' and 'reasons'")
    obs = nonlinear_file.from_arrays(_sub(data, "main.")) if main is None else main
    p = obs.n_outputs
    have, reasons = spec["members"], spec["reasons"]
    if len(have) != p or len(reasons) != p or not all(isinstance(h, bool) for h in have):
        raise ArgumentError(
            f"the stored bank must say, for each of the main observer's {p} sensors, whether it has a member"
        )
    if not all(r is None or isinstance(r, str) for r in reasons) or any(
        h and r is not None for h, r in zip(have, reasons, strict=True)
    ):
        raise ArgumentError("the stored bank's reasons must be a refusal (text) where a member is missing, else null")
    members = tuple(nonlinear_file.from_arrays(_sub(data, f"member{i}.")) if h else None for i, h in enumerate(have))
    noise = spec.get("input_noise")
    if noise is not None and not isinstance(noise, (int, float, dict)):
        raise ArgumentError(f"the stored bank's input_noise must be a number or an object, got {type(noise).__name__}")
    points, motion = spec.get("model_points"), spec.get("motion")
    if points is not None and not isinstance(points, int):
        raise ArgumentError(f"the stored bank's model_points must be an integer or null, got {points!r:.40}")
    if motion is not None and not isinstance(motion, (int, float, dict)):
        raise ArgumentError(f"the stored bank's motion must be a number or an object, got {type(motion).__name__}")
    return ObserverBank(obs, members, tuple(reasons), noise, points, motion)


def _verify_bank(bank: ObserverBank) -> None:
    for o in bank.observers:
        if o is not None:
            nonlinear_file.verify(o)


io.register("ObserverBank", ObserverBank, bank_arrays, bank_from_arrays, _verify_bank)
