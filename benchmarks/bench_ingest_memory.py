"""Benchmark: peak memory of ``ident ingest`` against ``pandas.read_csv`` of the same file.

Run from the repository root: ``python benchmarks/bench_ingest_memory.py [--samples N]``
(default 10⁷, a 0.3 GB STAR-CCM+ CSV; writing it takes about a minute and is not timed). Each
measurement is a fresh process that reports its own peak resident set (``ru_maxrss``), so
neither inherits the other's memory. It also prints the row, to show the numbers.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ident.data.synthetic import simulate_history
from ident.models.transfer_function import TransferFunction

PEAK = "import resource, sys; print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)"


def _peak_mib(code: str) -> tuple[float, str]:
    done = subprocess.run([sys.executable, "-c", f"{code}\n{PEAK}"], capture_output=True, text=True, check=True)
    return int(done.stderr.strip().splitlines()[-1]) / 1024, done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000_000)
    samples = parser.parse_args().samples
    omega = 2.09
    t, _, f = simulate_history(TransferFunction([1183.0, 0.0, -722.3]), 10.0, omega,
                               samples / 200 * 2 * np.pi / omega, seed=1)  # fmt: skip
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "star.csv"
        with open(path, "w", encoding="utf-8") as handle:
            handle.write('"Physical Time: Physical Time (s)","Fz Monitor: Force (N)"\n')
            np.savetxt(handle, np.column_stack([t[:samples], f[:samples]]), delimiter=",", fmt="%.9E")
        out = Path(folder) / "row.csv"
        pandas, _ = _peak_mib(f"import pandas; pandas.read_csv({str(path)!r}, skipinitialspace=True)")
        ingest, printed = _peak_mib(
            "import sys; from ident.cli.main import run\n"
            f"sys.argv = ['ident', 'ingest', {str(path)!r}, '--format', 'starccm', '--column', 'Fz Monitor', "
            f"'--tank', 'lox', '--channel', 'Fsz', '--omega-rad-s', '{omega}', '--amplitude-deg', '10', "
            f"'--out', {str(out)!r}]\n"
            "try:\n    run()\nexcept SystemExit:\n    pass"
        )
        size = path.stat().st_size / 2**20
        print(f"history: {samples:.0e} samples, {size:.0f} MiB")
        print("| process | peak RSS, MiB | × pandas |")
        print("|---|---|---|")
        print(f"| `pandas.read_csv` alone | {pandas:.0f} | 1.00 |")
        print(f"| `ident ingest` | {ingest:.0f} | {ingest / pandas:.2f} |")
        print(printed.strip())


if __name__ == "__main__":
    main()
