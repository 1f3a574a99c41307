"""``ident fit``: fit one channel or all of them and write the JSON models."""

from __future__ import annotations

import math
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ident.cli.options import DEFAULT_DATA, DEFAULT_MODELS, DataOption, exit_on_error, input_or_shipped
from ident.errors import ModelSpecError
from ident.fit.settings import ModelKind

if TYPE_CHECKING:  # the library is imported where a command runs, so that start-up stays short
    from ident.fit.settings import FitSettings
    from ident.models.document import Estimate, ModelDocument
    from ident.source import DataSource


def _percent(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f} %"


def _delay_line(document: ModelDocument) -> str | None:
    from ident.models.formatting import format_delay

    delay = format_delay(document)
    return None if delay is None else f"  delay τ = {delay}"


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
    """A model document as ``ident fit`` prints it: its formula, poles, delay and scores."""
    from ident.models.formatting import format_poles, format_transfer_function

    m = document.metrics
    model = document.transfer_function
    lines = [
        f"{document.tank}/{document.channel}  [{document.output.unit}/{document.input.unit}]",
        *_candidate_table(document),
        f"  G(s) = {format_transfer_function(model)}",
        f"  poles: {format_poles(model.poles) or 'none'}",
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
            f"  fixed-structure held-out error (cv_rel_err) = {document.metrics.cv_rel_err:.4f} (each interior "
            "frequency, or on dense data each fold of them, left out and refitted, the structure held at this one: "
            "biased low; see ident validate)"
        )
    if document.metrics.held_out:
        scores = ", ".join(f"{s} {'—' if e is None else f'{e:.3f}'}" for s, e in document.metrics.held_out.items())
        lines.append(f"  held-out error (ident validate, every choice remade in each fold): {scores}")
    lines += _group_lines(document)
    lines += _emm_lines(document)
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
    from ident.models.mechanical import dc_zeros

    if group.selection and group.selection.dc_decision and dc_zeros(group.motion, document.channel):
        lines.append(f"  zero at DC (the weight is not in the loads): {group.selection.dc_decision}")
    return lines


def _emm_lines(document: ModelDocument) -> list[str]:
    from ident.models.tanks import TOLERANCE

    emm = document.emm
    if emm is None:
        return []

    def estimate(e: Estimate, unit: str) -> str:
        spread = "" if e.stderr is None else f" ± {e.stderr:.2g}"
        return f"{e.value:.4g}{spread} {unit}".rstrip()

    lines = [f"  mechanical model of {emm.tank}/{emm.motion} ({', '.join(emm.channels)}), ± 1σ:"]
    for k, m in enumerate(emm.modes, start=1):
        levers = ", ".join(f"{c} {estimate(v, 'm')}" for c, v in m.levers_m.items())
        lines.append(
            f"    slosh mode {k}: m {estimate(m.mass_kg, 'kg')}, ωn {estimate(m.omega_n_rad_s, 'rad/s')}, "
            f"ζ {estimate(m.zeta, '')}, depth below the pivot {estimate(m.depth_below_pivot_m, 'm')}"
            + (f"; levers to P: {levers}" if levers else "")
        )
    for check in emm.checks:
        flag = f"  ← more than {TOLERANCE:.0%} apart (reported, not forced)" if check.flagged else ""
        lines.append(
            f"    check {check.quantity}: fitted {check.fitted:.4g}, expected {check.expected:.4g} "
            f"({check.ratio:.2f}×; {check.basis}){flag}"
        )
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


class Method(StrEnum):
    """The linear start of an independent fit."""

    levy = "levy"
    sk = "sk"
    vf = "vf"


class WeightingChoice(StrEnum):
    """The row weights (ident.fit.weighting)."""

    unweighted = "unweighted"
    relative = "relative"
    inverse_variance = "inverse-variance"
    user = "user"


def _resolved(source: DataSource, tank: str | None, channel: str | None) -> tuple[str | None, str | None]:
    """The file's names for --tank and --channel (LOX for lox: the one name that differs only in
    case, :meth:`ident.source.DataSource.resolve`), said so where they differ from those given."""
    if tank is None:
        return tank, channel
    found = source.resolve("tank", tank)
    found_channel = None if channel is None else source.resolve("channel", channel, found)
    given, read = "/".join(filter(None, (tank, channel))), "/".join(filter(None, (found, found_channel)))
    if given != read:
        typer.echo(f"note: reading {given} as {read}", err=True)
    return found, found_channel


def _check_what(all_channels: bool, tank: str | None, channel: str | None, motion: str | None) -> None:
    """One of --all, --tank with --channel, or --tank with --motion."""
    if all_channels == (tank is not None or channel is not None or motion is not None):
        raise ModelSpecError("give either --all, or both --tank and --channel (or --tank and --motion)")
    if not all_channels and (tank is None or (channel is None) == (motion is None)):
        raise ModelSpecError("give both --tank and --channel, or --tank and --motion (or --all)")


