"""The figures of ``puio reproduce`` (the paper's Figs. 2-9), drawn from the runs that
:mod:`.reproduce` makes (matplotlib, imported only when a figure is drawn).

Each ``figN_...`` function is named after the PNG file it makes and returns the matplotlib figure;
:class:`FigureRecord` lays it out, writes it, closes it and records what made it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._util.files import save_figure
from ..errors import ArgumentError
from ..simulation.result import SimulationResult
from . import plots
from .compare import ModelComparison
from .examples import PaperPulse

__all__ = [
    "STATE_NAMES",
    "FigureRecord",
    "fig2_inputs_weights",
    "fig3_nonlinear_vs_lpv",
    "fig4_states_estimates",
    "fig5_errors",
    "fig6_unknown_input",
    "fig7_nonlinear_plant_observer",
    "fig8_nonlinear_observer",
    "fig9_lpv_plant",
]

#: The names of the five trays in the panels (the figures show the condenser, the feed tray and the reboiler).
STATE_NAMES = ["x1 condenser", "x2", "x3 feed tray", "x4", "x5 reboiler"]
#: The trays drawn in the three state panels (0-based): condenser, feed tray, reboiler.
_SHOWN = (0, 2, 4)


def _estimates(name: str, res: SimulationResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(x, xhat, d, dhat)`` of the run ``res`` (argument ``name``): a plant run with an observer."""
    if res.x is None or res.xhat is None or res.d is None or res.dhat is None:
        raise ArgumentError(f"`{name}` must be a plant run with an observer (states, unknown inputs, estimates)")
    return res.x, res.xhat, res.d, res.dhat


class FigureRecord:
    """Writes figures to a folder and records them: the file and what produced it, by figure.

    Parameters
    ----------
    out : Path
        The folder the figures are written to.
    """

    def __init__(self, out: Path) -> None:
        self.out = out
        #: The file name of each figure written, by figure (``"fig3"``).
        self.files: dict[str, str] = {}
        #: The plant, models and observers behind each figure, by figure.
        self.sources: dict[str, Any] = {}

    def save(self, key: str, fig: Any, filename: str, source: dict[str, Any]) -> None:
        """Lays out ``fig``, writes it to ``out / filename`` (atomically), closes it and records it.

        Parameters
        ----------
        key : str
            The figure (``"fig3"``).
        fig : matplotlib.figure.Figure
            The figure.
        filename : str
            The file's name (PNG by its suffix).
        source : dict
            The plant, models and observers that made it.
        """
        fig.tight_layout()
        save_figure(fig, self.out / filename, name="out")
        import matplotlib.pyplot as plt

        plt.close(fig)
        self.files[key] = filename
        self.sources[key] = source


def fig2_inputs_weights(lpv_run: SimulationResult) -> Any:
    """Fig. 2: the inputs (L, V) and the scheduling weights of the paper's LPV observer.

    Parameters
    ----------
    lpv_run : SimulationResult
        The paper's LPV observer on the paper's nonlinear column.
    """
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    plots.inputs(lpv_run, ax=axs[:2], names=["L (reflux)", "V (boil-up)"])
    plots.weights(lpv_run, ax=axs[2])
    axs[0].set_title("Fig. 2 - inputs and scheduling weights (paper's LPV observer on the paper column)")
    return fig


def fig3_nonlinear_vs_lpv(paper_lpv: ModelComparison, own_lpv: ModelComparison) -> Any:
    """Fig. 3: the paper's nonlinear column in open loop against the LPV models and the reduced model.

    Parameters
    ----------
    paper_lpv : ModelComparison
        The column, its reduced model and the paper's LPV model (its ``full``, ``reduced`` and ``lpv``).
    own_lpv : ModelComparison
        The same with puio's LPV model (its ``lpv`` is drawn).
    """
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    for a, j in zip(axs, _SHOWN, strict=True):
        a.plot(paper_lpv.t, paper_lpv.full[:, j], "k-", lw=1.6, label="nonlinear column (paper_column)")
        a.plot(paper_lpv.t, paper_lpv.lpv[:, j], "r--", lw=1.2, label="paper's LPV model")
        a.plot(own_lpv.t, own_lpv.lpv[:, j], "g-.", lw=1.0, label="puio's LPV model (Jacobians)")
        a.plot(paper_lpv.t, paper_lpv.reduced[:, j], "b:", lw=1.2, label="reduced (DAE) model")
        a.set_ylabel(f"{STATE_NAMES[j]} [mol. fr.]")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 3 - the paper's nonlinear column vs LPV singular models (open loop)", fontsize=10)
    return fig


