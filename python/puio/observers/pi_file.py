"""The file format of :class:`~puio.observers.pi.PIObserver`, and what loading one derives again
from the rest of the file and compares (docs: "What a saved file guarantees").

Stored: the observer's matrices, its guarantees, the design arguments and (since this version) the
polytopic model it was designed on (its arrays prefixed ``model_``). On loading:

- ``L = K + N M`` always, and with the model ``G = U B_i``, ``H = U R_i``, ``N = U A_i - K_i C``,
  and ``E``, ``C``, ``offset`` and the scheduler the model's;
- the guarantees (decay, radius, and per vertex the spectral abscissa, the largest modulus, the
  gain norm and the noise gain) computed again from the matrices must equal the stored ones;
- :func:`verify` (``load(..., verify=True)``) re-runs the design on the stored model with the
  stored arguments and refuses the file unless it gives the stored ``U``, ``M``, ``K``, ``Phi``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .. import io
from .._util.validate import as_array
from ..errors import ArgumentError
from ..systems.polytopic import PolytopicSystem, scheduler_from_arrays, scheduler_to_arrays
from .design import design_observer
from .guarantees import Guarantees, lyapunov_guarantees
from .pi import PIObserver

__all__ = ["VERIFY_LIMIT", "to_arrays", "from_arrays", "verify"]

#: Largest design :func:`verify` re-runs: ``(states + unknown inputs)**3`` times the vertices.
VERIFY_LIMIT = 2e6
_GAINS = ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "offset", "E", "C")
_ALTERED = "the file was altered or damaged after it was written"


def _recomputed(obs: PIObserver) -> Guarantees:
    """The guarantees of ``obs`` computed from its matrices (error matrices, P, gains)."""
    Kbar = np.concatenate([obs.K, obs.Phi], axis=1)
    return lyapunov_guarantees(obs.error_matrices(), 0.5 * (obs.P + obs.P.T), Kbar)


def to_arrays(obs: PIObserver) -> dict[str, np.ndarray]:
    """The arrays of ``obs``'s file."""
    g = obs.guarantees
    model = obs.design_model
    return {
        **{name: getattr(obs, name) for name in _GAINS},
        **({} if model is None else {f"model_{k}": v for k, v in io.arrays_of(model)[1].items()}),
        "g_decay": np.array(g.decay),
        "g_radius": np.array(g.radius),
        "g_spectral_abscissa": g.spectral_abscissa,
        "g_max_modulus": g.max_modulus,
        "g_gain_norm": g.gain_norm,
        **({} if g.noise_gain is None else {"g_noise_gain": g.noise_gain}),
        **({} if g.noise_bound is None else {"g_noise_bound": np.array(g.noise_bound)}),
        "requested": io.encode_json(obs.requested),
        "design_time": np.array(obs.design_time),
        **(scheduler_to_arrays(obs.scheduler, "sched_") if obs.scheduler is not None else {}),
    }


def _same(name: str, stored: np.ndarray, derived: np.ndarray) -> None:
    scale = max(float(np.abs(derived).max(initial=0.0)), 1.0)
    if stored.shape != derived.shape or float(np.abs(stored - derived).max(initial=0.0)) > 1e-10 * scale:
        raise ArgumentError(f"the stored {name} is not what the rest of the file gives: {_ALTERED}")


def _model(data: io.Stored, obs: PIObserver) -> PolytopicSystem | None:
    """The stored design model (None for files of earlier versions); the observer's ``E``, ``C``,
    ``offset`` and scheduler must be the model's, and ``G``, ``H``, ``N`` follow from it."""
    inner = {k[len("model_") :]: data[k] for k in data if k.startswith("model_")}
    if not inner:
        return None
    model = io.from_arrays("PolytopicSystem", io.Stored(inner))
    for name in ("E", "C", "offset"):
        _same(name, getattr(obs, name), getattr(model, name))
    mine = {} if obs.scheduler is None else scheduler_to_arrays(obs.scheduler, "")
    theirs = {} if model.scheduler is None else scheduler_to_arrays(model.scheduler, "")
    if mine.keys() != theirs.keys() or any(not np.array_equal(mine[k], theirs[k]) for k in mine):
        raise ArgumentError(f"the stored scheduler is not the design model's: {_ALTERED}")
    _same("G", obs.G, obs.U @ model.B)
    _same("H", obs.H, obs.U @ model.R)
    _same("N", obs.N, obs.U @ model.A - obs.K @ obs.C)
    return model


