"""The shared-mode engine's model documents: every channel of one tank under one motion, fitted
jointly with shared poles, one document each, which records the group, its modes and why its
structure was chosen.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ident.data.resolution import phase_sigma_rad
from ident.documents import source_document
from ident.errors import ModelSpecError
from ident.fit.band import confidence_band_block
from ident.fit.credible import forbidden_pole_warnings, poles_on_bounds
from ident.fit.delay import NONE, default_max_delay, delay_grid
from ident.fit.group.model import ChannelData, ChannelPart, GroupFit, GroupStructure, data_frequencies
from ident.fit.group.selection import RULE, GroupScore, cross_validate, select_group
from ident.fit.group.solve import fit_group
from ident.fit.group.uncertainty import GroupUncertainty, group_uncertainty
from ident.fit.settings import FitSettings, ModelKind
from ident.fit.weighting import weighted_rows
from ident.models.document import (
    ChannelPartBlock,
    DelaySearch,
    FitInfo,
    GroupBlock,
    GroupCandidate,
    GroupMode,
    GroupSelectionBlock,
    ModelDocument,
    Parameter,
)
from ident.models.mechanical import dc_zeros
from ident.source import DataSource


def _channel_data(rows: pd.DataFrame, settings: FitSettings, phase_sigma_rad: float | None) -> ChannelData:
    return ChannelData(
        *weighted_rows(rows, settings.weighting, settings.user_weights, phase_sigma_rad), phase_sigma_rad
    )


def _part_block(part: ChannelPart) -> ChannelPartBlock:
    return ChannelPartBlock(
        carries_modes=part.dynamic, poly_order=part.poly_order, delay=part.delay, dc_zeros=part.dc_zeros
    )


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
    warnings = forbidden_pole_warnings(model.poles, data_omega)  # possible with --allow-out-of-band only
    if part.dynamic:
        warnings += poles_on_bounds(fit.modes, fit.real_poles, data_omega, settings.allow_out_of_band)
    return FitInfo(
        kind=ModelKind.SHARED.value,
        method="shared",
        refined=True,
        weighting=settings.weighting,
        num_order=model.num_order,
        den_order=model.den_order,
        settings={
            "stages": "poles fitted jointly (variable projection, grid starts, Levenberg–Marquardt), "
            "then each channel's part to them",
            "stability": "enforced: poles parametrised by ωn > 0, ζ > 0 and real p > 0",
            "credible_poles": "off (--allow-out-of-band)" if settings.allow_out_of_band else "enforced",
            "max_delay_s": max_delay_s,
            "starts": fit.poles.starts,
            "search_effort": settings.options.search_effort,
        },
        success=fit.poles.converged,
        message="converged local search" if fit.poles.converged else "the local search stopped before it converged",
        parameters=parameters,
        confidence_band=confidence_band_block(uncertainty.bands[index]),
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
    (:func:`ident.fit.group.selection.select_group`) unless ``structure`` is given, in channel
    order; each document records the group, its modes, the candidates and its ``cv_rel_err``.
    """
    settings = settings or FitSettings()
    names = source.group_channels(tank, motion)
    step = source.phase_step_deg()
    channels = [_channel_data(source.rows(tank, name), settings, phase_sigma_rad(step)) for name in names]
    data_omega = data_frequencies(channels)
    for name, channel in zip(names, channels, strict=True):
        missing = np.setdiff1d(data_omega, channel.omega)
        if missing.size:  # the loads of one run share its frequencies; a fold would have nothing to predict
            raise ModelSpecError(
                f"{source.path}: {tank}/{name} has no rows at ω = {', '.join(f'{w:g}' for w in missing)} rad/s, "
                f"where other channels of {tank}/{motion} have: shared modes need the channels of a group measured "
                "at the same frequencies (fit it with --poles independent, or add the rows)"
            )
    max_delay = settings.options.max_delay_s or default_max_delay(data_omega)
    allow_delay = settings.delay != NONE
    selection_block, covariance = None, None
    if structure is None:
        if data_omega.size < 3:  # no interior frequency to leave out: nothing to choose a structure by
            listed = ", ".join(f"{w:g}" for w in data_omega)
            raise ModelSpecError(
                f"{source.path}: {tank}/{motion} has {data_omega.size} frequencies ({listed} rad/s); choosing its "
                "shared structure needs at least 3, one inside the band to leave out: add runs, or fit one channel "
                "with a fixed structure (--model independent --num-order N --den-order D)"
            )
        zeros = [dc_zeros(motion, name) for name in names]
        effort = settings.options.search_effort
        selection = select_group(channels, allow_delay, settings.allow_out_of_band, max_delay, zeros, effort)
        fit, cv_errors, covariance = selection.fit, selection.chosen.cv_rel_errors, selection.covariance
        rule = RULE
        if selection.chosen_on is not None:
            rule += (
                f"; dense data ({data_omega.size} frequencies): chosen on {selection.chosen_on} of them, evenly "
                "spaced by rank, and the chosen structure fitted to every row"
            )
        if selection.n_folds < len(selection.folds_omega):
            rule += (
                f"; {selection.n_folds} folds, fold k leaving out every {selection.n_folds}th interior frequency "
                "from the k-th on"
            )
        selection_block = GroupSelectionBlock(
            rule=rule,
            folds_omega_rad_s=list(selection.folds_omega),
            candidates=[_group_candidate(c, names) for c in selection.candidates],
            chosen=selection.candidates.index(selection.chosen),
            dc_decision=selection.dc_decision,
        )
    else:
        effort = settings.options.search_effort
        fit = fit_group(channels, structure, max_delay, settings.allow_out_of_band, effort)
        try:
            cv_errors: tuple[float | None, ...] = cross_validate(
                channels, structure, max_delay, settings.allow_out_of_band, effort
            ).cv_rel_errors
        except ModelSpecError:  # a fold has too few frequencies for the structure
            cv_errors = (None,) * len(names)
    carriers = [n for n, p in zip(names, fit.structure.parts, strict=True) if p.dynamic]
    uncertainty = group_uncertainty(fit, channels, covariance)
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
        info = info.model_copy(update={"phase_step_deg": step, "output_amplitude_step": source.amplitude_step()})
        documents.append(
            source_document(fit.models[index], source, tank, name, fit=info, cv_rel_err=cv_errors[index], group=group)
        )
    return documents


def _part(block: ChannelPartBlock) -> ChannelPart:
    return ChannelPart(block.carries_modes, block.poly_order, block.delay, block.dc_zeros)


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