def fig4_states_estimates(lpv_run: SimulationResult, nonlinear_run: SimulationResult) -> Any:
    """Fig. 4: the states of the paper's nonlinear column and the two observers' estimates.

    Parameters
    ----------
    lpv_run, nonlinear_run : SimulationResult
        The paper's LPV observer and the nonlinear observer on the column.
    """
    import matplotlib.pyplot as plt

    x, xhat, _, _ = _estimates("lpv_run", lpv_run)
    _, xhat_nl, _, _ = _estimates("nonlinear_run", nonlinear_run)
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    for a, j in zip(axs, _SHOWN, strict=True):
        a.plot(lpv_run.t, x[:, j], "k-", lw=1.6, label="nonlinear column")
        a.plot(lpv_run.t, xhat[:, j], "r--", lw=1.1, label="paper's LPV observer")
        a.plot(nonlinear_run.t, xhat_nl[:, j], "b:", lw=1.4, label="nonlinear observer")
        lo, hi = x[:, j].min(), x[:, j].max()
        a.set_ylim(lo - 0.5 * (hi - lo) - 0.02, hi + 0.5 * (hi - lo) + 0.02)
        a.set_ylabel(f"{STATE_NAMES[j]} [mol. fr.]")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 4 - states of the paper's nonlinear column and their estimates", fontsize=10)
    return fig


def fig5_errors(lpv_run: SimulationResult, nonlinear_run: SimulationResult) -> Any:
    """Fig. 5: the state estimation errors of the two observers on the paper's nonlinear column.

    Parameters
    ----------
    lpv_run, nonlinear_run : SimulationResult
        The paper's LPV observer and the nonlinear observer on the column.
    """
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    for a, j in zip(axs, _SHOWN, strict=True):
        a.semilogy(lpv_run.t, np.maximum(np.abs(lpv_run.error[:, j]), 1e-9), "r-", lw=1.0, label="paper's LPV observer")
        a.semilogy(
            nonlinear_run.t,
            np.maximum(np.abs(nonlinear_run.error[:, j]), 1e-9),
            "b-",
            lw=1.0,
            label="nonlinear observer",
        )
        a.set_ylabel(f"|e| {STATE_NAMES[j]}")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 5 - estimation error |x - x̂| on the paper's nonlinear column", fontsize=10)
    return fig


