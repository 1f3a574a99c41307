"""Work on local worker processes that a Ctrl-C stops cleanly.

The workers ignore SIGINT: the terminal sends it to the whole process group, and only the
parent should answer it (with one line and exit 130, see :mod:`ident.cli.main`). SIGTERM ends
a worker silently. When the parent is interrupted, or fails, it cancels what has not started
and terminates the workers, instead of waiting for the tasks they are running.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from functools import partial
from typing import TypeVar

from ident.errors import DataError, WorkerLostError

#: prctl(2)'s request for the signal a process gets when its parent dies.
PR_SET_PDEATHSIG = 1

Item = TypeVar("Item")
Result = TypeVar("Result")


def available_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _ignore_interrupts(parent: int | None = None) -> None:
    # forked workers inherit the parent's handlers; SIGTERM, which the parent sends to stop
    # them, must simply end them, without the parent's one-line message or a traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if parent is not None:
        _end_with_parent(parent)


def _start_worker(parent: int, lent: int = 1) -> None:
    """A pool worker's start: it ignores interrupts (:func:`_ignore_interrupts`), and its tasks
    may fan out to ``lent`` workers of their own (:func:`fan_out`): its share of the workers
    that the pool's tasks, fewer than the workers asked for, leave idle."""
    global _spare
    _spare = lent
    _ignore_interrupts(parent)


