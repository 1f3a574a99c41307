"""From a harmonic data file to model documents: our fits and the paper's reference models."""

from __future__ import annotations

import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path, PurePath
from typing import Literal

import numpy as np
import pandas as pd

from ident._files import sha256_of_file
from ident.data.harmonic import complex_response, load_harmonic_csv, select_channel
from ident.fit.bootstrap import SCHEME, bootstrap
from ident.fit.optimize import FitOptions, FitResult, fit_rational
from ident.fit.selection import RULE, CandidateScore, candidate_structures, select_structure
from ident.fit.structure import NONE, Structure, resolve_structure, table2_preset
from ident.fit.weighting import Weighting, row_weights
from ident.metrics import channel_metrics
from ident.models.document import (
    Bootstrap,
    Candidate,
    ConfidenceBand,
    Correlation,
    DelaySearch,
    FitInfo,
    Metrics,
    ModelDocument,
    OrderSelection,
    PaperReference,
    ParallelFormBlock,
    Parameter,
    Provenance,
    Signal,
)
from ident.models.transfer_function import TransferFunction
from ident.paper.table2 import CITATION, PaperFormula, paper_formulas
from ident.version import __version__

INPUT_NAME = {"pitch": "theta", "roll": "phi", "yaw": "psi"}
STABILITY = "enforced: denominator parametrised as positive quadratic and linear factors"


@dataclass(frozen=True)
class DataSource:
    """A validated harmonic table and where it came from."""

    path: str
    sha256: str
    table: pd.DataFrame

    @property
    def provenance(self) -> Provenance:
        return Provenance(data_file=self.path, data_sha256=self.sha256, ident_version=__version__)

    def channels(self) -> list[tuple[str, str]]:
        """(tank, channel) pairs in file order."""
        pairs = self.table[["tank", "channel"]].drop_duplicates()
        return [(str(t), str(c)) for t, c in pairs.itertuples(index=False)]

    def rows(self, tank: str, channel: str) -> pd.DataFrame:
        return select_channel(self.table, tank, channel, self.path)


def load_source(path: str | os.PathLike[str], name: str | None = None) -> DataSource:
    """Load and validate a harmonic CSV, remembering its path and SHA-256.

    ``name`` is the path recorded in provenance (default: ``path`` as given).
    """
    table = load_harmonic_csv(path)
    return DataSource(path=name or PurePath(path).as_posix(), sha256=sha256_of_file(path), table=table)


def model_filename(tank: str, channel: str) -> str:
    """``<tank>_<channel>.json``, with characters unsafe in file names replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", f"{tank}_{channel}") + ".json"


def _signals(rows: pd.DataFrame, channel: str) -> tuple[Signal, Signal]:
    motion = str(rows["motion"].iloc[0])
    return Signal(name=INPUT_NAME[motion], unit="rad"), Signal(name=channel, unit=str(rows["output_unit"].iloc[0]))


def model_document(
    model: TransferFunction,
    rows: pd.DataFrame,
    tank: str,
    channel: str,
    provenance: Provenance,
    fit: FitInfo | None = None,
    reference: PaperReference | None = None,
) -> ModelDocument:
    """A model document for ``model``, with its metrics on the channel's ``rows``."""
    input_signal, output_signal = _signals(rows, channel)
    return ModelDocument(
        tank=tank,
        channel=channel,
        input=input_signal,
        output=output_signal,
        num=model.num.tolist(),
        den=model.den.tolist(),
        delay_s=model.delay_s,
        parallel_form=None if model.parallel is None else ParallelFormBlock.of(model.parallel),
        metrics=Metrics(**channel_metrics(model, rows)),
        fit=fit,
        reference=reference,
        provenance=provenance,
    )


def _document(
    model: TransferFunction,
    source: DataSource,
    tank: str,
    channel: str,
    fit: FitInfo | None = None,
    reference: PaperReference | None = None,
) -> ModelDocument:
    return model_document(model, source.rows(tank, channel), tank, channel, source.provenance, fit, reference)


