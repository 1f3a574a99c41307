"""Benchmark: time to build the HTML report for the 12 paper channels (target < 10 s).

Run from the repository root: ``python benchmarks/bench_report.py``. Prints one table row per
repeat and the median, with the machine it ran on.
"""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from ident.report.html import build_report

ROOT = Path(__file__).resolve().parents[1]


def main(repeats: int = 3) -> None:
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print("| repeat | channels | seconds |")
    print("|---|---|---|")
    times = []
    for k in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            page = build_report(ROOT / "cfd_data" / "appendix_b.csv", ROOT / "fitted_models", out)
            times.append(time.perf_counter() - start)
            channels = page.read_text().count('<section class="channel"')
        print(f"| {k + 1} | {channels} | {times[-1]:.2f} |")
    print(f"| median | | {statistics.median(times):.2f} |")


if __name__ == "__main__":
    main()
