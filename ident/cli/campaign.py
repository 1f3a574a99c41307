"""``ident campaign``: every run of a CFD campaign manifest to rows of one harmonic CSV."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ident.cli.options import error_text, exit_on_error
from ident.errors import DataError


def campaign(
    manifest: Annotated[
        Path, typer.Argument(metavar="MANIFEST", help="Manifest CSV, one row per CFD run (see cfd_data/README.md).")
    ],
    out: Annotated[Path, typer.Option(help="Harmonic CSV to create or update.")],
    workers: Annotated[
        int | None, typer.Option(min=1, help="Local worker processes (default: the available cores).")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="A dask.distributed scheduler, tcp://host:port (needs ident\\[dask]).")
    ] = None,
    replace: Annotated[bool, typer.Option("--replace", help="Recompute every run and replace its rows.")] = False,
    report: Annotated[
        Path | None, typer.Option(help="Folder for the quality report (quality.csv and index.html).")
    ] = None,
) -> None:
    """Extract amplitude and phase at ω for every run and channel of a campaign.

    Each run's files are read once for all its channels. Rows already in OUT whose run's files
    hash the same are kept, not recomputed. A run that fails does not stop the others: the good
    rows are written, then the failures are listed and the exit code is 1.
    """
    from ident._parallel import available_cores, dask_executor, local_executor
    from ident.campaign import run_campaign
    from ident.cli.progress import progress_bar

    with exit_on_error():
        if scheduler is not None and workers is not None:
            raise DataError("give --workers or --scheduler, not both: a cluster has its own workers")
        execute = dask_executor(scheduler) if scheduler else local_executor(workers or available_cores())
        with progress_bar("runs") as bar:
            result = run_campaign(manifest, out, execute, replace, on_done=bar.advance, on_start=bar.total)
        if report is not None:
            from ident.report.quality import write_quality_report

            write_quality_report(report, result.quality)
            typer.echo(f"quality report: {report / 'index.html'}")
        typer.echo(
            f"{result.computed} run(s) extracted, {result.kept} kept (files unchanged), {len(result.failures)} failed"
        )
        if result.written:
            typer.echo(f"wrote {result.written}")
        else:
            typer.echo(f"{out} unchanged" if out.exists() else f"{out} not written: no rows")
        for quality in result.quality:
            for warning in filter(None, str(quality["warnings"]).split("; ")):
                typer.echo(f"  warning: {quality['run']} {quality['channel']}: {warning}", err=True)
        for run, failure in result.failures:
            where = DataError(f"{manifest}, line {run.line} ({run.path}): ")
            typer.echo(f"error: {error_text(where)}{error_text(failure)}", err=True)
        if result.failures:
            raise typer.Exit(code=1)
