"""The per-channel engine's model documents: one channel of a data source, fitted alone.

The structure is the ``table2`` preset (the paper's orders, and a delay where it has one) unless
the settings give orders or ``auto``; the fit is :func:`ident.fit.channel.optimize.fit_rational`,
its held-out error :func:`ident.fit.channel.selection.cross_validation_error`.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from ident.data.resolution import phase_sigma_rad
from ident.documents import source_document
from ident.fit.band import confidence_band_block
from ident.fit.channel.bootstrap import SCHEME, bootstrap
from ident.fit.channel.optimize import SPARSE_MAX_FREQUENCIES, FitResult, fit_rational
from ident.fit.channel.selection import (
    RULE,
    CandidateScore,
    candidate_structures,
    cross_validation_error,
    select_structure,
)
from ident.fit.channel.structure import Structure, resolve_structure, table2_preset
from ident.fit.credible import forbidden_pole_warnings
from ident.fit.delay import NONE
from ident.fit.settings import FitOptions, FitSettings, ModelKind
from ident.fit.weighting import weighted_rows
from ident.models.document import (
    Bootstrap,
    Candidate,
    Correlation,
    DelaySearch,
    FitInfo,
    ModelDocument,
    OrderSelection,
    Parameter,
)
from ident.source import DataSource

STABILITY = "enforced: denominator parametrised as positive quadratic and linear factors"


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
        kind=ModelKind.INDEPENDENT.value,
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
        confidence_band=confidence_band_block(result.band),
        delay_search=delay_search,
        warnings=list(result.warnings),
    )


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


def fit_channel_document(source: DataSource, tank: str, channel: str, settings: FitSettings) -> ModelDocument:
    """One channel of ``source`` fitted alone, its orders and delay defaulting to the ``table2``
    preset (see the module docstring)."""
    rows = source.rows(tank, channel)
    step = source.phase_step_deg()
    sigma = phase_sigma_rad(step)
    omega, response, weights = weighted_rows(rows, settings.weighting, settings.user_weights, sigma)
    if "auto" in (settings.num_order, settings.den_order):
        preset = table2_preset().get((tank, channel))
        delay = settings.delay if settings.delay is not None else (preset.delay if preset else NONE)
        candidates = candidate_structures(
            int(rows["omega_rad_s"].nunique()), _fixed(settings.num_order), _fixed(settings.den_order), delay
        )
        result, scores = select_structure(
            omega,
            response,
            candidates,
            settings.options,
            weights,
            allow_out_of_band=settings.allow_out_of_band,
            phase_sigma_rad=sigma,
        )
        info = fit_info(result, settings, preset_used=False)
        info = info.model_copy(update={"order_selection": _order_selection(scores, result.structure)})
    else:
        structure = resolve_structure(tank, channel, settings.num_order, settings.den_order, settings.delay)
        result = fit_rational(omega, response, structure, settings.options, weights, phase_sigma_rad=sigma)
        info = fit_info(result, settings, preset_used=table2_preset().get((tank, channel)) == structure)
    info = info.model_copy(update={"phase_step_deg": step, "output_amplitude_step": source.amplitude_step()})
    forbidden = forbidden_pole_warnings(result.model.poles, omega)
    if forbidden:
        info = info.model_copy(update={"warnings": [*info.warnings, *forbidden]})
    if settings.bootstrap:
        summary = bootstrap(omega, response, result.structure, settings.bootstrap, settings.options, weights)
        info = info.model_copy(update={"bootstrap": Bootstrap(scheme=SCHEME, **asdict(summary))})
    if not settings.held_out_error:
        return source_document(result.model, source, tank, channel, fit=info, cv_rel_err=None)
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
    (:func:`ident.fit.channel.selection.cross_validation_error`, each fold refitted from scratch); None
    where a fold cannot determine the structure, or for dense data (more than
    :data:`ident.fit.channel.optimize.SPARSE_MAX_FREQUENCIES` frequencies)."""
    if np.unique(omega).size > SPARSE_MAX_FREQUENCIES:
        return None  # dense data: a frequency's neighbours already check it, and 12 refits cost 12 fits
    scores = cross_validation_error(omega, response, weights, structure, options)
    return None if scores is None else scores[0]
