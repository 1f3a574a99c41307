"""Fitting transfer functions to harmonic data."""

from ident.fit.linear import levy, sanathanan_koerner
from ident.fit.optimize import FitOptions, FitResult, default_max_delay, fit_rational
from ident.fit.structure import Structure, parse_delay, resolve_structure, table2_preset
from ident.fit.uncertainty import FittedParameter

__all__ = [
    "FitOptions",
    "FitResult",
    "FittedParameter",
    "Structure",
    "default_max_delay",
    "fit_rational",
    "levy",
    "parse_delay",
    "resolve_structure",
    "sanathanan_koerner",
    "table2_preset",
]
