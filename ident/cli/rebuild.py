"""``ident rebuild``: regenerate every output that ships with the project."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ident.cli.options import exit_on_error


def rebuild(
    root: Annotated[Path, typer.Option(help="Project root to write below.")] = Path("."),
) -> None:
    """Rebuild cfd_data/appendix_b.csv and fitted_models/ (paper and ours) from the paper's text."""
    from ident.cli.progress import progress_bar
    from ident.rebuild import rebuild as rebuild_outputs  # matplotlib: only for the commands that draw

    with exit_on_error(), progress_bar("rebuild: fits, held-out folds, report (about 2 min)"):
        written = rebuild_outputs(root)
    for path in written:
        typer.echo(f"wrote {path}")
