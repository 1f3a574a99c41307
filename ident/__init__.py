"""ident: system identification of propellant-sloshing transfer functions from CFD harmonic data.

Public API::

    from ident import load_harmonic_csv, fit_rational, load_model, TransferFunction
"""

from ident.data import complex_response, frequency_means, load_harmonic_csv, select_channel
from ident.errors import ConvergenceWarning, DataError, FitError, IdentError, ModelSpecError, SchemaError
from ident.fit import FitOptions, FitResult, Structure, fit_rational, levy, sanathanan_koerner
from ident.models import ModelDocument, TransferFunction, load_model, save_model
from ident.pipeline import fit_channel, load_source, paper_documents
from ident.version import __version__

__all__ = [
    "ConvergenceWarning",
    "DataError",
    "FitError",
    "FitOptions",
    "FitResult",
    "IdentError",
    "ModelDocument",
    "ModelSpecError",
    "SchemaError",
    "Structure",
    "TransferFunction",
    "__version__",
    "complex_response",
    "fit_channel",
    "fit_rational",
    "frequency_means",
    "levy",
    "load_harmonic_csv",
    "load_model",
    "load_source",
    "paper_documents",
    "sanathanan_koerner",
    "save_model",
    "select_channel",
]
