"""Table 2 side by side: the paper's models and ours, scored on the same data."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ident._cache import cached_text
from ident._files import loads_json
from ident._parallel import available_cores, map_in_processes
from ident.documents import model_filename
from ident.errors import IdentError, SchemaError
from ident.fit.channel.structure import table2_preset
from ident.metrics import channel_metrics
from ident.models.document import IndependentSettings, ModelDocument, load_model, load_models, parse_model
from ident.models.formatting import format_transfer_function
from ident.paper.documents import paper_documents
from ident.source import DataSource
from ident.version import __version__

#: Below a models folder: the paper's structures fitted channel by channel at their optimum
#: (``--poles independent``), which ``ident table`` and the report compare with. Not the
#: default models; shipped so that neither has to refit them (and import lmfit).
INDEPENDENT_SUBDIR = "independent"
#: Below a models folder: the equivalent mechanical models (``--model emm``), which the report
#: and ``ident table`` show beside the rational models.
EMM_SUBDIR = "emm"


def _is_model(text: str) -> bool:
    """A cached fit that parses as a model document (a truncated or edited entry is refitted)."""
    try:
        parse_model(loads_json(text, "cached fit", SchemaError), "cached fit")
    except SchemaError:
        return False
    return True


def independent_fit(task: tuple[DataSource, str, str]) -> ModelDocument:
    """The independent fit of one channel at the paper's structure (``--poles independent``),
    cached by data and code (:mod:`ident._cache`); a task for a worker process."""
    from ident.fit.engine import fit_document
    from ident.fit.settings import FitSettings

    source, tank, channel = task
    settings = FitSettings(kind="independent")
    text = cached_text(
        "independent-fit",
        [source.path, source.sha256, tank, channel, repr(settings)],
        lambda: fit_document(source, tank, channel, settings).dumps(),
        valid=_is_model,
    )
    label = f"cached fit of {tank}/{channel}"
    return parse_model(loads_json(text, label, SchemaError), label)


def independent_fits(
    source: DataSource,
    models_dir: str | os.PathLike[str] | None = None,
    on_done: Callable[[], None] | None = None,
) -> dict[tuple[str, str], ModelDocument]:
    """:func:`independent_fit` of every channel of ``source`` that Table 2 has a structure for,
    on all cores; ``ident table`` and the report compare with these. Those that
    ``<models_dir>/independent/`` holds for the same data (:func:`shipped_independent_fits`) are
    read, not refitted."""
    keys = independent_fit_keys(source)
    found = shipped_independent_fits(models_dir, source, keys) if models_dir is not None else {}
    missing = [key for key in keys if key not in found]
    fits = map_in_processes(independent_fit, [(source, *key) for key in missing], available_cores(), on_done)
    found.update(zip(missing, fits, strict=True))
    return {key: found[key] for key in keys}


def shipped_independent_fits(
    models_dir: str | os.PathLike[str], source: DataSource, keys: list[tuple[str, str]]
) -> dict[tuple[str, str], ModelDocument]:
    """The independent fits of ``keys`` in ``<models_dir>/independent/`` that can stand for a refit.

    A file stands for one when it is an independent fit (no shared-mode group) at the paper's
    structure (the ``table2`` preset) of the same data (its provenance's sha256 is that of
    ``source``) by this version of ident: the fit is deterministic, so it is what a refit would
    give (``ident rebuild`` writes them, and a test fails when the shipped ones are stale).
    Any other file there, or none, means a refit: a wrong file is never an error, only slower.
    """
    folder = Path(models_dir) / INDEPENDENT_SUBDIR
    found = {}
    for key in keys:
        try:
            document = load_model(folder / model_filename(*key))
        except IdentError:
            continue
        settings = document.fit.settings if document.fit is not None else None
        if (
            (document.tank, document.channel) == key
            and document.provenance.data_sha256 == source.sha256
            and document.provenance.ident_version == __version__
            and document.fit.kind == "independent"
            and isinstance(settings, IndependentSettings)
            and settings.preset == "table2"
        ):
            found[key] = document
    return found


def emm_groups(source: DataSource) -> list[tuple[str, str]]:
    """The (tank, motion) groups of ``source`` that a mechanical model describes: pitch or roll,
    every channel one of :data:`ident.models.mechanical.ROLES`."""
    from ident.models.mechanical import ROLES

    return [
        (tank, motion)
        for tank, motion in source.groups()
        if motion in ROLES and set(source.group_channels(tank, motion)) <= set(ROLES[motion])
    ]


def emm_fits(
    source: DataSource, models_dir: str | os.PathLike[str] | None = None, tanks: Any = None
) -> dict[tuple[str, str], ModelDocument]:
    """The mechanical model of every group of ``source`` it describes (:func:`emm_groups`), by
    (tank, channel): read from ``<models_dir>/emm/`` where a file stands for a refit (the same
    data, this version, kind emm: the fit is deterministic), else fitted (0.1 s a group),
    checked against ``tanks`` (an :class:`ident.models.tanks.TankFile`) where given."""
    found: dict[tuple[str, str], ModelDocument] = {}
    for tank, motion in emm_groups(source):
        keys = [(tank, channel) for channel in source.group_channels(tank, motion)]
        shipped = {}
        for key in keys if models_dir is not None else []:
            try:
                document = load_model(Path(models_dir) / EMM_SUBDIR / model_filename(*key))
            except IdentError:
                break
            spec = None if tanks is None else tanks.tanks.get(tank)
            if (
                (document.tank, document.channel) != key
                or document.kind != "emm"
                or document.provenance.data_sha256 != source.sha256
                or document.provenance.ident_version != __version__
                or document.emm is None
                or document.emm.tank_spec != spec  # checked against another tank file, or none
            ):
                break
            shipped[key] = document
        if len(shipped) == len(keys):
            found.update(shipped)
        else:  # the engine is imported only here: reading the shipped files loads no fitter
            from ident.fit.engine import engine
            from ident.fit.settings import FitSettings, ModelKind

            settings = FitSettings(kind=ModelKind.EMM, tanks=tanks)
            documents = engine(ModelKind.EMM).fit_unit(source, tank, motion, settings)
            found.update({(d.tank, d.channel): d for d in documents})
    return found


def independent_fit_keys(source: DataSource) -> list[tuple[str, str]]:
    """The channels of ``source`` that Table 2 has a structure for, in file order."""
    return [key for key in source.channels() if key in table2_preset()]


def _model_record(document: ModelDocument, **extra: Any) -> dict[str, Any]:
    """A model's record in the comparison: its transfer function, ``extra``, then its metrics."""
    return {
        "transfer_function": format_transfer_function(document.transfer_function),
        "num": document.num,
        "den": document.den,
        "delay_s": document.delay_s,
        **extra,
        "metrics": document.metrics.model_dump(),
    }