def _fit(
    source: DataSource,
    settings: FitSettings,
    what: tuple[str | None, str | None, str | None],
    structure_of: Path | None,
    jobs: int | None,
) -> list[ModelDocument]:
    """The documents of what was asked: every channel (tank None), a group (motion), or one channel."""
    from ident._parallel import available_cores, spare_workers
    from ident._progress import reporting
    from ident.cli.progress import progress_bar
    from ident.fit import fit, fit_all
    from ident.fit.engine import engine
    from ident.fit.group.documents import fit_group_documents, group_structure
    from ident.models.document import load_model

    tank, channel, motion = what
    workers = jobs or available_cores()
    if tank is None:
        typer.echo(f"fitting {len(source.channels())} channels ({settings.kind} models) …", err=True)
        units = len(engine(settings.kind).units(source))
        with progress_bar("fitting", units) as bar:
            return fit_all(source, settings, workers, bar.advance)
    if motion is not None:
        if settings.kind is ModelKind.INDEPENDENT:  # a group is the unit of the shared and EMM engines
            raise ModelSpecError(
                "--motion fits a group (--model shared or emm); it does not go with --model independent"
            )
        typer.echo(f"fitting {tank}/{motion} …", err=True)
        if settings.kind is ModelKind.EMM:
            if structure_of is not None:
                raise ModelSpecError("--structure-of refits a shared-mode structure; it does not go with --model emm")
            with progress_bar(f"fitting {tank}/{motion}"):
                return engine(settings.kind).fit_unit(source, tank, motion, settings)
        structure = None if structure_of is None else group_structure(load_model(structure_of))
        # one group: its structure's candidates share the cores (ident._parallel.fan_out)
        with progress_bar(f"fitting {tank}/{motion}"), spare_workers(workers):
            return fit_group_documents(source, tank, motion, settings, structure)
    typer.echo(f"fitting {tank}/{channel} …", err=True)
    if settings.bootstrap:  # the long step: one bar step per replicate
        with progress_bar(f"bootstrap {tank}/{channel}", settings.bootstrap) as bar, reporting(bar.advance):
            return [fit(source, tank, channel, settings)]
    with progress_bar(f"fitting {tank}/{channel}"), spare_workers(workers):
        return [fit(source, tank, channel, settings)]


def _write(documents: list[ModelDocument], out_dir: Path) -> None:
    """Each document's file, after its group's candidates (once per group), with its summary."""
    from ident.documents import output_path
    from ident.models.document import save_model

    shown = set()
    for document in documents:
        group = document.group
        if group is not None and (group.tank, group.motion) not in shown:
            shown.add((group.tank, group.motion))
            typer.echo("\n".join(group_candidate_table(document)))
        path = save_model(document, output_path(out_dir, document))
        typer.echo(summary(document))
        typer.echo(f"  wrote {path}")


TankOption = Annotated[str | None, typer.Option(help="Tank name as it appears in the data (e.g. lox).")]
ChannelOption = Annotated[str | None, typer.Option(help="Channel name as it appears in the data (e.g. Fsz).")]
MotionOption = Annotated[
    str | None, typer.Option(help="Fit every channel of --tank under this motion (pitch or roll) jointly.")
]
AllOption = Annotated[bool, typer.Option("--all", help="Fit every channel in the data file.")]
OutDirOption = Annotated[Path, typer.Option(help="Folder for the JSON models.")]
DelayOption = Annotated[str | None, typer.Option(help="'auto' (fit τ ≥ 0), 'none', or seconds; default: the preset's.")]
MethodOption = Annotated[Method, typer.Option(help="Linear start of an independent fit.")]
NoRefineOption = Annotated[bool, typer.Option("--no-refine", help="Keep the linear start; no lmfit refinement.")]
WeightingOption = Annotated[WeightingChoice, typer.Option(help="Row weights; user needs --weights.")]
WeightsOption = Annotated[Path | None, typer.Option(help="CSV with columns omega_rad_s and weight (--weighting user).")]
UnstableOption = Annotated[bool, typer.Option("--allow-unstable", help="Do not enforce stable poles.")]
MaxDelayOption = Annotated[float | None, typer.Option(help="Upper end of the delay search in s (default 2π/ω_max).")]
BootstrapOption = Annotated[int, typer.Option(min=0, help="Bootstrap replicates over amplitude groups (0: none).")]
ModelOption = Annotated[
    ModelKind | None,
    typer.Option(
        "--model",
        "--poles",
        help="shared: a tank's channels under a motion share their poles (the default); independent: each channel "
        "alone (the default with --num-order, --den-order, a fixed --delay or --bootstrap); emm: each tank under "
        "each motion as an equivalent mechanical model (slosh masses on springs).",
    ),
]
SloshModesOption = Annotated[int, typer.Option(min=1, max=2, help="Slosh modes of a mechanical model (--model emm).")]
TanksOption = Annotated[
    Path | None,
    typer.Option(
        help="Tank file (YAML): check a mechanical model against the classical modes of its geometry.",
        callback=input_or_shipped,
    ),
]
OutOfBandOption = Annotated[
    bool, typer.Option("--allow-out-of-band", help="Let poles lie where the data cannot place them (warns).")
]
StructureOfOption = Annotated[
    Path | None, typer.Option(help="Refit the group structure of this shared-mode model (with --tank and --motion).")
]
SearchEffortOption = Annotated[
    int,
    typer.Option(
        min=1,
        max=4,
        help=(
            "K multiplies the search's starts and local searches; above 1, the screened starts are converged "
            "until the least cost is found twice. A check: at 2 the fit should not change."
        ),
    ),
]
JobsOption = Annotated[
    int | None,
    typer.Option(
        min=1,
        help="Worker processes (default: the available cores): --all fits its groups on them; a lone group, "
        "its structure's candidates.",
    ),
]


