"""Where an observer loop spends its instructions: callgrind on an example binary (the
``compartment_update`` observer by default, or ``paper_loop``), each instruction's cost given to the
innermost function of this crate in its inline chain (``addr2line -i``), so that inlined kernels are
counted where they are written. Instruction counts repeat on a shared machine where times do not.

    cargo build --profile profiling --example compartment_update
    python benches/rust/callgrind_breakdown.py [--steps 4000] [--binary PATH]
    cargo build --profile profiling --example paper_loop
    python benches/rust/callgrind_breakdown.py --example paper_loop --whole

Runs the example four times under valgrind (plant + observer and the plant alone, N steps and
none: the set-up and the plant's warm-up cancel) and prints, per RK4 step, the instructions of
each function in the observer's share (plant + observer minus the plant alone); with ``--whole``
twice (plant + observer, N steps and none) and the whole step's breakdown.
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import tempfile


def self_costs(path: str) -> collections.Counter:
    """Self cost per instruction address of a callgrind profile written with
    ``--dump-instr=yes --compress-pos=no --compress-strings=no``."""
    costs: collections.Counter = collections.Counter()
    after_call = False
    with open(path) as f:
        for line in f:
            if line.startswith("calls="):
                after_call = True  # the next cost line is the call's inclusive cost
            elif line.startswith("0x"):
                if not after_call:
                    addr, _, cost = line.split()
                    costs[int(addr, 16)] += int(cost)
                after_call = False
    return costs


def profile(binary: str, args: list[str], tmp: str) -> collections.Counter:
    out = os.path.join(tmp, "cg." + "_".join(args))
    cmd = ["valgrind", "--tool=callgrind", "--dump-instr=yes", "--compress-pos=no", "--compress-strings=no"]
    subprocess.run([*cmd, f"--callgrind-out-file={out}", binary, *args], check=True, capture_output=True)
    return self_costs(out)


def owners(binary: str, addrs: list[int]) -> dict[int, str]:
    """The innermost function of this crate (``rust/src``) inlined at each address, or ``other``."""
    text = subprocess.run(
        ["addr2line", "-i", "-f", "-C", "-a", "-e", binary],
        input="\n".join(hex(a) for a in addrs),
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    frames: dict[int, list[tuple[str, str]]] = {}
    i, cur = 0, -1
    while i < len(text):
        if text[i].startswith("0x"):
            cur = int(text[i], 16)
            frames[cur] = []
            i += 1
        else:
            frames[cur].append((text[i], text[i + 1]))
            i += 2
    res = {}
    for a, fr in frames.items():
        own = [(short(fn), loc) for fn, loc in fr if "/rust/src/" in loc]
        if not own:
            res[a] = "other (std, libc)"
            continue
        name = own[0][0]
        if name.startswith("{closure") and len(own) > 1:
            name = f"{own[1][0]}, a closure in it"
        res[a] = f"{name} ({own[0][1].split('/')[-1].split(':')[0]})"
    return res


def short(name: str) -> str:
    """A function's name without its generic arguments."""
    out, depth = [], 0
    for ch in name:
        depth += ch == "<"
        if depth == 0:
            out.append(ch)
        depth -= ch == ">" and depth > 0
    return "".join(out) or name


def main() -> None:
    target = os.environ.get("CARGO_TARGET_DIR", "target")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--example", default="compartment_update", help="the example's name (its binary's)")
    ap.add_argument("--binary", help="the binary (default: the example's profiling build)")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--rows", type=int, default=20)
    ap.add_argument("--whole", action="store_true", help="the whole plant + observer step, the plant not subtracted")
    a = ap.parse_args()
    binary = a.binary or os.path.join(target, "profiling", "examples", a.example)
    n = str(a.steps)
    with tempfile.TemporaryDirectory() as tmp:
        both = profile(binary, ["observer", n], tmp)
        both.subtract(profile(binary, ["observer", "0"], tmp))
        plant: collections.Counter = collections.Counter()
        if not a.whole:
            plant = profile(binary, ["plant", n], tmp)
            plant.subtract(profile(binary, ["plant", "0"], tmp))
    addrs = sorted(x for x, c in (both + plant).items() if c)
    owner = owners(binary, addrs)
    per: collections.Counter = collections.Counter()
    for x, c in both.items():
        per[owner.get(x, "other (std, libc)")] += c
    for x, c in plant.items():
        per[owner.get(x, "other (std, libc)")] -= c
    total_both, total_plant = sum(both.values()) / a.steps, sum(plant.values()) / a.steps
    obs = total_both - total_plant
    if a.whole:
        print(f"instructions per RK4 step of plant + observer: {total_both:,.0f}")
    else:
        print(f"instructions per RK4 step: plant + observer {total_both:,.0f}, ", end="")
        print(f"plant alone {total_plant:,.0f}, observer {obs:,.0f} ({obs / total_plant:.1f}x the plant)")
    share = "the step's" if a.whole else "the observer's"
    print(f"\n| function (file) | instructions per step | share of {share} |\n|---|---:|---:|")
    rows = sorted(per.items(), key=lambda kv: -kv[1])
    for name, c in rows[: a.rows]:
        print(f"| {name[:90]} | {c / a.steps:,.0f} | {100 * c / a.steps / obs:.1f} % |")
    rest = sum(c for _, c in rows[a.rows :]) / a.steps
    print(f"| the rest | {rest:,.0f} | {100 * rest / obs:.1f} % |")


if __name__ == "__main__":
    main()
