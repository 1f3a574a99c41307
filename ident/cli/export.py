"""``ident export``, ``ident schema`` and ``ident sample``: models for other tools."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ident._files import write_text_atomic
from ident.cli.options import exit_on_error
from ident.errors import DataError


def _emit(text: str, out: Path | None) -> None:
    if out is None:
        typer.echo(text, nl=False)
    else:
        typer.echo(f"wrote {write_text_atomic(out, text)}")


def export(
    model: Annotated[Path, typer.Argument(help="Model JSON file.")],
    file_format: Annotated[str, typer.Option("--format", help="control, scipy, matlab or statespace.")],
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
        text = export_text(document.transfer_function, file_format, document.omega_range(),  # type: ignore[arg-type]
                           pade_order, description)  # fmt: skip
        _emit(text, out)


def schema(
    kind: Annotated[
        str,
        typer.Option(help="model (a model JSON), manifest (a campaign manifest row), resultant or model-set."),
    ] = "model",
    out: Annotated[Path | None, typer.Option(help="Write to this file instead of stdout.")] = None,
) -> None:
    """Print a JSON Schema: the model document (schema version 1) or a campaign manifest row."""
    with exit_on_error():
        if kind == "model":
            from ident.models.document import json_schema

            published = json_schema()
        elif kind == "manifest":
            from ident.campaign import manifest_schema

            published = manifest_schema()
        elif kind in ("resultant", "model-set"):
            from ident.analysis.records import record_schema

            published = record_schema(kind)
        else:
            raise DataError(f"--kind must be model, manifest, resultant or model-set, got {kind!r}")
        _emit(json.dumps(published, indent=2, ensure_ascii=False) + "\n", out)


def sample(
    model: Annotated[Path, typer.Argument(help="Model JSON file.")],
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