def fig6_unknown_input(
    lpv_run: SimulationResult,
    noise_aware_run: SimulationResult,
    nonlinear_run: SimulationResult,
    pulse: PaperPulse,
    nominal_feed: float,
) -> Any:
    """Fig. 6: the feed-flow pulse on the paper's nonlinear column and three observers' estimates of it.

    Parameters
    ----------
    lpv_run, noise_aware_run, nonlinear_run : SimulationResult
        The paper's LPV observer, the noise-aware LPV observer and the nonlinear observer on the column.
    pulse : PaperPulse
        The pulse in F (the lower panel zooms on it).
    nominal_feed : float
        F without the pulse (kmol/min).
    """
    import matplotlib.pyplot as plt

    _, _, d, dhat = _estimates("lpv_run", lpv_run)
    dhat_quiet, dhat_nl = (
        _estimates("noise_aware_run", noise_aware_run)[3],
        _estimates("nonlinear_run", nonlinear_run)[3],
    )
    fig, axs = plt.subplots(2, 1, figsize=(7.5, 6.0))
    for a in axs:
        a.plot(lpv_run.t, d[:, 0], "k-", lw=1.6, label="F (true)")
        a.plot(lpv_run.t, dhat[:, 0], "r--", lw=1.0, label="F̂ paper's LPV observer (decay 0.2)")
        a.plot(noise_aware_run.t, dhat_quiet[:, 0], "m-.", lw=1.0, label="F̂ LPV observer, objective='h2' (decay 0.05)")
        a.plot(nonlinear_run.t, dhat_nl[:, 0], "b:", lw=1.6, label="F̂ nonlinear observer")
        a.set_ylabel("F [kmol/min]")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[1].set_xlim(pulse.start - 20, pulse.end + 40)
    axs[1].set_ylim(nominal_feed - 0.1, nominal_feed + pulse.magnitude + 0.1)
    axs[1].set_title("zoom on the pulse", fontsize=9)
    axs[1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 6 - unknown input (0.08 pulse in F) on the paper's nonlinear column", fontsize=10)
    return fig


def fig7_nonlinear_plant_observer(res: SimulationResult, centre: tuple[float, float]) -> Any:
    """Fig. 7: puio's own nonlinear column held at one operating point, with the observer of its LPV model.

    Parameters
    ----------
    res : SimulationResult
        The run.
    centre : (float, float)
        The operating point (L, V), for the title.
    """
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(4, 1, sharex=True, figsize=(7.5, 8.5))
    plots.states(res, ax=axs[:3], which=list(_SHOWN), names=STATE_NAMES, unit="mol. fr.")
    plots.unknown_inputs(res, ax=axs[3:], which=[0], names=["F feed flow"], units=["kmol/min"])
    axs[2].set_xlabel("")
    axs[0].set_title(f"Fig. 7 - nonlinear column at (L, V) = {centre} with the observer of its LPV model", fontsize=10)
    return fig


def fig8_nonlinear_observer(nonlinear_run: SimulationResult, lpv_run: SimulationResult, pulse: PaperPulse) -> Any:
    """Fig. 8: puio's own nonlinear column with the operating point moving: the feed flow estimated
    by the nonlinear observer and by the LPV observer, and their errors.

    Parameters
    ----------
    nonlinear_run, lpv_run : SimulationResult
        The nonlinear observer and the LPV observer on the column, same scenario.
    pulse : PaperPulse
        The pulse in F (a line marks 10 % of it).
    """
    import matplotlib.pyplot as plt

    _, _, d, dhat = _estimates("nonlinear_run", nonlinear_run)
    lpv_dhat = _estimates("lpv_run", lpv_run)[3]
    fig, axs = plt.subplots(4, 1, sharex=True, figsize=(7.5, 9.0))
    plots.inputs(nonlinear_run, ax=axs[:2], names=["L (reflux)", "V (boil-up)"])
    axs = axs[1:]
    axs[1].plot(nonlinear_run.t, d[:, 0], "k-", lw=1.4, label="F (true)")
    axs[1].plot(nonlinear_run.t, dhat[:, 0], "b--", lw=1.2, label="F̂ nonlinear observer")
    axs[1].plot(lpv_run.t, lpv_dhat[:, 0], "r:", lw=1.0, label="F̂ LPV observer (paper's method)")
    axs[1].set_ylim(0.85, 1.25)
    axs[1].set_ylabel("F [kmol/min]")
    axs[1].legend(fontsize=8, loc="upper left")
    nl_err = np.maximum(np.abs(nonlinear_run.d_error[:, 0]), 1e-8)
    axs[2].semilogy(nonlinear_run.t, nl_err, "b-", lw=1.0, label="|F - F̂| nonlinear")
    axs[2].semilogy(lpv_run.t, np.maximum(np.abs(lpv_run.d_error[:, 0]), 1e-8), "r:", lw=1.0, label="|F - F̂| LPV")
    axs[2].axhline(0.1 * pulse.magnitude, color="k", lw=0.6, ls="--", label="10 % of the pulse")
    axs[2].set_ylabel("|F - F̂|")
    axs[2].set_xlabel("time [min]")
    axs[2].legend(fontsize=8, loc="lower right")
    for a in axs:
        a.grid(alpha=0.3)
    axs[0].set_xlabel("")
    fig.suptitle("Fig. 8 - nonlinear column, operating point moving: nonlinear vs LPV observer", fontsize=10)
    return fig


def fig9_lpv_plant(res: SimulationResult) -> Any:
    """Fig. 9: the paper's printed LPV model as its own plant: states and the pulse in F, with estimates.

    Parameters
    ----------
    res : SimulationResult
        The paper's LPV observer on the printed model (deviation variables).
    """
    import matplotlib.pyplot as plt

    _, _, d, dhat = _estimates("res", res)
    fig, axs = plt.subplots(4, 1, sharex=True, figsize=(7.5, 8.5))
    plots.states(res, ax=axs[:3], which=list(_SHOWN), names=STATE_NAMES, unit="Δ mol. fr.")
    axs[3].plot(res.t, d[:, 0], "k-", lw=1.4, label="ΔF (true)")
    axs[3].plot(res.t, dhat[:, 0], "r--", lw=1.1, label="ΔF̂")
    axs[3].set_ylim(-0.1, 0.2)
    axs[3].set_ylabel("ΔF [kmol/min]")
    axs[3].legend(fontsize=8)
    axs[3].grid(alpha=0.3)
    axs[3].set_xlabel("time [min]")
    axs[0].set_title("Fig. 9 - the paper's LPV model as its own plant (states, pulse in F)", fontsize=10)
    return fig
