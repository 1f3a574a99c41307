"""The ``ident`` command: a thin layer over the library, one file per command."""

from __future__ import annotations

from typing import Annotated

import typer

from ident.cli.analysis import fsc, resultant
from ident.cli.export import export, sample, schema
from ident.cli.fit import fit
from ident.cli.ingest import ingest
from ident.cli.rebuild import rebuild
from ident.cli.report import plot, report
from ident.cli.table import table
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
app.command()(table)
app.command()(rebuild)
app.command()(report)
app.command()(plot)
app.command()(export)
app.command()(schema)
app.command()(sample)
app.command()(resultant)
app.command()(fsc)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ident {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """System identification of propellant-sloshing transfer functions from CFD harmonic data."""
