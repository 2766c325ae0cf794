"""Writes ``benches/rust/paper_loop.txt``: the paper's LPV plant (``puio.examples.paper()``) and its PI
observer (``design_observer(decay=0.2, radius=30)``, the observer of ``bench_peers.py``) as the compiled
loop receives them, for the ``paper_loop`` example (which cannot import Python).

    python benches/rust/paper_loop_data.py [--out benches/rust/paper_loop.txt]

One line per array: its name, its length, its values (row-major, ``repr`` precision), in the argument
order of ``DescriptorPlant::new`` (the plant in SVD coordinates, as ``puio.simulation.lowering`` builds
it), ``PiObserver::new`` and ``Scheduler::new``; then the start (``x0`` with its algebraic part solved,
as ``bench_peers.py`` starts) and the scenario of ``puio.examples.PAPER_SCENARIO`` and ``PAPER_PULSE``.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import puio
from puio import examples as ex
from puio.systems.descriptor import numerical_rank

DT = 0.01


def arrays() -> dict[str, np.ndarray]:
    poly = ex.paper()
    obs = puio.design_observer(poly, decay=0.2, radius=30.0)
    Us, s, Vt = np.linalg.svd(poly.E)
    r, _ = numerical_rank(poly.E)
    V = Vt.T
    u0 = ex.PAPER_SCENARIO.deviation(0.0)
    x0 = puio.simulate(poly, t_end=DT, dt=DT, u=[u0, u0], d=[[0.0, 0.0]] * 2, x0=np.zeros(5)).x[0]
    sched = obs.scheduler
    assert sched is not None and poly.scheduler is not None
    assert np.array_equal(sched.offset, poly.scheduler.offset), "one scheduler for plant and observer"
    sc, pulse = ex.PAPER_SCENARIO, ex.PAPER_PULSE
    return {
        "shape": np.array([poly.n_states, r, poly.n_inputs, poly.n_unknown_inputs, poly.n_vertices, poly.n_outputs]),
        "at": np.einsum("ij,vjk,kl->vil", Us.T, poly.A, V),
        "bt": np.einsum("ij,vjk->vik", Us.T, poly.B),
        "rt": np.einsum("ij,vjk->vik", Us.T, poly.R),
        "offset_t": poly.offset @ Us,
        "sr": s[:r],
        "v": V,
        "n": obs.N,
        "g": obs.G,
        "l": obs.L,
        "h": obs.H,
        "u_offset": obs.offset @ obs.U.T,
        "phi": obs.Phi,
        "c": poly.C,
        "m": obs.M,
        "axis0": sched.axes[0],
        "axis1": sched.axes[1],
        "vertex_of_grid": sched.vertex_of_grid.astype(float),
        "sched_offset": sched.offset,
        "x0": x0,
        "times": np.array(sc.times),
        "levels": np.array(sc.levels),
        "ramp": np.array([sc.ramp]),
        "centre": ex.PAPER_CENTRE_LV,
        "pulse": np.array([pulse.magnitude, pulse.start, pulse.end]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "paper_loop.txt"))
    a = ap.parse_args()
    with open(a.out, "w") as f:
        for name, v in arrays().items():
            flat = np.asarray(v, dtype=float).ravel()
            f.write(f"{name} {flat.size} {' '.join(repr(float(x)) for x in flat)}\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
