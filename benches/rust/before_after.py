"""The criterion benches of two revisions, run alternately on one machine, as a table of ratios.

    python benches/rust/before_after.py REV [--rounds 3] [--measurement-time 2] [--filter REGEX] [--keep DIR]

REV (a commit, tag or branch) is checked out in a temporary git worktree; the benches of REV and of
the working tree are compiled (each with its own target directory), then run in alternation, round
after round, so that a load on the machine falls on both alike. Each bench's time is criterion's
point estimate; the table gives the median over rounds of before and after and their ratio
(after / before: > 1 is a slowdown). Benches present in only one revision are listed apart.
With ``--keep DIR`` the worktree of REV and its build stay in DIR (reused by the next run with the
same DIR and REV: its compilation can be done ahead, e.g. while the machine is busy, with
``--rounds 0``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
UNITS = {"ps": 1e-12, "ns": 1e-9, "µs": 1e-6, "us": 1e-6, "ms": 1e-3, "s": 1.0}
LINE = re.compile(r"^(?P<name>\S.*?)\s+time:\s+\[\S+ \S+ (?P<mid>[0-9.]+) (?P<unit>\S+) \S+ \S+\]")


def bench_binaries(tree: Path, target: Path) -> list[str]:
    """Compiles the benches of ``tree`` into ``target`` and returns their executables."""
    out = subprocess.run(
        ["cargo", "bench", "--no-run", "--message-format=json"],
        cwd=tree,
        env={**os.environ, "CARGO_TARGET_DIR": str(target)},
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    exes = []
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable") and "bench" in msg["target"]["kind"]:
            exes.append(msg["executable"])
    return exes


def run_once(exe: str, seconds: float, pattern: str | None) -> dict[str, float]:
    """One criterion run of ``exe``: bench name -> point estimate in seconds."""
    args = [exe, "--bench", "--noplot", "--warm-up-time", "1", "--sample-size", "30"]
    args += ["--measurement-time", str(seconds)]
    if pattern:
        args.append(pattern)
    text = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    times: dict[str, float] = {}
    pending = None
    for line in text.splitlines():
        m = LINE.match(line)
        if m is None and line.strip() and "time:" in line and pending:
            m = LINE.match(pending + " " + line.strip())
        if m:
            times[m["name"].strip()] = float(m["mid"]) * UNITS[m["unit"]]
            pending = None
        elif line and not line.startswith(" ") and "time:" not in line:
            pending = line.strip()
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("rev", help="the revision to compare the working tree against")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--measurement-time", type=float, default=2.0)
    p.add_argument("--filter", default=None, help="criterion's bench-name filter (a regex)")
    p.add_argument("--keep", default=None, help="a folder to keep REV's worktree and build in (reused)")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        tmp = Path(a.keep).resolve() if a.keep else Path(scratch)
        before_tree = tmp / "before"
        if a.keep and before_tree.exists():
            head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=before_tree, capture_output=True, text=True)
            want = subprocess.run(["git", "rev-parse", a.rev], cwd=ROOT, capture_output=True, text=True)
            if head.stdout != want.stdout:
                sys.exit(f"{before_tree} holds another revision than {a.rev}: remove it or use another --keep")
        else:
            subprocess.run(["git", "worktree", "add", "--detach", str(before_tree), a.rev], cwd=ROOT, check=True)
        try:
            before = bench_binaries(before_tree, tmp / "target-before")
            after = bench_binaries(ROOT, ROOT / "target" / "before-after")
            runs: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
            for r in range(a.rounds):
                print(f"round {r + 1}/{a.rounds}", file=sys.stderr)
                for side, exes in (("before", before), ("after", after)):
                    for exe in exes:
                        for name, t in run_once(exe, a.measurement_time, a.filter).items():
                            runs[side].setdefault(name, []).append(t)
        finally:
            if not a.keep:
                subprocess.run(["git", "worktree", "remove", "--force", str(before_tree)], cwd=ROOT, check=False)
    both = sorted(set(runs["before"]) & set(runs["after"]))
    print(f"| bench | before | after | after / before |  ({a.rounds} alternating rounds, medians)")
    print("|---|---:|---:|---:|")
    for name in both:
        b, f = statistics.median(runs["before"][name]), statistics.median(runs["after"][name])
        print(f"| {name} | {_fmt(b)} | {_fmt(f)} | {f / b:.2f} |")
    ratios = [statistics.median(runs["after"][n]) / statistics.median(runs["before"][n]) for n in both]
    if ratios:
        print(f"geometric mean of after / before over {len(ratios)} benches: {statistics.geometric_mean(ratios):.2f}")
    only = sorted(set(runs["before"]) ^ set(runs["after"]))
    if only:
        print("in one revision only:", ", ".join(only))


def _fmt(t: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9)):
        if t >= scale:
            return f"{t / scale:.3g} {unit}"
    return f"{t / 1e-12:.3g} ps"


if __name__ == "__main__":
    main()
