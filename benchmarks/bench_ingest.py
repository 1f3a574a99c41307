"""Benchmark: ingest a 10⁶-sample CFD history (target < 2 s), read from file to harmonic row.

Run from the repository root: ``python benchmarks/bench_ingest.py``. Writes the histories to a
temporary folder first (not timed), then times ``ident.ingest`` on each format and prints a
table with the machine it ran on.
"""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from ident.data.synthetic import simulate_history, write_openfoam_dat, write_openfoam_forces_dat, write_starccm_csv
from ident.ingest import Motion, append_row, harmonic_row
from ident.models.transfer_function import TransferFunction

SAMPLES = 1_000_000


def main(repeats: int = 3) -> None:
    model = TransferFunction([1183.0, 0.0, -722.3])
    omega = 2.09
    duration = SAMPLES / 200 * (2 * np.pi / omega)
    t, _, f = simulate_history(model, 10.0, omega, duration, seed=1)
    t, f = t[:SAMPLES], f[:SAMPLES]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"history: {t.size} samples, {duration / (2 * np.pi / omega):.0f} periods")
    print("| format | read + extract + write, median s |")
    print("|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        files = {
            "csv": (Path(folder) / "h.csv", "F"),
            "starccm": (Path(folder) / "star.csv", "Fz Monitor: Force (N)"),
            "openfoam": (Path(folder) / "force.dat", "total_z"),
            "openfoam (old forces.dat)": (Path(folder) / "forces.dat", "force.total_z"),
        }
        np.savetxt(files["csv"][0], np.column_stack([t, f]), delimiter=",", header="time,F", comments="", fmt="%.9g")
        write_starccm_csv(str(files["starccm"][0]), t, {"Fz Monitor: Force (N)": f})
        vectors = np.column_stack([0 * f, 0 * f, f])
        write_openfoam_dat(str(files["openfoam"][0]), t, vectors)
        write_openfoam_forces_dat(str(files["openfoam (old forces.dat)"][0]), t, vectors, vectors)
        for file_format, (path, column) in files.items():
            times = []
            for k in range(repeats):
                out = Path(folder) / f"out_{file_format}_{k}.csv"
                start = time.perf_counter()
                reader = file_format.split()[0]
                row, _, _ = harmonic_row([path], reader, column, "lox", "Fsz", "pitch", Motion(omega, 10.0), "N")
                append_row(out, row)
                times.append(time.perf_counter() - start)
            print(f"| {file_format} | {statistics.median(times):.2f} |")


if __name__ == "__main__":
    main()
