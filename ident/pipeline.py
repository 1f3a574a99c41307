"""The fit orchestration: from a harmonic data source to fitted model documents.

The data source is :mod:`ident.source`, the documents are built by :mod:`ident.documents`,
and the paper's reference models by :mod:`ident.paper.documents`; their names are imported
here too, where earlier versions defined them, so ``from ident.pipeline import …`` keeps working.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

from ident._parallel import map_in_processes
from ident.data.harmonic import complex_response
from ident.documents import model_document as model_document
from ident.documents import model_filename as model_filename
from ident.documents import output_path as output_path
from ident.documents import source_document
from ident.errors import ModelSpecError
from ident.fit.bootstrap import SCHEME, bootstrap
from ident.fit.group import (
    ChannelData,
    ChannelPart,
    GroupFit,
    GroupStructure,
    data_frequencies,
    default_max_delay,
    delay_grid,
    fit_group,
    forbidden_pole_warnings,
    poles_on_bounds,
)
from ident.fit.group_selection import RULE as GROUP_RULE
from ident.fit.group_selection import GroupScore, cross_validate, select_group
from ident.fit.group_uncertainty import GroupUncertainty, group_uncertainty
from ident.fit.optimize import SPARSE_MAX_FREQUENCIES, FitOptions, FitResult, fit_rational
from ident.fit.selection import RULE, CandidateScore, candidate_structures, cross_validation_error, select_structure
from ident.fit.structure import FREE, NONE, Structure, resolve_structure, table2_preset
from ident.fit.uncertainty import ResponseBand
from ident.fit.weighting import Weighting, row_weights
from ident.models.document import (
    Bootstrap,
    Candidate,
    ChannelPartBlock,
    ConfidenceBand,
    Correlation,
    DelaySearch,
    FitInfo,
    GroupBlock,
    GroupCandidate,
    GroupMode,
    GroupSelectionBlock,
    ModelDocument,
    OrderSelection,
    Parameter,
)
from ident.paper.documents import paper_document as paper_document
from ident.paper.documents import paper_documents as paper_documents
from ident.paper.documents import paper_model as paper_model
from ident.source import DataSource
from ident.source import data_warnings as data_warnings
from ident.source import load_source as load_source

POLE_MODES = ("shared", "independent")
STABILITY = "enforced: denominator parametrised as positive quadratic and linear factors"


@dataclass(frozen=True)
class FitSettings:
    """Everything ``ident fit`` lets a user choose, with the library's defaults.

    ``poles``: ``"shared"`` fits each tank under each motion jointly, with shared poles
    (:mod:`ident.fit.group`); ``"independent"`` fits each channel alone. None (the default) is
    ``"shared"`` unless an order, a fixed delay or a bootstrap describes one channel's own fit.
    In independent fits ``num_order``/``den_order``/``delay`` of None take the ``table2``
    preset; an order of ``"auto"`` is chosen by :mod:`ident.fit.selection`.
    """

    num_order: int | Literal["auto"] | None = None
    den_order: int | Literal["auto"] | None = None
    delay: str | float | None = None
    weighting: Weighting = "unweighted"
    user_weights: dict[float, float] | None = None
    options: FitOptions = field(default_factory=FitOptions)
    bootstrap: int = 0
    poles: Literal["shared", "independent"] | None = None
    allow_out_of_band: bool = False

    def __post_init__(self) -> None:
        if self.poles is None:  # orders or a fixed delay describe one channel's own structure
            own = self.num_order is not None or self.den_order is not None or self.delay not in (None, FREE, NONE)
            object.__setattr__(self, "poles", "independent" if own or self.bootstrap else "shared")
        if self.poles not in POLE_MODES:
            raise ModelSpecError(f"poles must be one of {', '.join(POLE_MODES)}, got {self.poles!r}")
        if self.poles == "shared":
            if self.num_order is not None or self.den_order is not None:
                raise ModelSpecError(
                    "{n} and {d} set one channel's own structure, which {p} shared does not take: shared-mode "
                    "fits choose their modes and each channel's part by cross-validation",
                    n="num_order",
                    d="den_order",
                    p="poles",
                )
            if self.delay not in (None, FREE, NONE):
                raise ModelSpecError(
                    "a fixed {d} needs {p} independent; shared fits take 'auto' or 'none'", d="delay", p="poles"
                )
            if self.bootstrap:
                raise ModelSpecError("{b} needs {p} independent", b="bootstrap", p="poles")


CONFIDENCE = 0.95
_Z = 1.959963984540054  # two-sided 95 % normal quantile


def _band_block(band: ResponseBand | None) -> ConfidenceBand | None:
    if band is None:
        return None
    return ConfidenceBand(
        confidence=CONFIDENCE,
        omega_rad_s=band.omega.tolist(),
        magnitude=band.magnitude.tolist(),
        magnitude_lower=np.maximum(band.magnitude - _Z * band.magnitude_stderr, 0.0).tolist(),
        magnitude_upper=(band.magnitude + _Z * band.magnitude_stderr).tolist(),
        phase_deg=band.phase_deg.tolist(),
        phase_lower_deg=(band.phase_deg - _Z * band.phase_stderr_deg).tolist(),
        phase_upper_deg=(band.phase_deg + _Z * band.phase_stderr_deg).tolist(),
    )


def fit_info(result: FitResult, settings: FitSettings, preset_used: bool) -> FitInfo:
    """The ``fit`` block of a document: method, structure, settings, parameters, uncertainty."""
    structure = result.structure
    names = [p.name for p in result.parameters]
    correlation = None
    if result.correlation is not None:
        correlation = Correlation(names=names, matrix=result.correlation.tolist())
    delay_search = None
    if result.delay_grid_s is not None:
        grid = result.delay_grid_s
        delay_search = DelaySearch(range_s=[float(grid[0]), float(grid[-1])], grid_points=int(grid.size))
    return FitInfo(
        method=result.options.method,
        refined=result.options.refine,
        weighting=settings.weighting,
        num_order=structure.num_order,
        den_order=structure.den_order,
        settings={
            "preset": "table2" if preset_used else "user",
            "delay": structure.delay,
            "stability": "allowed unstable" if result.options.allow_unstable else STABILITY,
            **result.options.as_dict(),
            "starts": result.starts,
        },
        success=result.success,
        message=result.message,
        parameters=[Parameter(name=p.name, value=p.value, stderr=p.stderr) for p in result.parameters],
        correlation=correlation,
        confidence_band=_band_block(result.band),
        delay_search=delay_search,
        warnings=list(result.warnings),
    )


def _weights(rows: pd.DataFrame, settings: FitSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    omega = rows["omega_rad_s"].to_numpy(float)
    response = complex_response(rows)
    return omega, response, row_weights(omega, response, settings.weighting, settings.user_weights)


def _order_selection(scores: list[CandidateScore], chosen: Structure) -> OrderSelection:
    candidates = [
        Candidate(
            num_order=c.structure.num_order,
            den_order=c.structure.den_order,
            n_parameters=c.n_parameters,
            rel_err=c.rel_err,
            aicc=c.aicc,
            bic=c.bic,
            cv_rel_err=c.cv_rel_err,
        )
        for c in scores
    ]
    return OrderSelection(rule=RULE, candidates=candidates, chosen=[chosen.num_order, chosen.den_order])


def _fixed(value: int | str | None) -> int | None:
    return None if value == "auto" else value  # type: ignore[return-value]


def fit_channel(source: DataSource, tank: str, channel: str, settings: FitSettings | None = None) -> ModelDocument:
    """Fit one channel of ``source``.

    With ``poles="shared"`` (the default) the channel's whole group, its tank under its motion,
    is fitted (:func:`fit_group_documents`) and this channel's model is returned: it has the
    group's shared modes. With ``"independent"`` the channel is fitted alone, its orders and
    delay defaulting to the ``table2`` preset.
    """
    settings = settings or FitSettings()
    rows = source.rows(tank, channel)
    if settings.poles == "shared":
        motion = str(rows["motion"].iloc[0])
        documents = fit_group_documents(source, tank, motion, settings)
        return next(d for d in documents if d.channel == channel)
    omega, response, weights = _weights(rows, settings)
    if "auto" in (settings.num_order, settings.den_order):
        preset = table2_preset().get((tank, channel))
        delay = settings.delay if settings.delay is not None else (preset.delay if preset else NONE)
        candidates = candidate_structures(
            int(rows["omega_rad_s"].nunique()), _fixed(settings.num_order), _fixed(settings.den_order), delay
        )
        result, scores = select_structure(
            omega, response, candidates, settings.options, weights, allow_out_of_band=settings.allow_out_of_band
        )
        info = fit_info(result, settings, preset_used=False)
        info = info.model_copy(update={"order_selection": _order_selection(scores, result.structure)})
    else:
        structure = resolve_structure(tank, channel, settings.num_order, settings.den_order, settings.delay)
        result = fit_rational(omega, response, structure, settings.options, weights)
        info = fit_info(result, settings, preset_used=table2_preset().get((tank, channel)) == structure)
    forbidden = forbidden_pole_warnings(result.model.poles(), omega)
    if forbidden:
        info = info.model_copy(update={"warnings": [*info.warnings, *forbidden]})
    if settings.bootstrap:
        summary = bootstrap(omega, response, result.structure, settings.bootstrap, settings.options, weights)
        info = info.model_copy(update={"bootstrap": Bootstrap(scheme=SCHEME, **asdict(summary))})
    cv = independent_cv(omega, response, result.structure, settings.options, weights)
    if cv is None and np.unique(omega).size <= SPARSE_MAX_FREQUENCIES:
        note = (
            "no held-out error (cv_rel_err): with some interior frequency left out, the structure cannot be "
            "fitted or its search does not converge, so the data do not place it there"
        )
        info = info.model_copy(update={"warnings": [*info.warnings, note]})
    return source_document(result.model, source, tank, channel, fit=info, cv_rel_err=cv)


def independent_cv(
    omega: np.ndarray, response: np.ndarray, structure: Structure, options: FitOptions, weights: np.ndarray
) -> float | None:
    """Held-out error of one channel's structure
    (:func:`ident.fit.selection.cross_validation_error`, each fold refitted from scratch); None
    where a fold cannot determine the structure, or for dense data (more than
    :data:`ident.fit.optimize.SPARSE_MAX_FREQUENCIES` frequencies)."""
    if np.unique(omega).size > SPARSE_MAX_FREQUENCIES:
        return None  # dense data: a frequency's neighbours already check it, and 12 refits cost 12 fits
    scores = cross_validation_error(omega, response, weights, structure, options)
    return None if scores is None else scores[0]


def group_channel_names(source: DataSource, tank: str, motion: str) -> list[str]:
    """The channels of ``tank`` under ``motion``, in file order."""
    table = source.table
    rows = table[(table["tank"] == tank) & (table["motion"] == motion)]
    if rows.empty:
        motions = sorted(set(table.loc[table["tank"] == tank, "motion"]))
        raise ModelSpecError(
            f"{source.path}: no rows for tank {tank!r} under motion {motion!r} "
            f"(its motions: {', '.join(motions) or 'none; no such tank'})"
        )
    return [str(c) for c in dict.fromkeys(rows["channel"])]


def _channel_data(rows: pd.DataFrame, settings: FitSettings) -> ChannelData:
    omega, response, weights = _weights(rows, settings)
    return ChannelData(omega, response, weights)


def _part_block(part: ChannelPart) -> ChannelPartBlock:
    return ChannelPartBlock(carries_modes=part.dynamic, poly_order=part.poly_order, delay=part.delay)


def _group_candidate(score: GroupScore, names: list[str]) -> GroupCandidate:
    structure = score.structure
    return GroupCandidate(
        modes=structure.pairs,
        real_poles=structure.reals,
        parts={n: _part_block(p) for n, p in zip(names, structure.parts, strict=True)},
        pole_parts={n: _part_block(p) for n, p in zip(names, structure.pole_parts, strict=True)},
        n_parameters=structure.n_parameters(),
        cv_rel_err={n: e if score.converged else None for n, e in zip(names, score.cv_rel_errors, strict=True)},
        score=score.score if score.converged else None,
        rejected=score.rejected,
    )


def _group_fit_info(
    fit: GroupFit,
    index: int,
    settings: FitSettings,
    max_delay_s: float,
    data_omega: np.ndarray,
    uncertainty: GroupUncertainty,
) -> FitInfo:
    model = fit.models[index]
    part = fit.structure.parts[index]
    shared = uncertainty.shared if part.dynamic else ()
    parameters = [Parameter(name=n, value=v, stderr=e) for n, v, e in (*shared, *uncertainty.own[index])]
    warnings = forbidden_pole_warnings(model.poles(), data_omega)  # possible with --allow-out-of-band only
    if part.dynamic:
        warnings += poles_on_bounds(fit.poles, data_omega, settings.allow_out_of_band)
    return FitInfo(
        method="shared",
        refined=True,
        weighting=settings.weighting,
        num_order=model.num_order,
        den_order=model.den_order,
        settings={
            "poles": "shared",
            "stages": "poles fitted jointly (variable projection, grid starts, Levenberg–Marquardt), "
            "then each channel's part to them",
            "stability": "enforced: poles parametrised by ωn > 0, ζ > 0 and real p > 0",
            "credible_poles": "off (--allow-out-of-band)" if settings.allow_out_of_band else "enforced",
            "max_delay_s": max_delay_s,
            "starts": fit.poles.starts,
        },
        success=fit.poles.converged,
        message="converged local search" if fit.poles.converged else "the local search stopped before it converged",
        parameters=parameters,
        confidence_band=_band_block(uncertainty.bands[index]),
        delay_search=(
            DelaySearch(range_s=[0.0, max_delay_s], grid_points=delay_grid(max_delay_s, data_omega.max()).size)
            if part.delay
            else None
        ),
        warnings=warnings,
    )


def fit_group_documents(
    source: DataSource,
    tank: str,
    motion: str,
    settings: FitSettings | None = None,
    structure: GroupStructure | None = None,
) -> list[ModelDocument]:
    """Fit the channels of ``tank`` under ``motion`` with shared poles; one document each.

    The structure (modes, real poles, each channel's part) is chosen by honest cross-validation
    (:func:`ident.fit.group_selection.select_group`) unless ``structure`` is given, in channel
    order; each document records the group, its modes, the candidates and its ``cv_rel_err``.
    """
    settings = settings or FitSettings()
    names = group_channel_names(source, tank, motion)
    channels = [_channel_data(source.rows(tank, name), settings) for name in names]
    data_omega = data_frequencies(channels)
    for name, channel in zip(names, channels, strict=True):
        missing = np.setdiff1d(data_omega, channel.omega)
        if missing.size:  # the loads of one run share its frequencies; a fold would have nothing to predict
            raise ModelSpecError(
                f"{source.path}: {tank}/{name} has no rows at ω = {', '.join(f'{w:g}' for w in missing)} rad/s, "
                f"where other channels of {tank}/{motion} have: shared modes need the channels of a group measured "
                "at the same frequencies (fit it with --poles independent, or add the rows)"
            )
    max_delay = settings.options.max_delay_s or default_max_delay(channels)
    allow_delay = settings.delay != NONE
    selection_block = None
    if structure is None:
        selection = select_group(channels, allow_delay, settings.allow_out_of_band, max_delay)
        fit, cv_errors = selection.fit, selection.chosen.cv_rel_errors
        selection_block = GroupSelectionBlock(
            rule=GROUP_RULE,
            folds_omega_rad_s=list(selection.folds_omega),
            candidates=[_group_candidate(c, names) for c in selection.candidates],
            chosen=selection.candidates.index(selection.chosen),
        )
    else:
        fit = fit_group(channels, structure, max_delay, settings.allow_out_of_band)
        try:
            cv_errors: tuple[float | None, ...] = cross_validate(
                channels, structure, max_delay, settings.allow_out_of_band
            ).cv_rel_errors
        except ModelSpecError:  # a fold has too few frequencies for the structure
            cv_errors = (None,) * len(names)
    carriers = [n for n, p in zip(names, fit.structure.parts, strict=True) if p.dynamic]
    uncertainty = group_uncertainty(fit, channels)
    documents = []
    for index, name in enumerate(names):
        group = GroupBlock(
            tank=tank,
            motion=motion,
            channels=names,
            modes=[GroupMode(omega_n_rad_s=m.omega_n, zeta=m.zeta, channels=carriers) for m in fit.modes],
            real_poles_rad_s=list(fit.real_poles),
            real_pole_channels=carriers if fit.real_poles else [],
            part=_part_block(fit.structure.parts[index]),
            parts={n: _part_block(p) for n, p in zip(names, fit.structure.parts, strict=True)},
            pole_parts={n: _part_block(p) for n, p in zip(names, fit.structure.pole_parts, strict=True)},
            selection=selection_block,
        )
        info = _group_fit_info(fit, index, settings, max_delay, data_omega, uncertainty)
        documents.append(
            source_document(fit.models[index], source, tank, name, fit=info, cv_rel_err=cv_errors[index], group=group)
        )
    return documents


def _fit_task(task: tuple[DataSource, str, str, FitSettings]) -> list[ModelDocument]:
    """One unit of fit_all's work: a group (tank, motion) with shared poles, or a channel alone."""
    source, tank, name, settings = task
    if settings.poles == "shared":
        return fit_group_documents(source, tank, name, settings)
    return [fit_channel(source, tank, name, settings)]


def _part(block: ChannelPartBlock) -> ChannelPart:
    return ChannelPart(block.carries_modes, block.poly_order, block.delay)


def group_structure(document: ModelDocument) -> GroupStructure:
    """The group structure a shared-mode model was fitted with, to refit it to other data."""
    group = document.group
    if group is None:
        raise ModelSpecError(f"{document.tank}/{document.channel} was not fitted with shared poles: it has no group")
    return GroupStructure(
        pairs=len(group.modes),
        reals=len(group.real_poles_rad_s),
        parts=tuple(_part(group.parts[n]) for n in group.channels),
        pole_parts=tuple(_part(group.pole_parts[n]) for n in group.channels),
    )


def fit_all(
    source: DataSource, settings: FitSettings | None = None, jobs: int = 1, on_done: Callable[[], None] | None = None
) -> list[ModelDocument]:
    """Fit every channel of ``source``, in file order; nothing is written.

    ``on_done`` is called once per finished unit, group or channel (a progress bar).

    Shared-mode fits run group by group (each tank under each motion), independent ones channel
    by channel, on ``jobs`` worker processes when ``jobs`` > 1: the units are independent and
    each fit is deterministic, so the documents do not depend on ``jobs``.
    """
    settings = settings or FitSettings()
    units = source.groups() if settings.poles == "shared" else source.channels()
    tasks = [(source, tank, name, settings) for tank, name in units]
    results = map_in_processes(_fit_task, tasks, jobs, on_done)
    by_channel = {(d.tank, d.channel): d for documents in results for d in documents}
    return [by_channel[key] for key in source.channels()]
