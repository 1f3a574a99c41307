"""Table 2 side by side: the paper's models and ours, scored on the same data."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ident.errors import DataError
from ident.models.document import ModelDocument, load_models
from ident.models.transfer_function import format_transfer_function
from ident.pipeline import DataSource, FitSettings, fit_channel, model_filename, paper_documents


def load_fitted(models_dir: str | os.PathLike[str], tank: str, channel: str, source: DataSource) -> ModelDocument:
    """Our fitted model of one channel, checked to come from the same data as ``source``."""
    return fitted_models(models_dir, source, [(tank, channel)])[tank, channel]


def fitted_models(
    models_dir: str | os.PathLike[str], source: DataSource, keys: list[tuple[str, str]] | None = None
) -> dict[tuple[str, str], ModelDocument]:
    """Our fitted models of ``keys`` (default: every channel of ``source``), the folder read once,
    each checked to come from the same data as ``source``."""
    models = load_models(models_dir)
    return {key: _checked(models.get(key), models_dir, *key, source) for key in keys or source.channels()}


def _checked(
    document: ModelDocument | None, models_dir: str | os.PathLike[str], tank: str, channel: str, source: DataSource
) -> ModelDocument:
    path = Path(models_dir) / model_filename(tank, channel)
    if document is None:
        raise DataError(f"{models_dir}: no fitted model for {tank}/{channel}; run `ident fit --all` first")
    if document.provenance.data_sha256 != source.sha256:
        raise DataError(
            f"{path}: fitted on data with sha256 {document.provenance.data_sha256[:12]}…, "
            f"but {source.path} has {source.sha256[:12]}…; refit with `ident fit --all --data {source.path}`"
        )
    return document


def table2_comparison(source: DataSource, models_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """One record per paper channel: the paper's model, ours of the same structure, and the shipped one.

    "ours" is the paper's structure (the ``table2`` preset) fitted to ``source`` channel by
    channel, at its optimum (``--poles independent``): the in-sample comparison with the paper.
    "shipped" is the model in ``models_dir``, by default the shared-mode fit chosen for how well
    it predicts left-out runs. The paper's printed R and r̄σ stand beside ours, computed on
    ``source`` (see :mod:`ident.metrics` for which of them are reproduced).
    """
    papers = paper_documents(source)
    shipped = fitted_models(models_dir, source, [(p.tank, p.channel) for p in papers])
    settings = FitSettings(poles="independent")
    records = []
    for paper in papers:
        ours = fit_channel(source, paper.tank, paper.channel, settings)
        kept = shipped[paper.tank, paper.channel]
        reference = paper.reference
        assert reference is not None
        records.append(
            {
                "tank": paper.tank,
                "channel": paper.channel,
                "paper": {
                    "transfer_function": format_transfer_function(paper.transfer_function),
                    "num": paper.num,
                    "den": paper.den,
                    "delay_s": paper.delay_s,
                    "printed_R_pct": reference.printed_R_pct,
                    "printed_r_sigma_pct": reference.printed_r_sigma_pct,
                    "metrics": paper.metrics.model_dump(),
                },
                "ours": {
                    "transfer_function": format_transfer_function(ours.transfer_function),
                    "num": ours.num,
                    "den": ours.den,
                    "delay_s": ours.delay_s,
                    "metrics": ours.metrics.model_dump(),
                },
                "shipped": {
                    "transfer_function": format_transfer_function(kept.transfer_function),
                    "file": str(Path(models_dir) / model_filename(paper.tank, paper.channel)),
                    "poles": "shared" if kept.group is not None else "independent",
                    "metrics": kept.metrics.model_dump(),
                },
            }
        )
    return records


def _cv(metrics: dict[str, Any]) -> str:
    return "n/a" if metrics.get("cv_rel_err") is None else f"{metrics['cv_rel_err']:.4f}"


def _number(value: float | None, width: int, digits: int) -> str:
    return f"{'—':>{width}}" if value is None else f"{value:{width}.{digits}f}"


def format_comparison(records: list[dict[str, Any]]) -> str:
    """The comparison as a fixed-width text table, then each pair of transfer functions."""
    header = (
        f"{'tank':9} {'chan':4} | {'R printed':>9} {'R paper':>8} {'R ours':>7} | "
        f"{'r̄σ printed':>10} {'r̄σ data':>8} | {'err paper':>9} {'err ours':>8} {'floor':>6} | "
        f"{'dist paper':>10} {'dist ours':>9} | {'cv ours':>7} | {'err shipped':>11} {'cv shipped':>10}"
    )
    lines = [header, "-" * len(header)]
    for r in records:
        p, o = r["paper"]["metrics"], r["ours"]["metrics"]
        printed_R, printed_r_sigma = r["paper"]["printed_R_pct"], r["paper"]["printed_r_sigma_pct"]
        goodness = f"{_number(p['R_pct'], 8, 1)} {_number(o['R_pct'], 7, 1)}"
        lines.append(
            f"{r['tank']:9} {r['channel']:4} | {printed_R:9.1f} {goodness} | "
            f"{printed_r_sigma:10.2f} {p['r_sigma_pct']:8.2f} | "
            f"{p['rel_err']:9.4f} {o['rel_err']:8.4f} {p['nonlinearity_floor']:6.3f} | "
            f"{p['rel_err_means']:10.4f} {o['rel_err_means']:9.4f} | {_cv(o):>7} | "
            f"{r['shipped']['metrics']['rel_err']:11.4f} {_cv(r['shipped']['metrics']):>10}"
        )
    lines += [
        "",
        "R: Appendix C (root form) on per-frequency complex means; the printed R is reproduced on the",
        "pitch channels only (roll: the paper probably used CFD time histories). R is undefined ('—') for",
        "a pure gain, whose least-squares fit is the data's mean, R's reference. r̄σ: Appendix C in the",
        "convention that reproduces Tables A6/A7 (dB magnitudes, sample deviation). err: ‖G−Ĝ‖/‖G‖ over",
        "all rows; floor: err of the per-frequency means themselves; dist: ‖Ḡ−Ĝ‖/‖Ḡ‖ over the means.",
        "ours: the paper's structure fitted to the same data at its optimum (--poles independent). shipped: the",
        "model in the models folder, by default the shared-mode fit, chosen for its held-out error. cv: the",
        "held-out error ‖Ĝ−Ḡ‖/‖Ḡ‖ with each interior frequency left out and the model refitted from scratch;",
        "a model 2× closer to its own data can predict the runs it has not seen worse (see the cv columns).",
        "",
    ]
    for r in records:
        lines.append(f"{r['tank']}/{r['channel']}")
        lines.append(f"  paper: {r['paper']['transfer_function']}")
        lines.append(f"  ours:  {r['ours']['transfer_function']}")
        lines.append(f"  shipped ({r['shipped']['poles']} poles): {r['shipped']['transfer_function']}")
    return "\n".join(lines)