def _paper_record(paper: ModelDocument) -> dict[str, Any]:
    reference = paper.reference
    assert reference is not None
    return _model_record(
        paper, printed_R_pct=reference.printed_R_pct, printed_r_sigma_pct=reference.printed_r_sigma_pct
    )


def table2_comparison(source: DataSource, models_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """One record per channel of ``source``: the paper's model, ours of the same structure, the shipped one.

    A channel the paper has no model of (a user's own tank or channel) has ``paper`` and
    ``ours`` None, and its paper columns print blank.

    "ours" is the paper's structure (the ``table2`` preset) fitted to ``source`` channel by
    channel, at its optimum (``--poles independent``): the in-sample comparison with the paper.
    "shipped" is the model in ``models_dir``, by default the shared-mode fit chosen for how well
    it predicts left-out runs. The paper's printed R and r̄σ stand beside ours, computed on
    ``source`` (see :mod:`ident.metrics` for which of them are reproduced).
    """
    papers = {(p.tank, p.channel): p for p in paper_documents(source)}
    shipped = load_models(models_dir, source, source.channels())
    alone = independent_fits(source, models_dir)
    mechanical = emm_fits(source, models_dir)
    records = []
    for tank, channel in source.channels():
        paper = papers.get((tank, channel))
        ours = alone.get((tank, channel))
        kept = shipped[tank, channel]
        _check_stored_metrics(kept, source, Path(models_dir) / model_filename(tank, channel))
        emm = mechanical.get((tank, channel))
        records.append(
            {
                "tank": tank,
                "channel": channel,
                "paper": None if paper is None else _paper_record(paper),
                "ours": None if ours is None else _model_record(ours),
                "shipped": {
                    "transfer_function": format_transfer_function(kept.transfer_function),
                    "file": str(Path(models_dir) / model_filename(tank, channel)),
                    "poles": kept.kind,
                    "metrics": kept.metrics.model_dump(),
                },
                "emm": None if emm is None else _model_record(emm, mechanical_model=emm.emm.model_dump(by_alias=True)),
            }
        )
    return records


#: Stored and recomputed errors further apart than this (relative) mean an edited file: the
#: stored one is rounded to 6 significant digits.
METRIC_TOLERANCE = 1e-4


def _check_stored_metrics(document: ModelDocument, source: DataSource, path: Path) -> None:
    """Refuse a model whose stored error is not what its coefficients give on ``source``: a file
    edited after its fit would otherwise be printed with the error of the fit it no longer is."""
    stored = document.metrics.rel_err
    recomputed = channel_metrics(document.transfer_function, source.rows(document.tank, document.channel))["rel_err"]
    if stored is None or recomputed is None:
        return
    if abs(float(recomputed) - stored) > METRIC_TOLERANCE * max(abs(stored), 1e-12):
        raise SchemaError(
            f"{path}: its stored rel_err {stored:.6g} is not what its coefficients give on {source.path} "
            f"({float(recomputed):.6g}): the file was edited after its fit; refit it, or remove it"
        )


def _mechanical_lines(records: list[dict[str, Any]]) -> list[str]:
    """One line per mechanical model (tank and motion): its modes with 1σ, and why it is not physical."""
    lines, seen = [], set()
    for r in records:
        block = (r.get("emm") or {}).get("mechanical_model")
        if block is None or (block["tank"], block["motion"]) in seen:
            continue
        seen.add((block["tank"], block["motion"]))
        modes = "; ".join(
            f"m {m['mass_kg']['value']:.4g} ± {m['mass_kg']['stderr'] or 0:.2g} kg, "
            f"ωn {m['omega_n_rad_s']['value']:.4g} rad/s, ζ {m['zeta']['value']:.3g}"
            for m in block["modes"]
        )
        lines.append(f"  {block['tank']}/{block['motion']}: {modes}" + ("" if block["physical"] else " (not physical)"))
        lines += [f"    {problem}" for problem in block["problems"]]
    return ["equivalent mechanical models (--model emm, 1σ):", *lines, ""] if lines else []


def _held_out(metrics: dict[str, Any]) -> str:
    """The held-out error with each interior frequency left out: the honest one (``ident
    validate``, structure re-chosen in each fold) where the model carries it; else the
    fixed-structure ``cv_rel_err``, marked ``*`` (honest for a structure fixed in advance, as the
    paper's are; biased low for one that was chosen)."""
    honest = (metrics.get("held_out") or {}).get("loo")
    if honest is not None:
        return f"{honest:.3f} "
    return "n/a " if metrics.get("cv_rel_err") is None else f"{metrics['cv_rel_err']:.3f}*"


def _number(value: float | None, width: int, digits: int) -> str:
    return f"{'—':>{width}}" if value is None else f"{value:{width}.{digits}f}"


#: The table's column groups: (title, width in characters).
_GROUPS = (("", 13), ("R (%)", 19), ("r̄σ (%)", 11), ("error, all rows", 20), ("to means", 13),
           ("held-out", 14), ("shipped", 6))  # fmt: skip


def format_comparison(records: list[dict[str, Any]]) -> str:
    """The comparison as a fixed-width text table (about 100 columns), then each pair of
    transfer functions."""
    titles = " ".join(f"{title:^{width}}" for title, width in _GROUPS)
    header = (
        f"{'channel':13} {'printed':>7} {'paper':>5} {'ours':>5} {'print':>5} {'data':>5} {'paper':>6} {'ours':>6} "
        f"{'floor':>6} {'paper':>6} {'ours':>6} {'ours':>7} {'shipped':>6} {'error':>6}"
    )
    lines = [titles.rstrip(), header, "-" * len(header)]
    for r in records:
        shipped = r["shipped"]["metrics"]  # the data's own figures (r̄σ, floor) are the same in every model
        p = r["paper"]["metrics"] if r["paper"] else {}
        o = r["ours"]["metrics"] if r["ours"] else {}
        printed = r["paper"] or {}
        lines.append(
            f"{r['tank'] + '/' + r['channel']:13} {_number(printed.get('printed_R_pct'), 7, 1)} "
            f"{_number(p.get('R_pct'), 5, 1)} {_number(o.get('R_pct'), 5, 1)} "
            f"{_number(printed.get('printed_r_sigma_pct'), 5, 2)} {_number(shipped['r_sigma_pct'], 5, 2)} "
            f"{_number(p.get('rel_err'), 6, 3)} {_number(o.get('rel_err'), 6, 3)} "
            f"{shipped['nonlinearity_floor']:6.3f} "
            f"{_number(p.get('rel_err_means'), 6, 3)} {_number(o.get('rel_err_means'), 6, 3)} "
            f"{_held_out(o) if o else '—':>7} {_held_out(shipped):>7} {shipped['rel_err']:6.3f}"
        )
    lines += [
        "",
        "R: Appendix C (root form) on per-frequency complex means; the printed R is reproduced on the",
        "pitch channels only (roll: the paper probably used CFD time histories). R is undefined ('—') for",
        "a pure gain, whose least-squares fit is the data's mean, R's reference. r̄σ: Appendix C in the",
        "convention that reproduces Tables A6/A7 (dB magnitudes, sample deviation). err: ‖G−Ĝ‖/‖G‖ over",
        "all rows; floor: err of the per-frequency means themselves; dist: ‖Ḡ−Ĝ‖/‖Ḡ‖ over the means.",
        "ours: the paper's structure fitted to the same data at its optimum (--model independent). shipped: the",
        "model in the models folder, by default the shared-mode fit, chosen for its held-out error. held-out:",
        "‖Ĝ−Ḡ‖/‖Ḡ‖ with each interior frequency left out and the model refitted from scratch (ident validate);",
        "*: the structure held fixed in each fold (honest for the paper's fixed structures, biased low for a",
        "chosen one). A model 2× closer to its own data can predict the runs it has not seen worse.",
        "—: not defined, or no paper model of that channel.",
        "",
        *_mechanical_lines(records),
    ]
    for r in records:
        lines.append(f"{r['tank']}/{r['channel']}")
        if r["paper"]:
            lines.append(f"  paper: {r['paper']['transfer_function']}")
        if r["ours"]:
            lines.append(f"  ours:  {r['ours']['transfer_function']}")
        lines.append(f"  shipped ({r['shipped']['poles']} poles): {r['shipped']['transfer_function']}")
        if r.get("emm"):
            lines.append(f"  emm (err {r['emm']['metrics']['rel_err']:.4f}): {r['emm']['transfer_function']}")
    return "\n".join(lines)