def _end_with_parent(parent: int) -> None:
    """Have the kernel send this worker SIGTERM when its parent dies, by any signal, SIGKILL
    included (Linux's PR_SET_PDEATHSIG); without it a killed ``ident`` leaves its workers
    asleep forever. A parent that died before the request was made is checked for after it."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        os._exit(1)


#: The processes that the task running in this process may fan its own independent work out to
#: (:func:`fan_out`): those a map left idle where it ran its one task here (:func:`spare_workers`).
_spare = 1

_STOPS = {signal.SIGINT, signal.SIGTERM}
_starting_workers = False


def _in_a_new_worker() -> None:
    # the parent holds SIGINT and SIGTERM while it forks (see map_in_processes), and a worker is
    # born with them held: it takes its own handlers first, and only then lets them in
    if _starting_workers:
        _ignore_interrupts()
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOPS)


os.register_at_fork(after_in_child=_in_a_new_worker)


@contextmanager
def _forking_workers() -> Iterator[None]:
    """Hold SIGINT and SIGTERM while the pool forks its workers, and deliver them afterwards.

    A signal that lands during a fork meets the parent in the middle of it: in an at-fork
    callback, where the exception of :mod:`ident.cli.main`'s handler is ignored, and the signal
    with it; and the new worker runs the parent's handler until the pool's initializer replaces
    it. Held, the signal reaches the parent once the workers exist, as an ordinary interruption.
    """
    global _starting_workers
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS)
    _starting_workers = True
    try:
        yield
    finally:
        _starting_workers = False
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _on_one_blas_thread(task: Callable[[Item], Result], item: Item) -> Result:
    """``task(item)`` with each BLAS library on one thread.

    The processes already share the cores out, and a fit's matrices are small: OpenBLAS's
    threads on a 4 000 × 5 QR take more time than they save, then spin. Measured on a dense
    group (2 000 frequencies, ``ident fit --all --jobs 1``, 2 cores): 33.4 s wall and 32.4 s of
    CPU on one thread, against 36.6 s wall and 67.0 s of CPU on OpenBLAS's default two.
    """
    from threadpoolctl import threadpool_limits  # its import and probe cost only where tasks run

    with threadpool_limits(limits=1, user_api="blas"):
        return task(item)


def map_in_processes(
    task: Callable[[Item], Result],
    items: Sequence[Item],
    workers: int,
    on_done: Callable[[], None] | None = None,
) -> list[Result]:
    """``[task(item) for item in items]``, on up to ``workers`` processes, in the items' order.

    With one worker, or one item, the tasks run here, in series. Either way each task runs with
    one BLAS thread (:func:`_on_one_blas_thread`). ``on_done`` is called once per finished task
    (a progress bar). Where the items are fewer than the workers, each task is lent its share of
    the rest (:func:`spare_workers`): one item, all of them; 4 groups on 8 workers, 2 each.
    """
    done = on_done or (lambda: None)
    if workers <= 1 or len(items) <= 1:
        results = []
        with spare_workers(workers if len(items) == 1 else 1):  # one task: the idle workers are its own
            for item in items:
                results.append(_on_one_blas_thread(task, item))
                done()
        return results
    lent = max(1, workers // len(items))
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(items)), initializer=_start_worker, initargs=(os.getpid(), lent)
    )
    try:
        with _forking_workers():  # the workers are forked on the first submit
            futures = [pool.submit(_on_one_blas_thread, task, item) for item in items]
        for _ in as_completed(futures):
            done()
        results = [future.result() for future in futures]
    except BrokenProcessPool:
        pool.shutdown(wait=False, cancel_futures=True)
        raise WorkerLostError(
            f"a worker process was killed from outside (by the kernel's out-of-memory killer, or a kill) while "
            f"running {len(items)} tasks on {workers} processes: rerun with --jobs 1, or with more memory"
        ) from None
    except BaseException:
        running = list((getattr(pool, "_processes", None) or {}).values())  # no public API stops a task
        pool.shutdown(wait=False, cancel_futures=True)
        for process in running:
            process.terminate()
        raise
    pool.shutdown()
    return results


@contextmanager
def spare_workers(workers: int) -> Iterator[None]:
    """Let the work run inside fan its independent parts out to ``workers`` processes (:func:`fan_out`).

    :func:`map_in_processes` lends its workers to a lone task this way; a command that fits one
    unit itself (``ident fit --tank lox --channel Fsz``) lends it the ``--jobs`` it was given.
    """
    global _spare
    previous, _spare = _spare, workers
    try:
        yield
    finally:
        _spare = previous


def fan_out(task: Callable[[Item], Result], items: Sequence[Item]) -> list[Result]:
    """``[task(item) for item in items]``, on the workers lent by :func:`spare_workers` (none:
    here, in series, as in a pool's worker).

    For the independent parts of one unit of work (the candidates of one group's structure
    choice): where the units are fewer than the cores, the cores they leave idle share its
    parts. The results are the same bytes wherever a part runs: each task runs with one BLAS
    thread, as every task of :func:`map_in_processes` does.
    """
    workers = _spare
    if workers <= 1 or len(items) <= 1:
        return [task(item) for item in items]  # already on one BLAS thread, inside the map's task
    with spare_workers(1):  # the fan-out's own tasks fan out no further
        return map_in_processes(task, items, workers)


#: How a batch of independent tasks is run: ``execute(task, items, on_done)`` returns the results
#: in the items' order, calling ``on_done`` once per finished task.
Executor = Callable[[Callable, list, Callable[[], None]], list]


def local_executor(workers: int) -> Executor:
    """Run tasks on ``workers`` local processes (one: here, in series)."""

    def execute(task: Callable, items: list, on_done: Callable[[], None]) -> list:
        return map_in_processes(task, items, workers, on_done)

    return execute


def dask_executor(address: str) -> Executor:
    """Run tasks on the ``dask.distributed`` cluster at ``address``; a lost worker's tasks are
    rerun. Each task runs with one BLAS thread (:func:`_on_one_blas_thread`).

    Raises
    ------
    DataError
        when Dask is not installed (``pip install 'ident[dask]'``) or the scheduler cannot be reached.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise DataError("{s} needs Dask: pip install 'ident[dask]'", s="scheduler") from None

    def execute(task: Callable, items: list, on_done: Callable[[], None]) -> list:
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise DataError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        with client:
            # one BLAS thread per task, as on local workers: the same speed-up, the same arithmetic
            futures = client.map(partial(_on_one_blas_thread, task), items, pure=False, retries=2)
            for _ in as_completed(futures):
                on_done()
            return client.gather(futures)

    return execute
