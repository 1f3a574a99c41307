"""``ident fit``: fit one channel or all of them and write the JSON models."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ident.cli.options import DEFAULT_DATA, DEFAULT_MODELS, DataOption, exit_on_error
from ident.errors import ModelSpecError

if TYPE_CHECKING:  # the library is imported where a command runs, so that start-up stays short
    import numpy as np

    from ident.models.document import ModelDocument


def describe_poles(poles: np.ndarray) -> str:
    """Poles with natural frequency (rad/s) and damping ratio, conjugate pairs once."""
    from ident.models.transfer_function import format_root, natural_frequencies

    parts = []
    for p, wn, zeta in natural_frequencies(poles):
        parts.append(f"{format_root(p)} (ωn {wn:.4g} rad/s, ζ {zeta:.3g})")
    return "; ".join(parts) or "none"


def _percent(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f} %"


def _delay_line(document: ModelDocument) -> str | None:
    fit = document.fit
    if fit is None or fit.delay_search is None:
        return None
    stderr = document.delay_stderr
    low, high = fit.delay_search.range_s
    spread = "" if stderr is None else f" ± {stderr:.3g}"
    searched = f"searched {low:g}–{high:.3g} s on {fit.delay_search.grid_points} grid points, then refined"
    return f"  delay τ = {document.delay_s:.4g}{spread} s ({searched})"


def _candidate_table(document: ModelDocument) -> list[str]:
    selection = document.fit.order_selection if document.fit else None
    if selection is None:
        return []
    lines = ["  order selection (" + selection.rule + "):", "    num den  k   rel_err    AICc      BIC   CV_err"]
    for c in selection.candidates:
        mark = " <" if [c.num_order, c.den_order] == selection.chosen else ""
        aicc = "    n/a" if c.aicc is None else f"{c.aicc:8.1f}"
        cv = "   n/a" if c.cv_rel_err is None else f"{c.cv_rel_err:7.4f}"
        lines.append(
            f"    {c.num_order:3d} {c.den_order:3d} {c.n_parameters:2d} {c.rel_err:9.4f} {aicc} {c.bic:8.1f} {cv}{mark}"
        )
    return lines


def summary(document: ModelDocument) -> str:
    from ident.models.transfer_function import format_transfer_function

    m = document.metrics
    model = document.transfer_function
    lines = [
        f"{document.tank}/{document.channel}  [{document.output.unit}/{document.input.unit}]",
        *_candidate_table(document),
        f"  G(s) = {format_transfer_function(model)}",
        f"  poles: {describe_poles(model.poles())}",
    ]
    delay = _delay_line(document)
    if delay:
        lines.append(delay)
    floor = "" if m.rel_err_over_floor is None else f", {m.rel_err_over_floor:.3f}× the floor"
    goodness = "undefined for a pure gain (it is the data's mean)" if model.is_pure_gain else _percent(m.R_pct, 1)
    lines.append(
        f"  R = {goodness}   r̄σ = {_percent(m.r_sigma_pct, 2)}   "
        f"rel. error = {m.rel_err:.4f} (all rows; floor {m.nonlinearity_floor:.4f}{floor})"
    )
    if document.metrics.cv_rel_err is not None:
        lines.append(
            f"  held-out error (cv_rel_err) = {document.metrics.cv_rel_err:.4f} "
            "(each interior frequency left out of the whole fit, refitted from scratch)"
        )
    lines += _group_lines(document)
    for warning in document.fit.warnings if document.fit else []:
        lines.append(f"  warning: {warning}")
    return "\n".join(lines)


def _group_lines(document: ModelDocument) -> list[str]:
    group = document.group
    if group is None:
        return []
    modes = "; ".join(f"ωn {m.omega_n_rad_s:.4g} rad/s, ζ {m.zeta:.3g}" for m in group.modes) or "none"
    reals = ", ".join(f"{p:.4g}" for p in group.real_poles_rad_s)
    lines = [
        f"  group {group.tank}/{group.motion} ({', '.join(group.channels)}): shared modes {modes}"
        + (f"; real poles at −{reals} rad/s" if reals else ""),
        f"  this channel: {group.part.description}",
    ]
    return lines


def _error_cell(value: float | None, width: int) -> str:
    """A held-out error for the candidate table; n/a where none was written."""
    return f"{'n/a':>{width}}" if value is None else f"{value:{width}.4f}"


def group_candidate_table(document: ModelDocument) -> list[str]:
    """The structures the group's selection tried, with each channel's held-out error."""
    group = document.group
    if group is None or group.selection is None:
        return []
    selection = group.selection
    names = group.channels
    header = "    modes real  parts (poles fitted with)          " + " ".join(f"{n:>8}" for n in names) + "     sum"
    lines = [f"  {group.tank}/{group.motion}: structure selection ({selection.rule}):", header]
    for k, c in enumerate(selection.candidates):
        parts = " ".join(c.parts[n].code for n in names) + " (" + " ".join(c.pole_parts[n].code for n in names)
        errors = " ".join(_error_cell(c.cv_rel_err[n], 8) for n in names)
        mark = " <" if k == selection.chosen else (" rejected" if c.rejected else "")
        lines.append(f"    {c.modes:5d} {c.real_poles:4d}  {parts + ')':34} {errors} {_error_cell(c.score, 7)}{mark}")
    lines.append("    parts: M = modes + polynomial of that order (−1: none), P = polynomial alone, τ = delay")
    lines += [
        f"    rejected {' '.join(c.parts[n].code for n in names)}: {c.rejected}"
        for c in selection.candidates
        if c.rejected
    ]
    return lines


def _order(text: str | None, name: str) -> int | str | None:
    if text is None or text.strip().lower() == "auto":
        return None if text is None else "auto"
    try:
        return int(text)
    except ValueError:
        raise ModelSpecError(f"{name} must be a whole number or 'auto', got {text!r}") from None


def fit(
    tank: Annotated[str | None, typer.Option(help="Tank name as it appears in the data (e.g. lox).")] = None,
    channel: Annotated[str | None, typer.Option(help="Channel name as it appears in the data (e.g. Fsz).")] = None,
    motion: Annotated[
        str | None, typer.Option(help="Fit every channel of --tank under this motion (pitch or roll) jointly.")
    ] = None,
    all_channels: Annotated[bool, typer.Option("--all", help="Fit every channel in the data file.")] = False,
    data: DataOption = DEFAULT_DATA,
    out_dir: Annotated[Path, typer.Option(help="Folder for the JSON models.")] = DEFAULT_MODELS,
    num_order: Annotated[
        str | None, typer.Option(help="Numerator order, or 'auto' (overrides the table2 preset).")
    ] = None,
    den_order: Annotated[
        str | None, typer.Option(help="Denominator order, or 'auto' (overrides the table2 preset).")
    ] = None,
    delay: Annotated[
        str | None, typer.Option(help="'auto' (fit τ ≥ 0), 'none', or seconds; default: the preset's.")
    ] = None,
    method: Annotated[
        str | None, typer.Option(help="Linear start of an independent fit: levy, sk or vf (default).")
    ] = None,
    no_refine: Annotated[bool, typer.Option("--no-refine", help="Keep the linear start; no lmfit refinement.")] = False,
    weighting: Annotated[
        str, typer.Option(help="unweighted, relative, inverse-variance or user (with --weights).")
    ] = "unweighted",
    weights: Annotated[
        Path | None, typer.Option(help="CSV with columns omega_rad_s and weight, for --weighting user.")
    ] = None,
    allow_unstable: Annotated[bool, typer.Option("--allow-unstable", help="Do not enforce stable poles.")] = False,
    max_delay: Annotated[
        float | None, typer.Option(help="Upper end of the delay search in s (default 2π/ω_max).")
    ] = None,
    bootstrap: Annotated[int, typer.Option(min=0, help="Bootstrap replicates over amplitude groups (0: none).")] = 0,
    poles: Annotated[
        str | None,
        typer.Option(
            help="shared: the channels of a tank under a motion share their poles (the default); independent: each "
            "channel alone (the default when --num-order, --den-order, a fixed --delay or --bootstrap is given)."
        ),
    ] = None,
    allow_out_of_band: Annotated[
        bool, typer.Option("--allow-out-of-band", help="Let poles lie where the data cannot place them (warns).")
    ] = False,
    structure_of: Annotated[
        Path | None,
        typer.Option(
            help="Refit the group structure of this shared-mode model (with --tank and --motion), e.g. to data "
            "with a run removed."
        ),
    ] = None,
    jobs: Annotated[
        int | None, typer.Option(min=1, help="Worker processes for --all (default: the available cores).")
    ] = None,
) -> None:
    """Fit transfer functions G(s) = e^{-τs} N(s)/D(s) to harmonic data and write JSON models."""
    from ident._parallel import available_cores
    from ident.cli.progress import progress_bar
    from ident.fit.optimize import FitOptions
    from ident.fit.structure import parse_delay
    from ident.fit.weighting import WEIGHTINGS, load_user_weights
    from ident.models.document import load_model, save_model
    from ident.pipeline import (
        FitSettings,
        data_warnings,
        fit_all,
        fit_channel,
        fit_group_documents,
        group_structure,
        load_source,
        output_path,
    )

    with exit_on_error():
        if all_channels == (tank is not None or channel is not None or motion is not None):
            raise ModelSpecError("give either --all, or both --tank and --channel (or --tank and --motion)")
        if not all_channels and (tank is None or (channel is None) == (motion is None)):
            raise ModelSpecError("give both --tank and --channel, or --tank and --motion (or --all)")
        if structure_of is not None and motion is None:
            raise ModelSpecError("--structure-of refits a group: give it with --tank and --motion")
        if motion is not None and poles == "independent":
            raise ModelSpecError("--motion fits a group with shared poles; it does not go with --poles independent")
        if weighting not in WEIGHTINGS:
            raise ModelSpecError(f"--weighting must be one of {', '.join(WEIGHTINGS)}, got {weighting!r}")
        if (weights is not None) != (weighting == "user"):
            raise ModelSpecError("--weights FILE goes with --weighting user, and only with it")
        settings = FitSettings(
            num_order=_order(num_order, "--num-order"),
            den_order=_order(den_order, "--den-order"),
            delay=None if delay is None else parse_delay(delay),
            weighting=weighting,  # type: ignore[arg-type]
            user_weights=None if weights is None else load_user_weights(weights),
            options=FitOptions(
                method=method or "vf",  # type: ignore[arg-type]
                refine=not no_refine,
                allow_unstable=allow_unstable,
                max_delay_s=max_delay,
            ),
            bootstrap=bootstrap,
            poles=poles,  # type: ignore[arg-type]
            allow_out_of_band=allow_out_of_band,
        )
        alone = [name for name, given in (("--method", method), ("--no-refine", no_refine),
                                          ("--allow-unstable", allow_unstable)) if given]  # fmt: skip
        if settings.poles == "shared" and alone:
            raise ModelSpecError(f"{', '.join(alone)} set how one channel is fitted alone: add --poles independent")
        source = load_source(data)
        for warning in data_warnings(source):
            typer.echo(f"warning: {warning}", err=True)
        if all_channels:
            typer.echo(f"fitting {len(source.channels())} channels ({settings.poles} poles) …", err=True)
            units = len(source.groups() if settings.poles == "shared" else source.channels())
            with progress_bar("fitting", units) as bar:
                documents = fit_all(source, settings, jobs or available_cores(), bar.advance)
        elif motion is not None:
            typer.echo(f"fitting {tank}/{motion} …", err=True)
            structure = None if structure_of is None else group_structure(load_model(structure_of))
            documents = fit_group_documents(source, tank, motion, settings, structure)
        else:
            typer.echo(f"fitting {tank}/{channel} …", err=True)
            documents = [fit_channel(source, tank, channel, settings)]
        shown = set()
        for document in documents:  # each group's candidates once, before its first channel
            group = document.group
            if group is not None and (group.tank, group.motion) not in shown:
                shown.add((group.tank, group.motion))
                typer.echo("\n".join(group_candidate_table(document)))
            path = save_model(document, output_path(out_dir, document))
            typer.echo(summary(document))
            typer.echo(f"  wrote {path}")
