"""Benchmark: ``ident fit --all`` on a 4·10⁶-row harmonic CSV (issue #24's target: ≤ 20 s on 2 cores).

Run from the repository root: ``python benchmarks/bench_large_csv.py [--rows N]``. It writes one
channel (LOX Fsx, pitch: a slosh mode over a constant) as ``N`` rows (:func:`write_rows`) to a
temporary folder (not timed), then times the
command as a user runs it, in a fresh process, and prints a table with the machine it ran on:
the rows, the file size, the wall and CPU seconds of the command, and the fitted mode.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from _timing import timed_process

from ident.data.harmonic import harmonic_csv_text
from ident.models.transfer_function import TransferFunction

ROWS = 4_000_000
TRUE = TransferFunction([50.0, 300.0], [1.0, 0.8, 4.0])  # ωn 2 rad/s, ζ 0.2
OMEGAS = (1.05, 1.26, 1.57, 2.09, 2.51, 3.14)  # rad/s, Appendix B's pitch frequencies


def write_rows(path: Path, rows: int, seed: int = 1) -> None:
    """``rows`` rows of one channel: Appendix B's six pitch frequencies, each at ``rows/6`` distinct
    input amplitudes in 1–60°, the true response with 1 % complex noise (an amplitude sweep
    as dense as a campaign could ever hold, so that the cost is the rows, not the frequencies).
    Written one frequency at a time, so that the benchmark's own memory stays small."""
    rng = np.random.default_rng(seed)
    amplitudes = np.linspace(1.0, 60.0, rows // len(OMEGAS))
    with open(path, "w", encoding="utf-8") as handle:
        for k, omega in enumerate(OMEGAS):
            response = TRUE.freqresp(np.array([omega]))[0]
            noise = rng.standard_normal(amplitudes.size) + 1j * rng.standard_normal(amplitudes.size)
            noisy = response * (1 + 0.01 * noise)
            frame = pd.DataFrame({
                "tank": "lox", "motion": "pitch", "input_amplitude_deg": amplitudes, "omega_rad_s": omega,
                "channel": "Fsx", "output_amplitude": np.abs(noisy), "output_phase_deg": np.degrees(np.angle(noisy)),
                "output_unit": "N", "source_table": "synthetic",
            })  # fmt: skip
            text = harmonic_csv_text(frame)
            handle.write(text if k == 0 else text.split("\n", 1)[1])  # one header


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=ROWS)
    rows = parser.parse_args().rows
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as folder:
        data, out = Path(folder) / "large.csv", Path(folder) / "models"
        write_rows(data, rows)
        result, wall, cpu = timed_process(
            [sys.executable, "-m", "ident", "fit", "--all", "--data", str(data), "--out-dir", str(out)],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        if result.returncode != 0:
            sys.exit(f"ident fit failed ({result.returncode}): {result.stderr.strip()}")
        model = json.loads((out / "lox_Fsx.json").read_text())
        poles = np.roots(model["den"])
        mode = poles[np.argmax(poles.imag)]
        print("| rows | file MiB | wall s | CPU s | fitted ωn rad/s (true 2) | ζ (true 0.2) |")
        print("|---|---|---|---|---|---|")
        print(
            f"| {rows:,} | {data.stat().st_size / 2**20:.0f} | {wall:.1f} | {cpu:.1f} | {abs(mode):.4f} | "
            f"{-mode.real / abs(mode):.4f} |"
        )


if __name__ == "__main__":
    main()
