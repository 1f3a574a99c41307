"""``ident resultant`` and ``ident fsc``: moments about the CG, damping, and FSC models."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ident._files import write_text_atomic
from ident.cli.fit import summary
from ident.cli.options import (
    DEFAULT_DATA,
    DEFAULT_MODELS,
    Axis,
    DataOption,
    ModelsOption,
    exit_on_error,
    input_or_shipped,
    say_which_models,
)
from ident.cli.progress import progress_bar
from ident.errors import ModelSpecError

if TYPE_CHECKING:
    from ident.models.document import ModelDocument


#: A fitted delay below this (s) is the search's round-off at τ = 0 (2.7e-18 s was printed).
ROUND_OFF_DELAY_S = 1e-9


def _delay_text(delay_s: float) -> str:
    return f"with delay {delay_s:.3g} s" if abs(delay_s) >= ROUND_OFF_DELAY_S else "without delay (τ = 0)"


def _data_lines(record: dict, damping: str, extrapolated: str) -> list[str]:
    """What the CFD data say beside the models (see :func:`ident.analysis.commands.data_checks`)."""
    lines = []
    if record.get("data_band_rad_s"):
        low, high = record["data_band_rad_s"]
        note = f" (destabilising there: {extrapolated} rad/s, not a finding)" if extrapolated else ""
        lines.append(f"  data band of the contributing channels: {low:.3g}–{high:.3g} rad/s; outside it the models "
                     f"extrapolate{note}")  # fmt: skip
    if record.get("damping_check"):
        step = record.get("phase_step_deg")
        grid = f"; phases on a {step:g}° grid, so each within ±{step / 2:g}°" if step else ""
        lines.append(f"  {damping} at the data frequencies, model | CFD means (same geometry), N·m·s/rad{grid}:")
        for row in record["damping_check"]:
            mark = "" if row["signs_agree"] else "  <- signs differ"
            verdict = row.get("data_sign") or ""
            if verdict == "not resolved by the data":
                verdict += f" [{row['damping_data_low']:+.3g}, {row['damping_data_high']:+.3g}]"
            elif verdict:
                verdict += " (the data)"
            lines.append(
                f"    {row['omega_rad_s']:6.3g} rad/s  {row['damping_model']:+11.4g} | {row['damping_data']:+11.4g}"
                f"  {verdict}{mark}"
            )
        stabilising = [r["omega_rad_s"] for r in record["damping_check"] if r.get("data_sign") == "stabilising"]
        if stabilising:
            lines.append(f"  stabilising from the data at {', '.join(f'{w:.3g}' for w in stabilising)} rad/s")
    for arm in record.get("lever_arms", []):
        lines.append(
            f"  {arm['tank']}: x = {arm['position_x_m']:.3g} m in the vehicle file, {arm['implied_x_m']:.3g} m "
            "implied by the inertia term of Fsz"
        )
    lines += [f"  assumption: {note}" for note in record.get("assumptions_used") or []]
    return lines + [f"  warning: {w}" for w in record.get("warnings", [])]


VehicleOption = Annotated[
    Path, typer.Option(help="Vehicle YAML/JSON: tank positions and frames.", callback=input_or_shipped)
]


def resultant(
    vehicle: VehicleOption,
    models: ModelsOption = DEFAULT_MODELS,
    axis: Annotated[Axis, typer.Option(help="pitch (G_Ms) or roll (G_Ls).")] = Axis.pitch,
    band: Annotated[str, typer.Option(help="Frequency band LOW:HIGH, rad/s (the report uses the default).")] = "0.8:4",
    modes: Annotated[str | None, typer.Option(help="Closed-loop mode frequencies, rad/s, e.g. 2.55,1.35.")] = None,
    num_order: Annotated[int, typer.Option(help="Numerator order of the rational fit.")] = 4,
    den_order: Annotated[int, typer.Option(help="Denominator order of the rational fit.")] = 4,
    out: Annotated[Path | None, typer.Option(help="Write the full analysis as JSON here.")] = None,
    data: DataOption = DEFAULT_DATA,
) -> None:
    """Resultant sloshing moment about the CG, equivalent pitch damping and the SSF, beside what the
    CFD means themselves give."""
    from ident.analysis.commands import band_finding, resultant_analysis, resultant_structure
    from ident.analysis.fsc import parse_band, parse_points
    from ident.source import load_source

    with exit_on_error():
        mode_list = None if modes is None else parse_points(modes, "modes", least=1).tolist()
        with progress_bar(f"resultant ({axis.value})"):
            record = resultant_analysis(vehicle, models, axis.value, parse_band(band), mode_list,  # type: ignore[arg-type]
                                        resultant_structure(num_order, den_order), load_source(data))  # fmt: skip
        inside = record.get("destabilising_bands_in_data_rad_s", record["destabilising_bands_rad_s"])
        bands = ", ".join(
            f"{low:.3g}–{high:.3g} rad/s ({band_finding(record.get('damping_check') or [], low, high)})"
            for low, high in inside
        )
        bands = bands or "no frequency"
        extrapolated = ", ".join(
            f"{a:.3g}–{b:.3g}" for a, b in record.get("destabilising_bands_extrapolated_rad_s", [])
        )
        peaks = ", ".join(f"{w:.3g} rad/s" for w in record["strongest_adverse_damping_rad_s"])
        fit = record["rational_fit"]
        damping = "M_q,eq" if record["axis"] == "pitch" else "L_p,eq"
        lines = [
            f"{record['moment']} about the CG from {models} with {vehicle} (tank positions: see its assumptions)",
            f"  the model is destabilising ({damping} = Im G/ω > 0) over {bands} within the data band; "
            + (f"strongest adverse damping at {peaks}" if peaks else "no adverse damping peak"),
            f"  rational fit {fit['num_order']}/{fit['den_order']} {_delay_text(fit['delay_s'])}: "
            f"rel. error {fit['rel_err_over_band']:.2e} over the band, stable: {fit['stable']}",
        ]
        for row in record.get("modes", []):
            lines.append(
                f"  mode {row['omega_rad_s']:.3g} rad/s: |G| = {row['magnitude']:.4g} N·m/rad, "
                f"{damping} = {row['damping']:.4g} N·m·s/rad"
            )
        if "ssf_rad_s" in record:
            lines.append(f"  sloshing-susceptible frequency (SSF): {record['ssf_rad_s']:.3g} rad/s")
        lines += _data_lines(record, damping, extrapolated)
        typer.echo("\n".join(lines))
        if out is not None:
            typer.echo(f"  wrote {write_text_atomic(out, json.dumps(record, indent=2, ensure_ascii=False) + chr(10))}")
    say_which_models(models)


def _fsc_line(document: ModelDocument) -> str:
    """Where an FSC model was fitted, and how it scores there and beyond."""
    from ident.models.document import FscSettings

    settings = document.fit.settings  # type: ignore[union-attr]
    assert isinstance(settings, FscSettings)
    departure = settings.out_of_band_max_rel_dev
    outside = "n/a" if departure is None else f"{departure:.3f}"
    points_text = ", ".join(f"{w:.4g}" for w in settings.points_rad_s)
    in_band = f"in-band rel. error {settings.in_band_rel_err:.4f}"
    if settings.interpolates:
        in_band += " (as many parameters as points or more: it nearly interpolates them, so this checks little)"
    unseen = settings.unseen_rel_err
    unseen_text = "" if unseen is None else f"; rel. error at the data frequencies it did not see {unseen:.4f}"
    return (
        f"  FSC: fitted to {points_text} rad/s; {in_band}{unseen_text}; "
        f"largest relative departure from the full model outside the band {outside}"
    )


def fsc(
    tank: Annotated[str | None, typer.Option(help="Tank of the channel.")] = None,
    channel: Annotated[str | None, typer.Option(help="Channel to model.")] = None,
    resultant_axis: Annotated[
        Axis | None, typer.Option("--resultant", help="Model G_Ms (pitch) or G_Ls (roll) instead of a channel.")
    ] = None,
    vehicle: Annotated[
        Path | None, typer.Option(help="Vehicle file, with --resultant.", callback=input_or_shipped)
    ] = None,
    points: Annotated[str | None, typer.Option(help="Frequencies to fit, rad/s: 1.57,2.09,2.51.")] = None,
    band: Annotated[str | None, typer.Option(help="Or a band LOW:HIGH, rad/s.")] = None,
    max_order: Annotated[int, typer.Option(help="Highest numerator/denominator order.")] = 2,
    no_delay: Annotated[bool, typer.Option("--no-delay", help="Do not fit a delay.")] = False,
    data: DataOption = DEFAULT_DATA,
    models: ModelsOption = DEFAULT_MODELS,
    out_dir: Annotated[Path, typer.Option(help="Folder for the FSC model JSON (not tracked by git).")] = Path(
        "fsc_models"
    ),
    allow_extrapolation: Annotated[
        bool, typer.Option("--allow-extrapolation", help="Let --band/--points reach past the data (warns).")
    ] = False,
) -> None:
    """Fit a low-order (≤ 2) Frequency Shaping Compensation model to 3–4 frequency points."""
    from ident.analysis.commands import fsc_channel, fsc_resultant
    from ident.analysis.fsc import parse_band, parse_points
    from ident.documents import output_path
    from ident.source import load_source

    with exit_on_error():
        if (points is None) == (band is None):
            raise ModelSpecError("give either --points or --band")
        chosen = None if points is None else parse_points(points)
        span = None if band is None else parse_band(band)
        if resultant_axis is not None:
            if vehicle is None or tank or channel:
                raise ModelSpecError("--resultant takes --vehicle, and no --tank/--channel")
            with progress_bar(f"fsc of the {resultant_axis.value} resultant"):
                document, warnings = fsc_resultant(vehicle, models, resultant_axis.value, chosen, span, max_order,  # type: ignore[arg-type]
                                                   not no_delay, load_source(data), allow_extrapolation)  # fmt: skip
            for warning in warnings:
                typer.echo(f"warning: {warning}", err=True)
        else:
            if tank is None or channel is None:
                raise ModelSpecError("give --tank and --channel, or --resultant pitch|roll")
            with progress_bar(f"fsc of {tank}/{channel}"):
                document = fsc_channel(load_source(data), tank, channel, models, chosen, span, max_order, not no_delay)
        typer.echo(summary(document))
        typer.echo(_fsc_line(document))
        typer.echo(f"  wrote {write_text_atomic(output_path(out_dir, document), document.dumps())}")
    say_which_models(models)
