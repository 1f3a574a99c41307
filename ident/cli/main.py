"""The ``ident`` command: a thin layer over the library, one file per command."""

from __future__ import annotations

import gc
import os
import signal
import sys
import warnings
from typing import Annotated

import typer

from ident._allocator import reuse_freed_memory
from ident.cli.analysis import fsc, resultant
from ident.cli.campaign import campaign
from ident.cli.export import export, sample, schema
from ident.cli.fit import fit
from ident.cli.ingest import ingest
from ident.cli.rebuild import rebuild
from ident.cli.report import plot, report
from ident.cli.table import table
from ident.cli.validate import validate
from ident.version import __version__

app = typer.Typer(
    name="ident",
    help="System identification of propellant-sloshing transfer functions from CFD harmonic data.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.command()(fit)
app.command()(ingest)
app.command()(campaign)
app.command()(table)
app.command()(rebuild)
app.command()(report)
app.command()(plot)
app.command()(export)
app.command()(schema)
app.command()(sample)
app.command()(resultant)
app.command()(fsc)
app.command()(validate)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ident {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress bars (as IDENT_QUIET=1), e.g. ident -q fit --all.")
    ] = False,
) -> None:
    """System identification of propellant-sloshing transfer functions from CFD harmonic data."""
    if quiet:
        from ident.cli.progress import QUIET

        QUIET["on"] = True


class Interrupted(BaseException):
    """SIGINT or SIGTERM. Not a KeyboardInterrupt, which click would turn into "Aborted!" and exit 1."""

    def __init__(self, signal_number: int) -> None:
        super().__init__(signal_number)
        self.signal_number = signal_number


def _interrupt(signal_number: int, _frame: object) -> None:
    raise Interrupted(signal_number)


def run() -> None:
    """The console script: ``app``, with Ctrl-C and SIGTERM as one line and exit 128 + signal.

    The exception unwinds through every ``finally``, so temporary files are removed and no
    output is left half-written (see :func:`ident._files.write_text_atomic`). The C allocator
    keeps the memory of freed arrays for the next ones (:func:`ident._allocator.reuse_freed_memory`).
    """
    reuse_freed_memory()
    try:
        _run_app()
    finally:
        # the command is over: the interpreter's final garbage collection would now walk every
        # object that numpy, pandas, matplotlib and pydantic made, a noticeable share of a short
        # command. Frozen objects are not walked; the exit frees them all anyway.
        gc.freeze()


#: The warnings printed so far by this command: each once, however often its cause is met (a
#: model read twice, by the data check and by the computation, names its unstable pole once).
_PRINTED_WARNINGS: set[str] = set()


def _one_line_warning(message: Warning | str, category: type[Warning], *_: object, **__: object) -> None:
    """A warning as ``warning: <message>`` on stderr, one line and once: never Python's file,
    line and source, nor a raw numpy RuntimeWarning."""
    text = " ".join(str(message).split())
    if issubclass(category, RuntimeWarning):
        text = f"numerical: {text}"
    if text not in _PRINTED_WARNINGS:
        _PRINTED_WARNINGS.add(text)
        print(f"warning: {text}", file=sys.stderr)


def _run_app() -> None:
    _PRINTED_WARNINGS.clear()  # a new command (tests run several in one process)
    warnings.showwarning = _one_line_warning
    # typer vendors its own click (typer._click) in newer versions: take the classes from typer
    usage_error, click_exception = (
        next(c for c in typer.BadParameter.__mro__ if c.__name__ == name) for name in ("UsageError", "ClickException")
    )
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        code = app(prog_name="ident", standalone_mode=False)
    except Interrupted as stop:
        name = "interrupted" if stop.signal_number == signal.SIGINT else "terminated"
        print(f"error: {name}; files being written were left as they were", file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
        # everything of ours has unwound; the interpreter's exit handlers have not, and Python
        # 3.11's concurrent.futures one can raise "Bad file descriptor" on a pool whose workers
        # were just terminated (a traceback after our one line, seen once in 20 runs)
        os._exit(128 + stop.signal_number)
    except usage_error as exc:  # one "error:" line, as for every other error, then the hint
        if type(exc).__name__ == "NoArgsIsHelpError":  # bare `ident`: the help was printed
            sys.exit(0)
        print(f"error: {exc.format_message()}", file=sys.stderr)
        if exc.ctx is not None:
            print(f"Try '{exc.ctx.command_path} --help' for help.", file=sys.stderr)
        sys.exit(exc.exit_code)
    except click_exception as exc:
        print(f"error: {exc.format_message()}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except typer.Abort:
        print("error: aborted", file=sys.stderr)
        sys.exit(1)
    except Exception as exc:  # a bug, not bad input: still one line, and the traceback on request
        if os.environ.get("IDENT_DEBUG"):
            raise
        message = " ".join(str(exc).split())[:300]
        print(f"error: internal error ({type(exc).__name__}: {message}); rerun with IDENT_DEBUG=1 for the "
              "traceback and please report it", file=sys.stderr)  # fmt: skip
        sys.exit(70)  # EX_SOFTWARE
    sys.exit(code if isinstance(code, int) else 0)
