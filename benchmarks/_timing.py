"""What the benchmarks share: a child process's wall and CPU seconds, the median time of
repeated calls, and the relative error of a fit.

The benchmarks run as scripts from the repository root (``python benchmarks/bench_….py``), so
this folder is on ``sys.path`` and they import it as ``_timing``.
"""

from __future__ import annotations

import compileall
import resource
import statistics
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

Result = TypeVar("Result")


def timed_process(argv: list[str], **run: Any) -> tuple[subprocess.CompletedProcess, float, float]:
    """``subprocess.run(argv, **run)``, its wall seconds, and its CPU seconds (user + system of
    the process and of every worker it waited for)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    result = subprocess.run(argv, **run)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return result, wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def compile_package(tree: Path) -> None:
    """Compile the ``ident`` package of checkout ``tree`` to bytecode, as ``pip install`` does, so
    that a timed run pays the imports a user pays, not the compiling that a machine with
    ``PYTHONDONTWRITEBYTECODE`` set (as this development machine has it) repeats on every run."""
    compileall.compile_dir(tree / "ident", quiet=1)


def median_time(function: Callable[[], Result], repeats: int) -> tuple[float, Result]:
    """The median wall seconds of ``repeats`` calls of ``function``, and what the last returned."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def relative_error(fitted: np.ndarray, target: np.ndarray) -> float:
    """‖fitted − target‖ / ‖target‖."""
    return float(np.linalg.norm(fitted - target) / np.linalg.norm(target))
