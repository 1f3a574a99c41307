"""Harmonic data: the row schema, the CSV loader and complex responses."""

from ident.data.harmonic import (
    complex_response,
    frequency_means,
    load_harmonic_csv,
    select_channel,
    validate_frame,
)
from ident.data.schema import COLUMNS, HarmonicRow

__all__ = [
    "COLUMNS",
    "HarmonicRow",
    "complex_response",
    "frequency_means",
    "load_harmonic_csv",
    "select_channel",
    "validate_frame",
]
