"""Benchmark: wall time of ``ident fit --all`` on the shipped data, from the command line.

Run from the repository root::

    python benchmarks/bench_fit_all.py                         # this checkout
    python benchmarks/bench_fit_all.py --tree ../old-checkout  # another checkout, same way

Each case runs ``python -m ident fit --all`` in a fresh interpreter (the console script's
entry, :func:`ident.cli.main.run`; start-up included, as a user pays it, the package compiled
to bytecode first as ``pip install`` compiles it; no cache) ``--repeats`` times, alternating the
cases so that a slow spell of the machine hits each alike, and prints the median and the range
of its wall time and of its CPU time (the command and its worker processes: issue #25's target
is CPU). Cases: the default (shared modes),
``--model independent`` (each channel alone, as before shared modes were the default; it now
also refits every fold from scratch for its held-out error), and ``--model emm`` (the
mechanical model of each tank under each motion). With ``--tree`` the same command
runs in that checkout, with its own ``ident`` package, to compare against a landed version.
With ``--auto`` every checkout also runs the automatic structure of each channel alone
(``--num-order auto --den-order auto --delay auto``), the case of issue #12's 12 s target.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path

from _timing import compile_package, timed_process

ROOT = Path(__file__).resolve().parents[1]
AUTO = ["--num-order", "auto", "--den-order", "auto", "--delay", "auto"]


def run(tree: Path, options: list[str]) -> tuple[float, float]:
    """Wall seconds and CPU seconds (user + system, the command and its workers) of one run."""
    with tempfile.TemporaryDirectory() as out:
        _, wall, cpu = timed_process(
            [sys.executable, "-m", "ident", "fit", "--all", "--out-dir", out, *options],  # as the console script runs
            cwd=tree,
            env={**os.environ, "PYTHONPATH": str(tree), "IDENT_CACHE_DIR": "off"},
            check=True,
            capture_output=True,
        )
        return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tree", type=Path, action="append", default=[], help="another checkout to time")
    parser.add_argument("--auto", action="store_true", help="add the automatic structure (about 10 s a run)")
    args = parser.parse_args()
    cases = [("this checkout, default (shared)", ROOT, []), ("this checkout, --model independent", ROOT,
             ["--model", "independent"]), ("this checkout, --model emm", ROOT, ["--model", "emm"])]  # fmt: skip
    cases += [(f"{tree}, default", tree.resolve(), []) for tree in args.tree]
    if args.auto:
        cases += [(f"{name}, automatic structure", tree, AUTO) for name, tree in [("this checkout", ROOT)]
                  + [(str(tree), tree.resolve()) for tree in args.tree]]  # fmt: skip
    for tree in dict.fromkeys(tree for _, tree, _ in cases):
        compile_package(tree)
    times: dict[str, list[tuple[float, float]]] = {name: [] for name, _, _ in cases}
    for _ in range(args.repeats):
        for name, tree, options in cases:
            times[name].append(run(tree, options))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print("| case | median wall s | min | max | median CPU s | min | max |")
    print("|---|---|---|---|---|---|---|")
    for name, values in times.items():
        cells = []
        for series in zip(*values, strict=True):
            cells += [f"{statistics.median(series):.2f}", f"{min(series):.2f}", f"{max(series):.2f}"]
        print(f"| {name} | {' | '.join(cells)} |")


if __name__ == "__main__":
    main()
