"""Exceptions raised by ident.

The library raises; only the command line turns an :class:`IdentError` into a one-line
message and a non-zero exit. Each subclass also derives from the matching built-in exception,
so callers that catch ``ValueError`` keep working.
"""


class IdentError(Exception):
    """Base class of every error that ident raises on purpose."""


class DataError(IdentError, ValueError):
    """Input data is malformed: a bad file, row or field."""


class ModelSpecError(IdentError, ValueError):
    """A model structure or option cannot be used with the data at hand."""


class SchemaError(IdentError, ValueError):
    """A model JSON document does not follow the published schema."""


class OutputError(IdentError, OSError):
    """A file could not be written (the old file, if any, is left as it was)."""


class FitError(IdentError, RuntimeError):
    """A fit failed to produce an acceptable model."""


class PadeWarning(UserWarning):
    """A delay was replaced by a Padé approximation; the message states its error bound."""
