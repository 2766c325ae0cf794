"""The ``puio`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import PuioError


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(
        prog="puio",
        description="State and unknown-input estimation for descriptor LPV systems (PI unknown-input observers), "
        "with a distillation column as the flagship plant.",
    )
    p.add_argument("--version", action="version", version=f"puio {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser(
        "reproduce",
        help="reproduce the paper's section IV (figures 2-6, plus 7) and write metrics.json",
        description="Designs the PI observer on the paper's printed four-vertex LPV model and simulates the "
        "section IV scenario (operating-point changes through (L, V), a 0.08 pulse in the feed flow on "
        "120..140 min); runs puio's own 5-tray ethanol-water column against its LPV model (Fig. 3) and with "
        "an observer of its own (Fig. 7). Writes PNG figures and metrics.json (RMS and peak errors, settling "
        "times, run times, which model produced which figure).",
    )
    r.add_argument("--out", default="puio-reproduce", help="output directory (default: %(default)s)")
    r.add_argument("--dt", type=float, default=0.01, help="RK4 step in minutes (default: %(default)s)")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``puio`` console script."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        if args.command == "reproduce":
            from .reproduce import reproduce

            reproduce(args.out, dt=args.dt, verbose=not args.quiet)
    except PuioError as exc:
        print(f"puio {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # python -m puio.cli
    raise SystemExit(main())