def from_arrays(data: io.Stored) -> PIObserver:
    """The observer of a file, every derivable part derived again and compared (module docstring)."""
    provisional = Guarantees(0.0, 0.0, np.zeros(0), np.zeros(0), np.zeros(0))
    requested = data.json("requested")
    obs = PIObserver(
        **{name: data.real(name, allow_empty=True) for name in _GAINS},  # type: ignore[arg-type]
        scheduler=scheduler_from_arrays(data, "sched_"),
        guarantees=provisional,
        requested=requested if isinstance(requested, dict) else {},
        design_time=data.number("design_time"),
    )
    if not isinstance(requested, dict):
        raise ArgumentError(f"the array 'requested' must hold a JSON object, got {type(requested).__name__}")
    # The guarantees are recomputed from the matrices, never taken from the file; stored ones that
    # differ mean the file was altered (or damaged) after it was written.
    g = _recomputed(obs)
    stored: dict[str, Any] = {
        "decay": data.number("g_decay"),
        "radius": data.number("g_radius"),
        "spectral_abscissa": data.real("g_spectral_abscissa", ndim=1, allow_empty=True),
        "max_modulus": data.real("g_max_modulus", ndim=1, allow_empty=True),
        "gain_norm": data.real("g_gain_norm", ndim=1, allow_empty=True),
    }
    for name, value in stored.items():
        true = np.asarray(getattr(g, name))
        tol = 1e-6 * max(1.0, g.radius)
        if np.shape(value) != true.shape or np.abs(value - true).max(initial=0.0) > tol:
            shown = f"{float(value):.6g}" if np.ndim(value) == 0 else np.round(value, 6).tolist()
            want = f"{float(true):.6g}" if true.ndim == 0 else np.round(true, 6).tolist()
            raise ArgumentError(
                f"the stored guarantee {name} = {shown} is not what the stored matrices give ({want}): {_ALTERED}"
            )
    if "g_noise_gain" in data:  # a design that reported its noise gain: recomputed as well
        cov = requested.get("noise")
        noise = 1.0 if cov is None else data_matrix("requested noise", cov, (obs.n_outputs, obs.n_outputs))
        gain = obs.noise_gain(noise)
        stored_gain = data.real("g_noise_gain", ndim=1, allow_empty=True)
        if stored_gain.shape != gain.shape or not np.allclose(stored_gain, gain, rtol=1e-6, atol=1e-12):
            raise ArgumentError(f"the stored noise gain is not what the stored matrices give: {_ALTERED}")
        g = dataclasses.replace(g, noise_gain=gain)
        if "g_noise_bound" in data:
            bound = data.number("g_noise_bound")
            if not bound >= float(gain.max()) * (1 - 1e-6):
                raise ArgumentError(
                    f"the stored noise bound {bound:.6g} is below the noise gain the stored matrices give "
                    f"({float(gain.max()):.6g}): {_ALTERED}"
                )
            g = dataclasses.replace(g, noise_bound=bound)
    _same("L", obs.L, obs.K + obs.N @ obs.M)
    object.__setattr__(obs, "guarantees", g)
    object.__setattr__(obs, "design_model", _model(data, obs))
    return obs


def data_matrix(name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    """A stored matrix of a given shape (a puio error otherwise)."""
    a = as_array(name, value)
    if a.shape != shape:
        raise ArgumentError(f"the {name} must have shape {shape}, got {a.shape}")
    return a


def verify(obs: PIObserver) -> None:
    """Re-runs the design the file records on its stored model and refuses the file unless it
    gives the stored ``U``, ``M``, ``K`` and ``Phi``; a design larger than :data:`VERIFY_LIMIT` is
    refused before it starts, as is a file without its model (written by an earlier version)."""
    if obs.design_model is None:
        raise ArgumentError("`verify`: this file was written before observers stored their design model; sign it")
    cost = float(obs.n_states + obs.n_unknown_inputs) ** 3 * obs.n_vertices
    if cost > VERIFY_LIMIT:
        raise ArgumentError(
            f"`verify`: re-running this design would cost about {cost:.3g} (limit {VERIFY_LIMIT:.3g}, "
            "puio.observers.pi_file.VERIFY_LIMIT); sign the file (`key`) instead"
        )
    req = obs.requested
    keys = ("decay", "radius", "gain_bound", "variant", "method", "Z", "algebraic_weight", "noise")
    kw: dict[str, Any] = {k: req[k] for k in keys if req.get(k) is not None}
    if req.get("method", "lmi") == "lmi":
        kw.update({k: req[k] for k in ("solver", "objective", "margin") if req.get(k) is not None})
    again = design_observer(obs.design_model, **kw)
    io.check_redesign(obs, again, ("U", "M", "K", "Phi"))


io.register("PIObserver", PIObserver, to_arrays, from_arrays, verify)
