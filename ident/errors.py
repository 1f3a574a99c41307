"""Exceptions raised by ident.

The library raises; only the command line turns an :class:`IdentError` into a one-line
message and a non-zero exit. Each subclass also derives from the matching built-in exception,
so callers that catch ``ValueError`` keep working.
"""


class IdentError(Exception):
    """Base class of every error that ident raises on purpose.

    A message about an argument names it as ``{option}``, with the argument's library name in
    ``options``: ``ModelSpecError("{delay} must be …", delay="delay")``. The library's text says
    ``delay``; the command line says ``--delay`` (:meth:`text` with its own names). So the library
    speaks of its parameters, and only the CLI of its flags.
    """

    def __init__(self, message: str, **options: str) -> None:
        super().__init__(message)
        self.template = message
        self.options = options

    def text(self, names: dict[str, str] | None = None) -> str:
        """The message with each ``{option}`` spelled by ``names`` (default: the library's name)."""
        message = self.template
        for key, value in self.options.items():  # replace, not format: the rest may hold a user's braces
            message = message.replace("{" + key + "}", (names if names is not None else {}).get(value, value))
        return message

    def __str__(self) -> str:
        return self.text()


class DataError(IdentError, ValueError):
    """Input data is malformed: a bad file, row or field."""


class ModelSpecError(IdentError, ValueError):
    """A model structure or option cannot be used with the data at hand."""


class SchemaError(IdentError, ValueError):
    """A model JSON document does not follow the published schema."""


class OutputError(IdentError, OSError):
    """A file could not be written (the old file, if any, is left as it was)."""


class WorkerLostError(IdentError, RuntimeError):
    """A worker process died from outside (the kernel's OOM killer, a kill): not ident's error."""


class FitError(IdentError, RuntimeError):
    """A fit failed to produce an acceptable model."""


class ModelWarning(UserWarning):
    """A model that is valid but suspect: a pole in the right half-plane (an unstable model)."""


class PadeWarning(UserWarning):
    """A delay was replaced by a Padé approximation; the message states its error bound."""
