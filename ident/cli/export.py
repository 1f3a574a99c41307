"""``ident export``, ``ident schema`` and ``ident sample``: models for other tools."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from ident._files import write_text_atomic
from ident.cli.options import exit_on_error


def _emit(text: str, out: Path | None) -> None:
    if out is None:
        typer.echo(text, nl=False)
    else:
        typer.echo(f"wrote {write_text_atomic(out, text)}")


class ExportFormat(StrEnum):
    """The forms a model is exported in (ident.models.export)."""

    control = "control"
    scipy = "scipy"
    matlab = "matlab"
    statespace = "statespace"


def export(
    model: Annotated[Path, typer.Argument(metavar="MODEL", help="Model JSON file.")],
    file_format: Annotated[ExportFormat, typer.Option("--format", help="What to write the model as.")],
    pade_order: Annotated[
        int | None, typer.Option(min=1, max=20, help="Padé order for a delay (default: least with error ≤ 1e-3).")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Write to this file instead of stdout.")] = None,
) -> None:
    """Export a model as a python-control/scipy/MATLAB script or a state-space JSON."""
    from ident.models.document import load_model
    from ident.models.export import export_text

    with exit_on_error():
        document = load_model(model)
        description = f"{document.tank}/{document.channel}: {document.output.name} [{document.output.unit}] per " \
            f"{document.input.name} [{document.input.unit}], from {model.name}"  # fmt: skip
        text = export_text(document.transfer_function, file_format.value, document.omega_range(),  # type: ignore[arg-type]
                           pade_order, description)  # fmt: skip
        _emit(text, out)


class SchemaKind(StrEnum):
    """The published schemas: a model file, a mechanical model (a model file's ``emm`` block), a
    campaign manifest row, a resultant record, a model set."""

    model = "model"
    emm = "emm"
    manifest = "manifest"
    resultant = "resultant"
    model_set = "model-set"


def schema(
    kind: Annotated[SchemaKind, typer.Option(help="Which document's schema.")] = SchemaKind.model,
    out: Annotated[Path | None, typer.Option(help="Write to this file instead of stdout.")] = None,
) -> None:
    """Print a JSON Schema: the model document (schema version 1), a mechanical model, or a campaign manifest row."""
    with exit_on_error():
        if kind is SchemaKind.model:
            from ident.models.document import json_schema

            published = json_schema()
        elif kind is SchemaKind.emm:
            from ident.models.document import emm_json_schema

            published = emm_json_schema()
        elif kind is SchemaKind.manifest:
            from ident.campaign import manifest_schema

            published = manifest_schema()
        else:
            from ident.analysis.records import record_schema

            published = record_schema(kind.value)
        _emit(json.dumps(published, indent=2, ensure_ascii=False) + "\n", out)


def sample(
    model: Annotated[Path, typer.Argument(metavar="MODEL", help="Model JSON file.")],
    n: Annotated[int, typer.Option("--n", min=1, help="Number of samples.")] = 200,
    amplitude_3sigma: Annotated[float, typer.Option(help="3σ of the amplitude deviation Δ (0.5 = 50 %).")] = 0.5,
    delay_3sigma: Annotated[float, typer.Option(help="3σ of the delay τ in s.")] = 0.7,
    seed: Annotated[int, typer.Option(help="Seed of the random draws.")] = 0,
    out: Annotated[Path | None, typer.Option(help="Write to this file instead of stdout.")] = None,
) -> None:
    """Write a Monte Carlo model set per Eqs. 15–16 of the paper as JSON."""
    from ident._files import sha256_of_file
    from ident.analysis.monte_carlo import model_set_document, sample_models
    from ident.models.document import load_model

    with exit_on_error():
        document = load_model(model)
        samples = sample_models(document.transfer_function, n, amplitude_3sigma, delay_3sigma, seed)
        base = {"file": model.as_posix(), "sha256": sha256_of_file(model), "tank": document.tank,
                "channel": document.channel}  # fmt: skip
        document_set = model_set_document(samples, base, amplitude_3sigma, delay_3sigma, seed)
        text = json.dumps(document_set, indent=2, ensure_ascii=False) + "\n"
        _emit(text, out)
