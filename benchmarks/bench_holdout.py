"""Held-out prediction: how well ``ident fit --all`` predicts CFD runs that it has not seen.

For each interior frequency of a (tank, motion) group, every row of the group at that
frequency is deleted from the CSV, as if that CFD run had never been made. ``ident fit --all``
is rerun on the reduced file through the CLI, with the options given on this script's
command line, and the refitted model of each channel predicts the complex mean at the deleted
frequency. Per channel the figure is

    e = ‖G_pred − Ḡ‖ / ‖Ḡ‖   over the channel's held-out frequencies,

Ḡ the per-frequency complex mean of the CFD rows. The groups are fitted independently of each
other, so one reduced file deletes a frequency from every group in which it is interior.

Run from the repository root::

    python benchmarks/bench_holdout.py                      # the default fit
    python benchmarks/bench_holdout.py --poles independent  # any ident fit options

It prints a table per channel, the median, and the wall time of the full-data fit.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ident.data.harmonic import complex_response, load_harmonic_csv
from ident.documents import model_filename
from ident.models.document import load_model

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "cfd_data" / "appendix_b.csv"


def interior_frequencies(table: pd.DataFrame) -> dict[tuple[str, str], list[float]]:
    """The interior frequencies of each (tank, motion) group: all but its lowest and highest."""
    return {
        (str(tank), str(motion)): sorted(rows["omega_rad_s"].unique())[1:-1]
        for (tank, motion), rows in table.groupby(["tank", "motion"], sort=False)
    }


def run_fit(data: Path, out_dir: Path, options: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "ident", "fit", "--all", "--data", str(data), "--out-dir", str(out_dir), *options],
        check=True,
        capture_output=True,
        cwd=ROOT,
    )
    return time.perf_counter() - start


def held_out_errors(options: list[str], data: Path = DATA) -> tuple[dict[tuple[str, str], float], float]:
    """e per (tank, channel) under the held-out protocol, and the full-data fit's wall time."""
    table = load_harmonic_csv(data)
    table = table.assign(G=complex_response(table))
    interior = interior_frequencies(table)
    errors: dict[tuple[str, str], list[complex]] = {}
    with tempfile.TemporaryDirectory() as scratch:
        seconds = run_fit(data, Path(scratch) / "full", options)
        for omega in sorted({w for ws in interior.values() for w in ws}):
            drop = np.zeros(len(table), dtype=bool)
            for (tank, motion), ws in interior.items():
                if omega in ws:
                    drop |= (table["tank"] == tank) & (table["motion"] == motion) & (table["omega_rad_s"] == omega)
            reduced = Path(scratch) / f"without_{omega}.csv"
            table.loc[~drop].drop(columns="G").to_csv(reduced, index=False)
            out = Path(scratch) / f"models_{omega}"
            run_fit(reduced, out, options)
            for (tank, channel), rows in table.loc[drop].groupby(["tank", "channel"], sort=False):
                model = load_model(out / model_filename(str(tank), str(channel)))
                mean = complex(rows["G"].mean())
                predicted = complex(model.freqresp(np.array([omega]))[0])
                errors.setdefault((str(tank), str(channel)), []).append((predicted, mean))
    result = {}
    for key, pairs in errors.items():
        predicted, mean = np.array(pairs).T
        result[key] = float(np.linalg.norm(predicted - mean) / np.linalg.norm(mean))
    return result, seconds


def main() -> None:
    options = sys.argv[1:]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"options: ident fit --all {' '.join(options)}".rstrip())
    errors, seconds = held_out_errors(options)
    print("| tank | channel | held-out e |")
    print("|---|---|---|")
    for (tank, channel), e in errors.items():
        print(f"| {tank} | {channel} | {e:.3f} |")
    print(f"| median of {len(errors)} | | {statistics.median(errors.values()):.3f} |")
    print(f"full-data `ident fit --all`: {seconds:.2f} s wall")


if __name__ == "__main__":
    main()
