"""Options shared by several commands, and the one place where errors become exit codes."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from ident.errors import IdentError


def _flags_show_no_value() -> None:
    """typer 0.2x prints every flag as ``--all <bool>``, as if it took a value, and every value as
    its type (``--tank <str>``, ``--bootstrap <int range>``, ``MANIFEST <path>``). A flag takes
    none, so its help shows none (typer's own ``--help`` included); an option's value shows what
    it is, ``--tank TANK``; an argument's name says it already; a choice shows its choices
    (``<shared|independent|emm>``)."""
    for kind in ("TyperOption", "TyperArgument"):
        parameter = getattr(typer.core, kind, None)
        original = getattr(parameter, "display_type", None)
        if original is None or getattr(original, "flags_show_no_value", False):
            continue

        def display_type(self: typer.core.TyperOption, ctx: object, original=original) -> str:
            if getattr(self, "is_flag", False):
                return ""
            shown = original(self, ctx)
            if "|" in shown or not self.name:
                return shown
            if isinstance(self, typer.core.TyperArgument):
                return ""
            return self.metavar or self.name.upper()

        display_type.flags_show_no_value = True  # type: ignore[attr-defined]
        parameter.display_type = display_type


_flags_show_no_value()

DEFAULT_DATA = Path("cfd_data") / "appendix_b.csv"
DEFAULT_MODELS = Path("fitted_models")


def input_or_shipped(value: Path | None) -> Path | None:
    """A shipped input's repository path (``cfd_data/appendix_b.csv``) in a folder that lacks it:
    the package's copy, said on stderr. Any other path as given."""
    from ident.shipped import input_or_shipped as found

    read = None if value is None else found(value)
    if read != value:
        typer.echo(f"note: no {value.as_posix()} in this folder: reading the copy shipped with ident", err=True)
    return read


DataOption = Annotated[
    Path,
    typer.Option(
        "--data",
        help="Harmonic CSV in the Appendix-B format (see cfd_data/README.md); without one here, the copy shipped "
        "with ident.",
        show_default=True,
        callback=input_or_shipped,
    ),
]
ModelsOption = Annotated[Path, typer.Option("--models", help="Folder of fitted model JSON files.", show_default=True)]


class Axis(StrEnum):
    """The motion whose resultant moment is analysed: pitch (G_Ms) or roll (G_Ls)."""

    pitch = "pitch"
    roll = "roll"


def say_which_models(folder: Path) -> None:
    """On stderr, once a command has done its work: the models it read
    (:func:`ident.models.document.describe_models`).
    A folder that does not load says nothing here: the command's own reading reports it."""
    from ident.models.document import describe_models, load_models

    try:
        models = load_models(folder)
    except IdentError:
        return
    for line in describe_models(folder, models):
        typer.echo(line, err=True)


#: Library parameter names whose flag is not ``--`` + the name with ``_`` as ``-``.
FLAGS = {"file_format": "--format", "kind": "--model", "user_weights": "--weights", "refine": "--no-refine"}


class _Flags(dict):
    """The flag of a library parameter name (see :class:`ident.errors.IdentError`)."""

    def get(self, name: str, default: object = None) -> str:  # type: ignore[override]
        return FLAGS.get(name, "--" + name.replace("_", "-"))


def error_text(exc: IdentError) -> str:
    """The message of a library error, with its parameters spelled as this command's flags, on one
    line: a line break in a name the message quotes (a file, a tank) is shown as ``\\n``."""
    return exc.text(_Flags()).replace("\r", "\\r").replace("\n", "\\n")


@contextmanager
def exit_on_error() -> Iterator[None]:
    """Turn an :class:`IdentError` into ``error: <message>`` on stderr and exit code 1."""
    try:
        yield
    except IdentError as exc:
        typer.echo(f"error: {error_text(exc)}", err=True)
        raise typer.Exit(code=1) from None
