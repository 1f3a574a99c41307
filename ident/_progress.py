"""Progress of the library's long steps, for a caller that shows it (the command line's bars).

A long step calls :func:`step_done` once per unit of work; the caller sets what that does for the
duration of a call with :func:`reporting`. A context variable, not a parameter threaded through
every layer between the command and the loop: progress is not part of any result. Work that runs
in other processes reports through the caller's own per-unit callbacks instead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

_callback: ContextVar[Callable[[], None] | None] = ContextVar("ident_progress", default=None)


@contextmanager
def reporting(callback: Callable[[], None]) -> Iterator[None]:
    """Within the block, each :func:`step_done` of this thread calls ``callback``."""
    token = _callback.set(callback)
    try:
        yield
    finally:
        _callback.reset(token)


def step_done() -> None:
    """One unit of a long step is done (a bootstrap replicate): tell the caller, if it asked."""
    callback = _callback.get()
    if callback is not None:
        callback()