def _echo_resolution(source: DataSource) -> None:
    """Say the grids the data's phases and amplitudes lie on, which every standard error and band carries."""
    from ident.data.resolution import phase_sigma_rad

    step = source.phase_step_deg()
    if step is not None:
        typer.echo(
            f"{source.path}: phases on a {step:g}° grid, a rounding of σ = {math.degrees(phase_sigma_rad(step)):.3g}° "
            "(uniform, ±half a step): in every standard error and band"
        )
    amplitude = source.amplitude_step()
    if amplitude is not None:
        values = source.table["output_amplitude"].abs()
        smallest = float(values[values > 0].min())
        units = ", ".join(sorted(set(source.table["output_unit"].astype(str))))
        typer.echo(
            f"{source.path}: output amplitudes on a grid of {amplitude:g} ({units} as printed), a rounding of σ = "
            f"{amplitude / math.sqrt(12):.3g}, {100 * amplitude / math.sqrt(12) / smallest:.2g} % of the smallest: "
            "each row's own, so inside the scatter that the standard errors measure"
        )


def fit(
    tank: TankOption = None,
    channel: ChannelOption = None,
    motion: MotionOption = None,
    all_channels: AllOption = False,
    data: DataOption = DEFAULT_DATA,
    out_dir: OutDirOption = DEFAULT_MODELS,
    num_order: Annotated[str | None, typer.Option(help="Numerator order, or 'auto' (overrides the preset).")] = None,
    den_order: Annotated[str | None, typer.Option(help="Denominator order, or 'auto' (overrides the preset).")] = None,
    delay: DelayOption = None,
    method: MethodOption = Method.vf,
    no_refine: NoRefineOption = False,
    weighting: WeightingOption = WeightingChoice.unweighted,
    weights: WeightsOption = None,
    allow_unstable: UnstableOption = False,
    max_delay: MaxDelayOption = None,
    bootstrap: BootstrapOption = 0,
    model: ModelOption = None,
    slosh_modes: SloshModesOption = 1,
    tanks: TanksOption = None,
    allow_out_of_band: OutOfBandOption = False,
    structure_of: StructureOfOption = None,
    search_effort: SearchEffortOption = 1,
    jobs: JobsOption = None,
) -> None:
    """Fit transfer functions G(s) = e^{-τs} N(s)/D(s) to harmonic data and write JSON models."""
    from ident.fit.delay import parse_delay
    from ident.fit.settings import FitOptions, FitSettings
    from ident.fit.weighting import load_user_weights
    from ident.models.tanks import load_tanks
    from ident.source import data_warnings, load_source

    with exit_on_error():
        _check_what(all_channels, tank, channel, motion)
        if structure_of is not None and motion is None:
            raise ModelSpecError("--structure-of refits a group: give it with --tank and --motion")
        options = FitOptions(method=method.value, refine=not no_refine, allow_unstable=allow_unstable,
                             max_delay_s=max_delay, search_effort=search_effort)  # fmt: skip
        settings = FitSettings(
            num_order=_order(num_order, "--num-order"),
            den_order=_order(den_order, "--den-order"),
            delay=None if delay is None else parse_delay(delay),
            weighting=weighting.value,
            user_weights=None if weights is None else load_user_weights(weights),
            options=options,
            bootstrap=bootstrap,
            kind=ModelKind.SHARED if motion is not None and model is None else model,
            allow_out_of_band=allow_out_of_band,
            slosh_modes=slosh_modes,
            tanks=None if tanks is None else load_tanks(tanks),
        )  # fmt: skip
        source = load_source(data)
        for warning in data_warnings(source):
            typer.echo(f"warning: {warning}", err=True)
        _echo_resolution(source)
        tank, channel = _resolved(source, tank, channel)
        _write(
            _fit(source, settings, (None, None, None) if all_channels else (tank, channel, motion), structure_of, jobs),
            out_dir,
        )
