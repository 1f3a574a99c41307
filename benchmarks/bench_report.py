"""Benchmark: ``ident report`` for the 12 paper channels, the whole command, cold and warm.

Run from the repository root: ``python benchmarks/bench_report.py [--runs N] [--vehicle]``.
Each run is a fresh process (``python -m ident report``) writing to a temporary folder.
"cold" runs with an empty cache folder (``IDENT_CACHE_DIR``: nothing rendered or fitted
before, as on a fresh machine); "warm" runs again on the cache that the cold run filled. The
runs alternate, so that a busy moment hits both alike. ``--vehicle`` adds the vehicle section
(``--vehicle cfd_data/example_vehicle.yaml``, as ``ident rebuild`` does). Prints one table row
per run, then the median and the range, with the machine it ran on.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _seconds(argv: list[str], cache: Path) -> float:
    start = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, cwd=ROOT, env={**os.environ, "IDENT_CACHE_DIR": str(cache)})
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--vehicle", action="store_true", help="add the vehicle section")
    arguments = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    extra = ["--vehicle", "cfd_data/example_vehicle.yaml"] if arguments.vehicle else []
    print(f"command: ident report {' '.join(extra)}".rstrip())
    print("| run | cold s | warm s |")
    print("|---|---|---|")
    cold, warm = [], []
    for k in range(arguments.runs):
        with tempfile.TemporaryDirectory() as scratch:
            argv = [sys.executable, "-m", "ident", "report", "--out", str(Path(scratch) / "out"), *extra]
            cache = Path(scratch) / "cache"
            cold.append(_seconds(argv, cache))
            warm.append(_seconds(argv, cache))
        print(f"| {k + 1} | {cold[-1]:.2f} | {warm[-1]:.2f} |")
    print(f"| median | {statistics.median(cold):.2f} | {statistics.median(warm):.2f} |")
    print(f"| range | {min(cold):.2f}–{max(cold):.2f} | {min(warm):.2f}–{max(warm):.2f} |")


if __name__ == "__main__":
    main()
