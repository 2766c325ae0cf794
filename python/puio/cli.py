"""The ``puio`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from ._util.files import atomic_write_text, output_folder
from ._util.validate import positive
from .errors import ArgumentError, PuioError
from .simulation.signals import step_grid


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(
        prog="puio",
        description="State and unknown-input estimation for descriptor LPV systems (PI unknown-input observers), "
        "with a distillation column as the flagship plant.",
    )
    p.add_argument("--version", action="version", version=f"puio {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    defaults = argparse.ArgumentDefaultsHelpFormatter  # every option's help ends with its default
    r = sub.add_parser(
        "reproduce",
        formatter_class=defaults,
        help="reproduce the paper's section IV (figures 2-9) and write metrics.json",
        description="Figs. 2-6: the paper's nonlinear column (decoded from its matrices, puio.examples.paper_column) "
        "as the plant, in the section IV scenario (operating-point changes through (L, V), a 0.08 pulse in the feed "
        "flow on 120..140 min), with the paper's LPV observer, a noise-aware LPV observer and the nonlinear "
        "observer; Fig. 3 compares the nonlinear column with the paper's LPV model, puio's own and the reduced "
        "model. Fig. 9: the paper's printed LPV model as its own plant. Figs. 7-8: puio's own 5-tray column with "
        "its LPV observer and its nonlinear observer. Writes PNG figures and metrics.json (true errors, settling "
        "times, run times, which plant and observer made each figure).",
    )
    r.add_argument("--out", default="puio-reproduce", help="output directory")
    r.add_argument("--dt", type=float, default=0.01, help="RK4 step in minutes")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")
    s = sub.add_parser(
        "scale",
        formatter_class=defaults,
        help="scaling study: model, observer design and simulation cost per number of trays",
        description="For each number of trays: build the column (alpha 1.5, holdup 0.5, the 41-tray benchmark's "
        "flows), place --sensors composition sensors (puio.sensor_layout), design the nonlinear observer and "
        "simulate the nonlinear column with it after a reflux step; with --sensors all, the paper's layout "
        "instead (every algebraic tray of the reduced column measured, N - 3 sensors) and the LPV observer of "
        "the four-vertex polytope. Prints a table (design time, time per step of the plant and of plant + "
        "observer, estimation accuracy) with fitted log-log exponents; writes scale.png and scale.json.",
    )
    s.add_argument("--trays", type=int, nargs="+", default=[5, 11, 21, 41, 81, 161], help="column sizes")
    s.add_argument("--t-end", type=float, default=100.0, help="simulated minutes per size")
    s.add_argument("--dt", type=float, default=0.01, help="RK4 step in minutes")
    s.add_argument(
        "--method",
        choices=["auto", "lmi", "riccati"],
        default="auto",
        help="observer design method ('auto': the LMIs up to 21 trays, Riccati above)",
    )
    s.add_argument(
        "--sensors",
        default="4",
        help="composition sensors per column (nonlinear observer), or 'all' (the paper's layout, LPV observer)",
    )
    s.add_argument(
        "--formulation",
        choices=["dynamic", "compartment"],
        default="dynamic",
        help="with a sensor count: every tray an observer state, or the compartment model",
    )
    s.add_argument("--out", default="puio-scale", help="output directory")
    _serve_parsers(sub, defaults)
    return p


def _serve_parsers(sub: Any, defaults: Any) -> None:
    v = sub.add_parser(
        "serve",
        help="run the online estimator on an OPC UA server (pip install 'puio[opcua]')",
        description="Connects to the OPC UA server of CONFIG (a TOML file: server, security, observer file, "
        "input, sensor and output nodes; see the user guide, 'Serving estimates over OPC UA'), reads the tags by "
        "subscription, runs the online estimator on every sample and writes the estimates back. Ctrl-C stops it "
        "after a checkpoint; a restart resumes where it stopped.",
    )
    v.add_argument("config", metavar="CONFIG", help="the configuration file (TOML)")
    v.add_argument(
        "--check", action="store_true", help="validate CONFIG against the server and the observer, write nothing"
    )
    v.add_argument("--quiet", action="store_true", help="log warnings and errors only")
    pl = sub.add_parser(
        "plant",
        formatter_class=defaults,
        help="serve a simulated column over OPC UA in accelerated real time (to try puio serve)",
        description="An OPC UA server (asyncua) with the 41-tray ethanol-water column simulated in accelerated "
        "time: L and V moving, F stepping, four temperature sensors with noise; faults are injected by writing "
        "the nodes TI-1xx.offset and TI-1xx.bad. With --write-config DIR, first designs the observer of the plant "
        "and writes DIR/observer.npz and DIR/serve.toml for puio serve (with --diagnosis, also the observer bank "
        "DIR/bank.npz: the service then says which sensor lies).",
    )
    pl.add_argument("--host", default="127.0.0.1", help="address to listen on")
    pl.add_argument("--port", type=int, default=4840, help="TCP port")
    pl.add_argument("--speed", type=float, default=60.0, help="plant minutes per wall minute")
    pl.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    pl.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    pl.add_argument("--write-config", metavar="DIR", default=None, help="write observer.npz and serve.toml here")
    pl.add_argument(
        "--diagnosis",
        action="store_true",
        help="with --write-config: also design the observer bank (bank.npz) and configure the diagnosis",
    )


def _sensors(value: str) -> int | None:
    if value == "all":
        return None
    try:
        k = int(value)
    except ValueError:
        k = 0
    if k < 2:
        raise ArgumentError(f"`--sensors` must be an integer >= 2 or 'all', got {value!r}")
    return k


def _scale(args: argparse.Namespace) -> None:
    out = output_folder("--out", args.out)  # before any work: a bad --out fails at once
    t_end, dt, _ = step_grid(positive("--t-end", args.t_end), positive("--dt", args.dt))
    k = _sensors(args.sensors)
    if k is not None and any(n < k for n in args.trays):
        raise ArgumentError(
            f"`--sensors` {k} is more than the trays of a column of `--trays` {min(args.trays)}: give at most "
            "as many sensors as the smallest column has trays"
        )
    import matplotlib

    matplotlib.use("Agg")
    from .studies.scale import scale_study

    study = scale_study(
        args.trays,
        t_end=t_end,
        dt=dt,
        method=args.method,
        sensors=k,
        formulation=args.formulation,
    )
    print(study.table())
    study.plot(out / "scale.png")
    data = dict(rows=[asdict(r) for r in study.rows], exponents=study.exponents, settings=study.settings)
    atomic_write_text(out / "scale.json", json.dumps(data, indent=2), name="--out")
    print(f"wrote scale.png and scale.json to {out}")


def _reproduce(args: argparse.Namespace) -> None:
    out = output_folder("--out", args.out)
    dt = positive("--dt", args.dt)
    from .studies.reproduce import reproduce

    reproduce(out, dt=dt, verbose=not args.quiet)


def _serve(args: argparse.Namespace) -> None:
    from .online.serve_cli import run_serve

    run_serve(args.config, check=args.check, quiet=args.quiet)


def _plant(args: argparse.Namespace) -> None:
    from .online.serve_cli import run_plant

    run_plant(
        host=args.host,
        port=args.port,
        speed=positive("--speed", args.speed),
        seed=args.seed,
        duration=None if args.duration is None else positive("--duration", args.duration),
        write_config=args.write_config,
        diagnosis=args.diagnosis,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``puio`` console script."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        if args.command == "reproduce":
            _reproduce(args)
        elif args.command == "scale":
            _scale(args)
        elif args.command == "serve":
            _serve(args)
        elif args.command == "plant":
            _plant(args)
    except PuioError as exc:
        # the command line has no check_step: its way out of a step RK4 cannot take is a smaller --dt
        msg = (
            str(exc).replace("`dt`", "`--dt`").replace(", or check_step=False to run anyway", " (give a smaller --dt)")
        )
        print(f"puio {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C before a command installed its own handling: no traceback
        print(f"puio {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":  # python -m puio.cli
    raise SystemExit(main())
