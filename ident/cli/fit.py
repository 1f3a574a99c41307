"""``ident fit``: fit one channel or all of them and write the JSON models."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from ident._files import write_text_atomic
from ident.cli.options import DEFAULT_DATA, DEFAULT_MODELS, DataOption, exit_on_error
from ident.errors import ModelSpecError
from ident.fit.structure import parse_delay
from ident.models.document import ModelDocument
from ident.models.transfer_function import format_transfer_function
from ident.pipeline import fit_channel, load_source, output_path


def describe_poles(poles: np.ndarray) -> str:
    """Poles with natural frequency (rad/s) and damping ratio, conjugate pairs once."""
    if poles.size == 0:
        return "none"
    parts = []
    for p in poles:
        if p.imag < 0:
            continue
        wn = abs(p)
        zeta = -p.real / wn if wn else float("nan")
        value = f"{p.real:.4g} ± {p.imag:.4g}j" if p.imag > 0 else f"{p.real:.4g}"
        parts.append(f"{value} (ωn {wn:.4g} rad/s, ζ {zeta:.3g})")
    return "; ".join(parts)


def _percent(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f} %"


def summary(document: ModelDocument) -> str:
    m = document.metrics
    model = document.transfer_function
    return "\n".join(
        [
            f"{document.tank}/{document.channel}  [{document.output.unit}/{document.input.unit}]",
            f"  G(s) = {format_transfer_function(model)}",
            f"  poles: {describe_poles(model.poles())}",
            f"  R = {_percent(m.R_pct, 1)}   r̄σ = {_percent(m.r_sigma_pct, 2)}   "
            f"rel. error = {m.rel_err:.4f} (all rows; floor {m.nonlinearity_floor:.4f})",
        ]
    )


def fit(
    tank: Annotated[str | None, typer.Option(help="Tank name as it appears in the data (e.g. lox).")] = None,
    channel: Annotated[str | None, typer.Option(help="Channel name as it appears in the data (e.g. Fsz).")] = None,
    all_channels: Annotated[bool, typer.Option("--all", help="Fit every channel in the data file.")] = False,
    data: DataOption = DEFAULT_DATA,
    out_dir: Annotated[Path, typer.Option(help="Folder for the JSON models.")] = DEFAULT_MODELS,
    num_order: Annotated[int | None, typer.Option(help="Numerator order (overrides the table2 preset).")] = None,
    den_order: Annotated[int | None, typer.Option(help="Denominator order (overrides the table2 preset).")] = None,
    delay: Annotated[
        str | None, typer.Option(help="'auto' (fit τ ≥ 0), 'none', or seconds; default: the preset's.")
    ] = None,
) -> None:
    """Fit transfer functions G(s) = e^{-τs} N(s)/D(s) to harmonic data and write JSON models."""
    with exit_on_error():
        if all_channels == (tank is not None or channel is not None):
            raise ModelSpecError("give either --all, or both --tank and --channel")
        if not all_channels and (tank is None or channel is None):
            raise ModelSpecError("give both --tank and --channel (or --all)")
        delay_value = None if delay is None else parse_delay(delay)
        source = load_source(data)
        targets = source.channels() if all_channels else [(tank, channel)]
        documents = []
        for t, c in targets:
            typer.echo(f"fitting {t}/{c} …", err=True)
            documents.append(fit_channel(source, t, c, num_order, den_order, delay_value))
        for document in documents:
            path = output_path(out_dir, document)
            try:
                write_text_atomic(path, document.dumps())
            except OSError as exc:
                raise ModelSpecError(f"{path}: cannot write ({exc.strerror or exc})") from None
            typer.echo(summary(document))
            typer.echo(f"  wrote {path}")
