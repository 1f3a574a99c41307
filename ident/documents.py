"""Model documents from a transfer function and the CFD rows it models: metrics and provenance."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from ident.metrics import channel_metrics
from ident.models.document import (
    EmmBlock,
    FitInfo,
    GroupBlock,
    Metrics,
    ModelDocument,
    PaperReference,
    ParallelFormBlock,
    Provenance,
    Signal,
)
from ident.models.rounding import round_floats
from ident.models.transfer_function import TransferFunction
from ident.source import DataSource, model_filename

INPUT_NAME = {"pitch": "theta", "roll": "phi", "yaw": "psi"}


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
    cv_rel_err: float | None = None,
    group: GroupBlock | None = None,
    emm: EmmBlock | None = None,
    exact: bool = False,
) -> ModelDocument:
    """A model document for ``model``, with its metrics on the channel's ``rows``.

    Every float is written to :data:`ident.models.rounding.SIGNIFICANT_DIGITS` significant
    digits, the model's coefficients before it is scored (see :mod:`ident.models.rounding`),
    except, with ``exact``, num/den: those of a mechanical model are computed from its rounded
    parameters, and keep every digit so that they equal what the parameters imply.
    """
    input_signal, output_signal = _signals(rows, channel)
    model = model if exact else model.rounded()
    document = ModelDocument(
        tank=tank,
        channel=channel,
        input=input_signal,
        output=output_signal,
        num=model.num.tolist(),
        den=model.den.tolist(),
        delay_s=model.delay_s,
        parallel_form=None if model.parallel is None else ParallelFormBlock.of(model.parallel),
        metrics=Metrics(**channel_metrics(model, rows), cv_rel_err=cv_rel_err),
        fit=fit,
        group=group,
        emm=emm,
        reference=reference,
        provenance=provenance,
    )
    data = round_floats(document.model_dump(mode="json", by_alias=True))
    if exact:
        data["num"], data["den"] = model.num.tolist(), model.den.tolist()
    return ModelDocument.model_validate(data)


def source_document(
    model: TransferFunction,
    source: DataSource,
    tank: str,
    channel: str,
    fit: FitInfo | None = None,
    reference: PaperReference | None = None,
    cv_rel_err: float | None = None,
    group: GroupBlock | None = None,
    emm: EmmBlock | None = None,
    exact: bool = False,
) -> ModelDocument:
    """:func:`model_document` on the rows of ``tank``/``channel`` in ``source``, with its provenance."""
    rows = source.rows(tank, channel)
    return model_document(model, rows, tank, channel, source.provenance, fit, reference, cv_rel_err, group, emm, exact)


def output_path(out_dir: str | os.PathLike[str], document: ModelDocument) -> Path:
    return Path(out_dir) / model_filename(document.tank, document.channel)
