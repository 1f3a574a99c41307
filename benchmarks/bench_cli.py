"""Benchmark: start-up of the command line against its floor, ``import typer, rich.console``.

Run from the repository root: ``python benchmarks/bench_cli.py [--runs N]``. Each command and
the floor run N times (default 5), interleaved so that a busy moment hits them alike; the table
gives the minimum wall time of each and its ratio to the floor's minimum, measured in this run.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLOOR = [sys.executable, "-c", "import typer, rich.console"]
COMMANDS = {
    "ident --help": ["--help"],
    "ident --version": ["--version"],
    "ident schema": ["schema"],
    "ident table": ["table"],
}


def _seconds(argv: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    runs = parser.parse_args().runs
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    times: dict[str, list[float]] = {"floor": [], **{name: [] for name in COMMANDS}}
    for _ in range(runs):
        times["floor"].append(_seconds(FLOOR))
        for name, args in COMMANDS.items():
            times[name].append(_seconds([sys.executable, "-m", "ident", *args]))
    floor = min(times["floor"])
    print(f"| command | min of {runs} s | × floor |")
    print("|---|---|---|")
    print(f"| `python -c 'import typer, rich.console'` (floor) | {floor:.3f} | 1.0 |")
    for name in COMMANDS:
        print(f"| `{name}` | {min(times[name]):.3f} | {min(times[name]) / floor:.1f} |")


if __name__ == "__main__":
    main()