@dataclass(frozen=True)
class FitSettings:
    """Everything ``ident fit`` lets a user choose, with the library's defaults.

    ``num_order``/``den_order``/``delay`` of None take the ``table2`` preset; an order of
    ``"auto"`` is chosen by :mod:`ident.fit.selection`.
    """

    num_order: int | Literal["auto"] | None = None
    den_order: int | Literal["auto"] | None = None
    delay: str | float | None = None
    weighting: Weighting = "unweighted"
    user_weights: dict[float, float] | None = None
    options: FitOptions = field(default_factory=FitOptions)
    bootstrap: int = 0


CONFIDENCE = 0.95
_Z = 1.959963984540054  # two-sided 95 % normal quantile


def _band_block(result: FitResult) -> ConfidenceBand | None:
    band = result.band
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
        nfev=result.nfev,
        message=result.message,
        parameters=[Parameter(name=p.name, value=p.value, stderr=p.stderr) for p in result.parameters],
        correlation=correlation,
        confidence_band=_band_block(result),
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
    """Fit one channel of ``source``; orders and delay default to the ``table2`` preset."""
    settings = settings or FitSettings()
    rows = source.rows(tank, channel)
    omega, response, weights = _weights(rows, settings)
    if "auto" in (settings.num_order, settings.den_order):
        preset = table2_preset().get((tank, channel))
        delay = settings.delay if settings.delay is not None else (preset.delay if preset else NONE)
        candidates = candidate_structures(
            int(rows["omega_rad_s"].nunique()), _fixed(settings.num_order), _fixed(settings.den_order), delay
        )
        result, scores = select_structure(omega, response, candidates, settings.options, weights)
        info = fit_info(result, settings, preset_used=False)
        info = info.model_copy(update={"order_selection": _order_selection(scores, result.structure)})
    else:
        structure = resolve_structure(tank, channel, settings.num_order, settings.den_order, settings.delay)
        result = fit_rational(omega, response, structure, settings.options, weights)
        info = fit_info(result, settings, preset_used=table2_preset().get((tank, channel)) == structure)
    if settings.bootstrap:
        summary = bootstrap(omega, response, result.structure, settings.bootstrap, settings.options, weights)
        info = info.model_copy(update={"bootstrap": Bootstrap(scheme=SCHEME, **asdict(summary))})
    return _document(result.model, source, tank, channel, fit=info)


def fit_all(source: DataSource, settings: FitSettings | None = None) -> list[ModelDocument]:
    """Fit every channel of ``source``, in file order; nothing is written."""
    return [fit_channel(source, t, c, settings) for t, c in source.channels()]


def paper_model(formula: PaperFormula) -> TransferFunction:
    """A Table 2 model with its signs restored."""
    num, den = formula.coefficients(formula.restored_signs())
    return TransferFunction(num, den, formula.delay_s)


def paper_document(formula: PaperFormula, source: DataSource) -> ModelDocument:
    """A Table 2 model as a document, scored on ``source``."""
    slots = formula.open_sign_slots()
    signs = ", ".join(
        f"s^{formula.numerator[i].power}: {'+' if sign > 0 else '−'}"
        for i, sign in zip(slots, formula.restored_signs(), strict=True)
    )
    reference = PaperReference(
        citation=CITATION,
        table="Table 2; Table A6" if formula.tank == "lox" else "Table 2; Table A7",
        extracted_text=formula.text,
        restored_signs=f"numerator signs restored from the Appendix-B phases ({signs})",
        printed_R_pct=formula.printed_R_pct,
        printed_r_sigma_pct=formula.printed_r_sigma_pct,
    )
    return _document(paper_model(formula), source, formula.tank, formula.channel, reference=reference)


def paper_documents(source: DataSource) -> list[ModelDocument]:
    """All 12 reference models of the paper, scored on ``source``."""
    return [paper_document(f, source) for f in paper_formulas()]


def output_path(out_dir: str | os.PathLike[str], document: ModelDocument) -> Path:
    return Path(out_dir) / model_filename(document.tank, document.channel)
