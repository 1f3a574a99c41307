"""From a harmonic data file to model documents: our fits and the paper's reference models."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path, PurePath

import pandas as pd

from ident._files import sha256_of_file
from ident.data.harmonic import complex_response, load_harmonic_csv, select_channel
from ident.fit.optimize import FitResult, SearchSettings, fit_rational
from ident.fit.structure import Structure, resolve_structure, table2_preset
from ident.metrics import channel_metrics
from ident.models.document import (
    FitInfo,
    Metrics,
    ModelDocument,
    PaperReference,
    Parameter,
    Provenance,
    Signal,
)
from ident.models.transfer_function import TransferFunction
from ident.paper.table2 import CITATION, PaperFormula, paper_formulas
from ident.version import __version__

INPUT_NAME = {"pitch": "theta", "roll": "phi", "yaw": "psi"}
FIT_METHOD = "sk-start+varpro-multistart+lmfit"
WEIGHTING = "none: complex output error over every row (equivalently, over per-frequency complex means)"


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


def _document(
    model: TransferFunction,
    source: DataSource,
    tank: str,
    channel: str,
    fit: FitInfo | None = None,
    reference: PaperReference | None = None,
) -> ModelDocument:
    rows = source.rows(tank, channel)
    input_signal, output_signal = _signals(rows, channel)
    return ModelDocument(
        tank=tank,
        channel=channel,
        input=input_signal,
        output=output_signal,
        num=model.num.tolist(),
        den=model.den.tolist(),
        delay_s=model.delay_s,
        metrics=Metrics(**channel_metrics(model, rows)),
        fit=fit,
        reference=reference,
        provenance=source.provenance,
    )


def _fit_info(result: FitResult, preset_used: bool) -> FitInfo:
    structure = result.structure
    settings = {
        "preset": "table2" if preset_used else "user",
        "delay": structure.delay,
        "weighting": WEIGHTING,
        "stability": "enforced: denominator parametrised as positive quadratic and linear factors",
        "delay_search_range_s": [0.0, result.max_delay_s] if structure.delay_is_free else None,
        **result.settings.as_dict(),
        "starts": result.starts,
    }
    return FitInfo(
        method=FIT_METHOD,
        num_order=structure.num_order,
        den_order=structure.den_order,
        settings=settings,
        success=result.success,
        nfev=result.nfev,
        message=result.message,
        parameters=[Parameter(name=p.name, value=p.value, stderr=p.stderr) for p in result.parameters],
    )


def fit_channel(
    source: DataSource,
    tank: str,
    channel: str,
    num_order: int | None = None,
    den_order: int | None = None,
    delay: str | float | None = None,
    settings: SearchSettings | None = None,
) -> ModelDocument:
    """Fit one channel of ``source``; orders and delay default to the ``table2`` preset."""
    rows = source.rows(tank, channel)
    structure: Structure = resolve_structure(tank, channel, num_order, den_order, delay)
    preset_used = table2_preset().get((tank, channel)) == structure
    result = fit_rational(rows["omega_rad_s"].to_numpy(float), complex_response(rows), structure, settings)
    return _document(result.model, source, tank, channel, fit=_fit_info(result, preset_used))


def fit_all(
    source: DataSource,
    num_order: int | None = None,
    den_order: int | None = None,
    delay: str | float | None = None,
    settings: SearchSettings | None = None,
) -> list[ModelDocument]:
    """Fit every channel of ``source``, in file order; nothing is written."""
    return [fit_channel(source, t, c, num_order, den_order, delay, settings) for t, c in source.channels()]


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
