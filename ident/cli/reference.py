"""The ``ident`` command as one click command: what the documentation's CLI reference is
generated from (mkdocs-click reads ``command``). Not imported by the command line itself."""

from __future__ import annotations

import typer

from ident.cli.main import app

command = typer.main.get_command(app)
