"""ident: system identification of propellant-sloshing transfer functions from CFD harmonic data.

Public API::

    from ident import load_harmonic_csv, fit_rational, load_model, TransferFunction

The names are imported when first used (PEP 562), so that ``import ident`` and the command
line start without loading the numerical libraries that a command does not need.
"""

from __future__ import annotations

from ident._lazy import lazy_getattr
from ident.errors import DataError as DataError
from ident.errors import FitError as FitError
from ident.errors import IdentError as IdentError
from ident.errors import ModelSpecError as ModelSpecError
from ident.errors import PadeWarning as PadeWarning
from ident.errors import SchemaError as SchemaError
from ident.version import __version__ as __version__

#: Public name → the module that defines it.
_LAZY = {
    "complex_response": "ident.data",
    "frequency_means": "ident.data",
    "load_harmonic_csv": "ident.data",
    "select_channel": "ident.data",
    "FitOptions": "ident.fit",
    "FitResult": "ident.fit",
    "Structure": "ident.fit",
    "fit_rational": "ident.fit",
    "levy": "ident.fit",
    "sanathanan_koerner": "ident.fit",
    "ModelDocument": "ident.models",
    "TransferFunction": "ident.models",
    "load_model": "ident.models",
    "load_models": "ident.models",
    "save_model": "ident.models",
    "fit_channel": "ident.pipeline",
    "load_source": "ident.source",
    "paper_documents": "ident.paper.documents",
}

__all__ = sorted(
    [
        *_LAZY,
        "DataError",
        "FitError",
        "IdentError",
        "ModelSpecError",
        "PadeWarning",
        "SchemaError",
        "__version__",
    ]
)


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


def __dir__() -> list[str]:
    return __all__
