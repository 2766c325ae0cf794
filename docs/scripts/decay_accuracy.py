"""What the requested ``decay`` of the nonlinear observer does to its accuracy: the table and the
figure of docs/nonlinear-observer.md ("What decay does to accuracy").

Puio's 5-tray ethanol-water column, the operating point moving through the programme of the
reproduction (``OWN_SCENARIO``) with a 0.06 pulse in F on 120-140 min; the nonlinear observer
designed over the reproduction's (L, V) box with ``decay`` = 0, 0.01, 0.02 and 0.04. For each: the
certified frozen decay, the decay of the nonlinear loop measured along trajectories
(:func:`puio.observers.loop_decay.loop_decay`), the gain norm, and the largest |F - F-hat| from 15
minutes after each edge of the pulse to the next edge (and to the end).

Run from the repository's root (about 30 s on a 2-core machine)::

    python docs/scripts/decay_accuracy.py            # prints the table, writes docs/img/decay_accuracy.png
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import puio
from puio.observers.loop_decay import loop_decay
from puio.studies.reproduce import OWN_BOX, OWN_D0, OWN_SCENARIO, own_column

DECAYS = (0.0, 0.01, 0.02, 0.04)
EDGES = (120.0, 140.0)
PULSE = 0.06


def pulse(t: float) -> float:
    return PULSE if EDGES[0] <= t < EDGES[1] else 0.0


def main(out: str = "docs/img/decay_accuracy.png") -> None:
    col = own_column()
    region = puio.Region(
        u=[(OWN_BOX[0][0], OWN_BOX[0][-1]), (OWN_BOX[1][0], OWN_BOX[1][-1])], d=[OWN_D0[:1] * 2, OWN_D0[1:] * 2]
    )
    rows, runs = [], {}
    for decay in DECAYS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obs = puio.design_observer(col.reduce(), region=region, decay=decay, n_samples=0)
            res = puio.simulate(
                col,
                obs,
                t_end=OWN_SCENARIO.t_end,
                dt=0.01,
                u=OWN_SCENARIO.absolute,
                d=lambda t: [OWN_D0[0] + pulse(t), OWN_D0[1]],
                record_every=10,
            )
        err = np.abs(res.dhat[:, 0] - (OWN_D0[0] + np.array([pulse(t) for t in res.t])))
        settled = ((res.t >= EDGES[0] + 15) & (res.t < EDGES[1])) | (res.t >= EDGES[1] + 15)
        g = obs.guarantees
        measured = g.loop_decay if g.loop_decay is not None else loop_decay(obs)
        rows.append((decay, g.decay, measured, g.gain_norm, float(err[settled].max())))
        runs[decay] = (res.t, err)
    print("requested decay | certified frozen decay | measured loop decay | gain norm | max |F - F-hat| settled")
    for r in rows:
        print(f"{r[0]:15g} | {r[1]:22.4f} | {r[2]:19.4f} | {r[3]:9.1f} | {r[4]:.4f}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2))
    for decay, (t, err) in runs.items():
        ax.semilogy(t, np.maximum(err, 1e-6), label=f"decay={decay:g}")
    for e in EDGES:
        ax.axvline(e, color="0.6", lw=0.8)
    ax.set_xlabel("t (min)")
    ax.set_ylabel("|F - F-hat| (kmol/min)")
    ax.set_title("5-tray ethanol-water column, operating point moving, 0.06 pulse in F")
    ax.legend(fontsize=8)
    fig.tight_layout()
    puio._util.files.save_figure(fig, Path(out))
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
