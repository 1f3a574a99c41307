"""The transfer-function model and its JSON document."""

from ident.models.document import ModelDocument, json_schema, load_model, load_models, parse_model, save_model
from ident.models.formatting import format_polynomial, format_transfer_function
from ident.models.transfer_function import TransferFunction

__all__ = [
    "ModelDocument",
    "TransferFunction",
    "format_polynomial",
    "format_transfer_function",
    "json_schema",
    "load_model",
    "load_models",
    "parse_model",
    "save_model",
]
