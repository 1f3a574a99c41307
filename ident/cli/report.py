"""``ident report`` and ``ident plot``: the HTML fit report, and one Bode figure."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ident.cli.options import (
    DEFAULT_DATA,
    DEFAULT_MODELS,
    DataOption,
    ModelsOption,
    exit_on_error,
    input_or_shipped,
    say_which_models,
)
from ident.errors import ModelSpecError

DEFAULT_REPORTS = Path("reports")


def report(
    models: ModelsOption = DEFAULT_MODELS,
    data: DataOption = DEFAULT_DATA,
    out: Annotated[Path, typer.Option(help="Folder for index.html.")] = DEFAULT_REPORTS,
    vehicle: Annotated[
        Path | None,
        typer.Option(
            help="Vehicle file: adds the resultant moment, damping and FSC section.", callback=input_or_shipped
        ),
    ] = None,
    tanks: Annotated[
        Path | None,
        typer.Option(
            help="Tank file: the mechanical models checked against their tanks' geometry.", callback=input_or_shipped
        ),
    ] = None,
) -> None:
    """Write a self-contained HTML fit report (figures inline, no external resources)."""
    from ident.cli.progress import progress_bar
    from ident.models.tanks import load_tanks
    from ident.report.html import build_report  # matplotlib: only for the commands that draw

    with exit_on_error(), progress_bar("report: figures and comparison fits") as bar:
        tank_file = None if tanks is None else load_tanks(tanks)
        page = build_report(data, models, out, vehicle, on_done=bar.advance, tanks=tank_file)
    say_which_models(models)
    typer.echo(f"wrote {page}")


def plot(
    tank: Annotated[str, typer.Option(help="Tank name as it appears in the data.")],
    channel: Annotated[str, typer.Option(help="Channel name as it appears in the data.")],
    data: DataOption = DEFAULT_DATA,
    models: ModelsOption = DEFAULT_MODELS,
    out: Annotated[Path | None, typer.Option(help="Output file, .svg or .png (default <tank>_<channel>.svg).")] = None,
) -> None:
    """Save the Bode figure of one channel: CFD points, the paper's model and ours."""
    from ident.cli.progress import progress_bar
    from ident.report.plots import save_bode  # matplotlib: only for the commands that draw

    with exit_on_error():
        target = out or Path(f"{tank}_{channel}.svg")
        if target.suffix.lower() not in (".svg", ".png"):
            raise ModelSpecError(f"--out must end in .svg or .png, got {target.name!r}")
        with progress_bar(f"plot {tank}/{channel}"):
            written = save_bode(data, models, tank, channel, target)
    say_which_models(models)
    typer.echo(f"wrote {written}")
