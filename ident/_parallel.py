"""Work on local worker processes that a Ctrl-C stops cleanly.

The workers ignore SIGINT: the terminal sends it to the whole process group, and only the
parent should answer it (with one line and exit 130, see :mod:`ident.cli.main`). SIGTERM ends
a worker silently. When the parent is interrupted, or fails, it cancels what has not started
and terminates the workers, instead of waiting for the tasks they are running.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import TypeVar

Item = TypeVar("Item")
Result = TypeVar("Result")


def available_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _ignore_interrupts() -> None:
    # forked workers inherit the parent's handlers; SIGTERM, which the parent sends to stop
    # them, must simply end them, without the parent's one-line message or a traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def map_in_processes(
    task: Callable[[Item], Result],
    items: Sequence[Item],
    workers: int,
    on_done: Callable[[], None] | None = None,
) -> list[Result]:
    """``[task(item) for item in items]``, on up to ``workers`` processes, in the items' order.

    With one worker, or one item, the tasks run here, in series. ``on_done`` is called once
    per finished task (a progress bar).
    """
    done = on_done or (lambda: None)
    if workers <= 1 or len(items) <= 1:
        results = []
        for item in items:
            results.append(task(item))
            done()
        return results
    pool = ProcessPoolExecutor(max_workers=min(workers, len(items)), initializer=_ignore_interrupts)
    try:
        futures = [pool.submit(task, item) for item in items]
        for _ in as_completed(futures):
            done()
        results = [future.result() for future in futures]
    except BaseException:
        running = list((getattr(pool, "_processes", None) or {}).values())  # no public API stops a task
        pool.shutdown(wait=False, cancel_futures=True)
        for process in running:
            process.terminate()
        raise
    pool.shutdown()
    return results
