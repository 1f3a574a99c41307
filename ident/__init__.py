"""ident: system identification of propellant-sloshing transfer functions from CFD harmonic data.

Public API::

    from ident import fit, fit_all, FitSettings, load_model, save_model

``fit`` fits one channel and ``fit_all`` every channel of a harmonic CSV, into model documents
(:class:`ModelDocument`: the transfer function, its scores and provenance); ``load_model`` and
``save_model`` read and write them. ``ident.fit`` is the function: the package of the same name,
its engines, is reached as ``from ident.fit.… import …``.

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
from ident.fit import fit as fit
from ident.fit import fit_all as fit_all
from ident.version import __version__ as __version__

#: Public name → the module that defines it.
_LAZY = {
    "complex_response": "ident.data",
    "frequency_means": "ident.data",
    "load_harmonic_csv": "ident.data",
    "select_channel": "ident.data",
    "FitOptions": "ident.fit",
    "FitResult": "ident.fit",
    "FitSettings": "ident.fit",
    "ModelKind": "ident.fit",
    "Structure": "ident.fit",
    "fit_rational": "ident.fit",
    "levy": "ident.fit",
    "sanathanan_koerner": "ident.fit",
    "ModelDocument": "ident.models",
    "TransferFunction": "ident.models",
    "load_model": "ident.models",
    "load_models": "ident.models",
    "save_model": "ident.models",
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
        "fit",
        "fit_all",
    ]
)


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


def __dir__() -> list[str]:
    return __all__
