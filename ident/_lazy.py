"""PEP 562 lazy names for a package: a name's module is imported when the name is first used.

Why: ``import ident`` and the command line should not load the numerical libraries that a
command does not need (scipy.optimize, lmfit, pandas, matplotlib), yet ``from ident import
fit_rational`` must keep working.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_getattr(package: str, names: dict[str, str], namespace: dict[str, Any]) -> Callable[[str], Any]:
    """The module-level ``__getattr__`` of ``package``.

    ``names`` maps each public name to the module that defines it; on first use the name is
    imported from there and stored in ``namespace`` (the package's ``globals()``), so that the
    next use is an ordinary attribute lookup.
    """

    def __getattr__(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(names[name]), name)
        namespace[name] = value
        return value

    return __getattr__
