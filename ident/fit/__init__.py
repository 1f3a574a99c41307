"""Fitting transfer functions to harmonic data.

The names are imported when first used (PEP 562): importing one light submodule, such as
:mod:`ident.fit.structure` for the Table 2 presets, then does not load scipy.optimize through
this package's ``__init__`` (0.2 s that the report's parent process does not need).
"""

from __future__ import annotations

from ident._lazy import lazy_getattr

#: Public name → the submodule that defines it.
_LAZY = {
    "FitOptions": "ident.fit.optimize",
    "FitResult": "ident.fit.optimize",
    "FittedParameter": "ident.fit.uncertainty",
    "Structure": "ident.fit.structure",
    "default_max_delay": "ident.fit.optimize",
    "fit_rational": "ident.fit.optimize",
    "levy": "ident.fit.linear",
    "parse_delay": "ident.fit.structure",
    "resolve_structure": "ident.fit.structure",
    "sanathanan_koerner": "ident.fit.linear",
    "table2_preset": "ident.fit.structure",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


def __dir__() -> list[str]:
    return __all__
