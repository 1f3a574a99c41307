"""``ident ingest``: CFD force/moment histories to rows of a harmonic CSV."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from ident.cli.options import exit_on_error


class HistoryFormat(StrEnum):
    """The tool that wrote a force or moment history (ident.data.timeseries)."""

    starccm = "starccm"
    openfoam = "openfoam"
    csv = "csv"


class AngleUnit(StrEnum):
    deg = "deg"
    rad = "rad"


FilesArgument = Annotated[
    list[Path], typer.Argument(metavar="FILES", help="History files of one run (restart segments are joined).")
]


def ingest(
    files: FilesArgument,
    file_format: Annotated[HistoryFormat, typer.Option("--format", help="The tool that wrote the history.")],
    column: Annotated[
        str, typer.Option(help="Signal column: a STAR-CCM+ header (or a unique part), force.total_z, or a CSV name.")
    ],
    tank: Annotated[str, typer.Option(help="Tank name for the row.")],
    channel: Annotated[str, typer.Option(help="Channel name for the row (e.g. Fsz).")],
    omega_rad_s: Annotated[float, typer.Option(help="Excitation frequency ω, rad/s.")],
    out: Annotated[Path, typer.Option(help="Harmonic CSV to create or append to.")],
    amplitude_deg: Annotated[float | None, typer.Option(help="Input amplitude A, degrees.")] = None,
    motion: Annotated[str, typer.Option(help="pitch, roll or yaw.")] = "pitch",
    motion_column: Annotated[
        str | None, typer.Option(help="Read θ(t) from this column instead of --amplitude-deg.")
    ] = None,
    motion_unit: Annotated[AngleUnit, typer.Option(help="Unit of the motion column.")] = AngleUnit.deg,
    time_origin: Annotated[float, typer.Option(help="t0 of the motion θ = A sin ω(t − t0), s.")] = 0.0,
    transient: Annotated[
        float | None, typer.Option(help="Seconds of start-up transient to discard (default: detected).")
    ] = None,
    harmonics: Annotated[int, typer.Option(min=1, help="Harmonics fitted with the fundamental.")] = 1,
    unit: Annotated[str | None, typer.Option(help="Output unit N or N*m (default: from the header).")] = None,
    time_column: Annotated[str, typer.Option(help="Time column of a generic CSV.")] = "time",
    replace: Annotated[bool, typer.Option("--replace", help="Replace a row already in the CSV.")] = False,
) -> None:
    """Extract amplitude and phase at ω from CFD histories and append one row to a harmonic CSV."""
    from ident.ingest import Motion, append_row, harmonic_row

    with exit_on_error():
        excitation = Motion(omega_rad_s, amplitude_deg, motion_column, motion_unit.value, time_origin)
        row, estimate, history = harmonic_row(
            list(files),
            file_format.value,
            column,
            tank,
            channel,
            motion,
            excitation,
            unit,
            time_column,
            transient,
            harmonics,
        )
        path = append_row(out, row, replace)
        typer.echo(
            f"{tank}/{channel} at A = {row['input_amplitude_deg']:.4g}°, ω = {omega_rad_s:g} rad/s: "
            f"{row['output_amplitude']:.6g} {row['output_unit']} at {row['output_phase_deg']:.3f}°; "
            f"mean (stationary part, removed) {estimate.mean:.6g} {row['output_unit']}"
        )
        typer.echo(
            f"  {history.time.size} samples; window {estimate.window_s[0]:.4g}–{estimate.window_s[1]:.4g} s, "
            f"{estimate.periods} periods; drift {estimate.amplitude_drift_pct:.3f} % / "
            f"{estimate.phase_drift_deg:.3f}°; "
            f"THD {estimate.thd_pct:.2f} %; residual {estimate.residual_rms_pct:.2f} %; "
            f"{estimate.samples_per_period:.0f} samples/period"
        )
        for warning in estimate.warnings:
            typer.echo(f"  warning: {warning}", err=True)
        typer.echo(f"  wrote {path}")
