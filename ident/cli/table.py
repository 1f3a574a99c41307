"""``ident table``: Table 2 side by side, the paper's models and ours."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from ident.cli.options import DEFAULT_DATA, DEFAULT_MODELS, DataOption, ModelsOption, exit_on_error, say_which_models


def table(
    data: DataOption = DEFAULT_DATA,
    models: ModelsOption = DEFAULT_MODELS,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Print the paper's Table 2 models beside ours, with R, r̄σ and errors on the same data."""
    from ident.comparison import format_comparison, table2_comparison
    from ident.source import load_source

    with exit_on_error():
        records = table2_comparison(load_source(data), models)
        if as_json:
            typer.echo(json.dumps(records, indent=2, ensure_ascii=False))
        else:
            typer.echo(format_comparison(records))
    say_which_models(models)
