"""Progress bars on stderr, only when stderr is a terminal and ``--quiet`` (or ``IDENT_QUIET=1``)
was not given: piped and CI output stays clean."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Bar:
    """A step counter: ``total(n)`` once the count is known, ``advance()`` once per step done."""

    _progress: Any = None
    _task: Any = None
    done: int = field(default=0)

    def total(self, n: int) -> None:
        if self._progress is not None:
            self._progress.update(self._task, total=n)

    def advance(self) -> None:
        self.done += 1
        if self._progress is not None:
            self._progress.advance(self._task)


#: Set by ``ident --quiet``: no bar at all.
QUIET = {"on": False}


def quiet() -> bool:
    return QUIET["on"] or os.environ.get("IDENT_QUIET", "") not in ("", "0")


@contextmanager
def progress_bar(description: str, total: int | None = None) -> Iterator[Bar]:
    """A rich progress bar on stderr, or a silent counter when stderr is not a terminal or the
    user asked for quiet. Without a ``total``, the bar pulses and shows the time elapsed."""
    if quiet() or not sys.stderr.isatty():
        yield Bar()
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=Console(stderr=True), transient=True) as shown:
        yield Bar(shown, shown.add_task(description, total=total))
