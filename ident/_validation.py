"""One way to say what pydantic found wrong, for every file ident validates."""

from __future__ import annotations

import os
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from ident._files import load_yaml
from ident.errors import DataError

Document = TypeVar("Document", bound=BaseModel)


def first_error(exc: ValidationError, whole: str = "(file)") -> tuple[str, str]:
    """``(field, message)`` of the first validation error; ``field`` is dotted (``a.b.0``)."""
    error = exc.errors()[0]
    return ".".join(str(part) for part in error["loc"]) or whole, error["msg"]


def load_yaml_document(path: str | os.PathLike[str], model: type[Document]) -> Document:
    """A YAML or JSON file read (:func:`ident._files.load_yaml`) and validated as ``model``.

    Raises
    ------
    DataError
        naming the file and the first invalid field.
    """
    raw = load_yaml(path)
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        field, message = first_error(exc)
        raise DataError(f"{path}, field {field}: {message}") from None
