"""What ``ident validate`` costs, and what it finds: a thin caller of :func:`ident.holdout.validate`.

Run from the repository root::

    python benchmarks/bench_validate.py                         # the default: shared, every scheme
    python benchmarks/bench_validate.py --model shared,independent
    python benchmarks/bench_validate.py --search-effort 1,2     # is the search converged?

It prints the machine, one table of held-out errors (a row per channel, a column per model kind
and scheme, the median and the worst), and the wall and CPU time of the validation on the
available cores: every model kind in one run, as ``ident validate --model shared,independent``
runs them (one pool of workers). The issue's target: shared and independent within 60 s on 2
cores.
With several ``--search-effort`` values each model kind is validated at each, side by side: a
converged search gives the same errors at 2 as at 1 (issue #25: the median within 0.02).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
from pathlib import Path

from ident._parallel import available_cores, local_executor
from ident.cli.validate import validation_table
from ident.holdout import SCHEMES, Validation, amplitude_floor, validate
from ident.source import load_source

DATA = Path(__file__).resolve().parents[1] / "cfd_data" / "appendix_b.csv"


def _cpu_seconds() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _since(wall: float, cpu: float) -> tuple[float, float]:
    """Wall and CPU seconds since ``wall`` (:func:`time.perf_counter`) and ``cpu`` (:func:`_cpu_seconds`)."""
    return time.perf_counter() - wall, _cpu_seconds() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="shared", help="model kinds, comma-separated")
    parser.add_argument("--schemes", default=",".join(SCHEMES), help="schemes, comma-separated")
    parser.add_argument("--jobs", type=int, default=available_cores())
    parser.add_argument("--search-effort", default="1", help="search efforts K, comma-separated")
    args = parser.parse_args()
    kinds, schemes = args.model.split(","), args.schemes.split(",")
    efforts = [int(k) for k in args.search_effort.split(",")]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    source = load_source(DATA, name="cfd_data/appendix_b.csv")
    results, timings = {}, []
    for effort in efforts:  # every model kind in one run, on one pool of workers, as `ident validate --model` does
        wall, cpu = time.perf_counter(), _cpu_seconds()
        errors = validate(source, kinds, schemes, local_executor(args.jobs), effort=effort).errors
        timings.append((",".join(kinds) + ("" if len(efforts) == 1 else f" K={effort}"), *_since(wall, cpu)))
        results |= {kind if len(efforts) == 1 else f"{kind} K={effort}": errors[kind] for kind in kinds}
    floor = amplitude_floor(source) if "amplitude" in schemes else {}
    merged = Validation(source.path, source.sha256, results, {label: {} for label in results}, floor)
    print(validation_table(merged))
    print(f"\n| model kinds | wall s ({args.jobs} jobs) | CPU s |\n|---|---|---|")
    for kind, wall, cpu in timings:
        print(f"| {kind} | {wall:.1f} | {cpu:.1f} |")


if __name__ == "__main__":
    main()
