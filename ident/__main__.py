"""``python -m ident``: the same command as the ``ident`` console script."""

from ident.cli.main import run

run()
