"""``python -m ident``: the same command as the ``ident`` console script."""

from ident.cli.main import app

app(prog_name="ident")
