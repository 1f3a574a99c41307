"""Benchmark: ``ident campaign`` on 24 runs × 10⁶ samples, at 1, 2 and all workers.

Run from the repository root: ``python benchmarks/bench_campaign.py [--samples N] [--runs R]``.
It writes a campaign of STAR-CCM+ monitor CSVs with 3 channels per run (not timed), then times,
through the command line and from a fresh output each time:

- ``ident campaign`` with ``--workers 1``, ``2`` and all cores: wall time, time per run, and the
  speed-up against one worker;
- ``ident ingest`` of one channel of one run, the cost that a campaign replaces three times per
  run (one call per channel, each reading the run's file again).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ident._parallel import available_cores
from ident.data.synthetic import write_campaign
from ident.models.transfer_function import TransferFunction

MODELS = {
    "Fsx": TransferFunction([50.0, 300.0], [1.0, 0.8, 4.0]),
    "Fsz": TransferFunction([1183.0, 0.0, -722.3]),
    "Msy": TransferFunction([7571.0, 1664.0, 5.256e4], [1.0, 3.062, 10.79, 13.71], 0.2),
}
OMEGAS = [1.26, 1.57, 2.09, 2.51, 3.14, 3.7]
SAMPLES_PER_PERIOD = 200.0


def _ident(*args: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ident", *args], check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000, help="samples per run")
    parser.add_argument("--runs", type=int, default=24, help="runs (a multiple of 12)")
    options = parser.parse_args()
    amplitudes = [10.0, 20.0]
    tanks = {f"tank{k}": "starccm" for k in range(options.runs // (len(OMEGAS) * len(amplitudes)))}
    periods = options.samples / SAMPLES_PER_PERIOD
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        manifest = write_campaign(
            folder, MODELS, OMEGAS, amplitudes, tanks, periods=periods, samples_per_period=SAMPLES_PER_PERIOD
        )
        runs = len(manifest.read_text().splitlines()) - 1
        size = sum(p.stat().st_size for p in folder.glob("*.csv")) / runs / 1e6
        print(f"campaign: {runs} runs × {len(MODELS)} channels, ~{options.samples:.0e} samples and {size:.0f} MB each")
        print("| workers | wall s | s per run | speed-up |")
        print("|---|---|---|---|")
        base = None
        for workers in sorted({1, 2, available_cores()}):
            out = folder / f"out_{workers}.csv"
            seconds = _ident("campaign", str(manifest), "--out", str(out), "--workers", str(workers))
            base = base or seconds
            print(f"| {workers} | {seconds:.1f} | {seconds / runs:.2f} | {base / seconds:.2f}× |")
        first = manifest.read_text().splitlines()[1].split(",")
        ingest = _ident(
            "ingest", str(folder / first[0]), "--format", "starccm", "--column", first[-3], "--tank", first[2],
            "--channel", "Fsx", "--amplitude-deg", first[4], "--omega-rad-s", first[5], "--out",
            str(folder / "ingest.csv"),
        )  # fmt: skip
        print(f"`ident ingest` of one channel of one run: {ingest:.2f} s (3 channels: {3 * ingest:.2f} s per run)")


if __name__ == "__main__":
    main()
