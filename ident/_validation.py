"""One way to say what pydantic found wrong, for every file ident validates."""

from __future__ import annotations

from pydantic import ValidationError


def first_error(exc: ValidationError, whole: str = "(file)") -> tuple[str, str]:
    """``(field, message)`` of the first validation error; ``field`` is dotted (``a.b.0``)."""
    error = exc.errors()[0]
    return ".".join(str(part) for part in error["loc"]) or whole, error["msg"]
