"""How far a model can be trusted: CFD runs held out, every choice remade without them, and predicted.

A *fold* holds out some rows of one group (a tank under one motion), fits the group's
channels from scratch on the rest, through the very code of ``ident fit`` (the engine of the
model kind, :mod:`ident.fit.engine`: the structure, the quasi-static test, the damping floor and
the delay's range are all chosen again, on the reduced data), and predicts the rows held out.
The schemes:

``loo``
    each interior frequency of the group in turn (every amplitude there);
``pairs``
    each pair of adjacent interior frequencies;
``edges``
    the lowest, then the highest frequency: extrapolation, which moves the data band;
``amplitude``
    one input amplitude at every frequency: whether a model fitted to the other amplitudes
    predicts it. No amplitude-independent model can do better than the mean of the other
    amplitudes, so that is reported too (:attr:`Validation.amplitude_floor`).

Per channel and scheme the error is

.. math:: e = \\lVert \\hat G - G\\rVert / \\lVert G\\rVert

over all the points held out in the scheme's folds: G the complex mean of the rows held out at
a frequency (the held-out amplitude's own row in ``amplitude``), :math:`\\hat G` the prediction
of the model fitted without them (:func:`ident.fit.validation.held_out_error`). ``loo`` is
exactly what deleting each interior frequency from the CSV and rerunning ``ident fit --all``
gives: the groups are fitted independently of each other.
"""

from __future__ import annotations

import hashlib
import itertools
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ident._parallel import Executor, local_executor
from ident.data.harmonic import complex_response, harmonic_csv_text
from ident.errors import DataError, IdentError, ModelSpecError
from ident.fit.settings import FitOptions, FitSettings, ModelKind
from ident.fit.validation import held_out_error
from ident.models.document import ModelDocument
from ident.models.rounding import round_floats
from ident.source import DataSource
from ident.version import __version__

__all__ = [
    "SCHEMES",
    "Fold",
    "Validation",
    "amplitude_floor",
    "check_held_out_targets",
    "fold_sets",
    "folds",
    "validate",
    "with_held_out",
]

#: The schemes, in the order they are run and reported.
SCHEMES = ("loo", "pairs", "edges", "amplitude")


@dataclass(frozen=True)
class Fold:
    """Rows held out of one group: at ``omega_rad_s`` (every amplitude), or, in the amplitude
    scheme, every row of input amplitude ``amplitude_deg``."""

    scheme: str
    tank: str
    motion: str
    omega_rad_s: tuple[float, ...] = ()
    amplitude_deg: float | None = None

    def held_out(self, table: pd.DataFrame) -> np.ndarray:
        """The rows of ``table`` this fold holds out (a boolean mask)."""
        group = (table["tank"] == self.tank) & (table["motion"] == self.motion)
        if self.amplitude_deg is not None:
            return (group & (table["input_amplitude_deg"] == self.amplitude_deg)).to_numpy()
        return (group & table["omega_rad_s"].isin(self.omega_rad_s)).to_numpy()

    def describe(self) -> str:
        if self.amplitude_deg is not None:
            return f"{self.tank}/{self.motion} without A = {self.amplitude_deg:g}°"
        return f"{self.tank}/{self.motion} without ω = {', '.join(f'{w:g}' for w in self.omega_rad_s)} rad/s"


def folds(source: DataSource, scheme: str) -> list[Fold]:
    """Every fold of ``scheme`` over the groups of ``source``, in file order.

    Examples
    --------
    >>> import pandas as pd
    >>> rows = [("t", "pitch", 10.0, w, "F", 1.0, 0.0, "N", "x") for w in (1.0, 2.0, 3.0, 4.0, 5.0)]
    >>> table = pd.DataFrame(rows, columns=["tank", "motion", "input_amplitude_deg", "omega_rad_s", "channel",
    ...                                     "output_amplitude", "output_phase_deg", "output_unit", "source_table"])
    >>> source = DataSource("t.csv", "0" * 64, table)
    >>> [f.omega_rad_s for f in folds(source, "pairs")], [f.omega_rad_s for f in folds(source, "edges")]
    ([(2.0, 3.0), (3.0, 4.0)], [(1.0,), (5.0,)])
    """
    if scheme not in SCHEMES:
        raise ModelSpecError(f"{{s}} must be among {', '.join(SCHEMES)}, got {scheme!r}", s="schemes")
    found = []
    for tank, motion in source.groups():
        rows = source.table[(source.table["tank"] == tank) & (source.table["motion"] == motion)]
        omega = sorted(float(w) for w in rows["omega_rad_s"].unique())
        interior = omega[1:-1]
        if scheme == "loo":
            found += [Fold(scheme, tank, motion, (w,)) for w in interior]
        elif scheme == "pairs":
            found += [Fold(scheme, tank, motion, pair) for pair in itertools.pairwise(interior)]
        elif scheme == "edges":
            found += [Fold(scheme, tank, motion, (w,)) for w in omega[:1] + omega[-1:]] if len(omega) > 2 else []
        else:
            amplitudes = sorted(float(a) for a in rows["input_amplitude_deg"].unique())
            found += [Fold(scheme, tank, motion, amplitude_deg=a) for a in amplitudes] if len(amplitudes) > 1 else []
    return found


def _reduced(source: DataSource, fold: Fold) -> DataSource:
    """The group's rows without the fold's, as a data source of their own (provenance: its own hash)."""
    table = source.table
    group = (table["tank"] == fold.tank) & (table["motion"] == fold.motion)
    kept = table[group.to_numpy() & ~fold.held_out(table)].reset_index(drop=True)
    digest = hashlib.sha256(harmonic_csv_text(kept).encode()).hexdigest()
    return DataSource(path=f"{source.path} ({fold.describe()})", sha256=digest, table=kept)


#: What one fold gives, per channel: (predicted, measured) at each held-out point, or why none.
Outcome = dict[str, list[tuple[complex, complex]] | str]


def fold_sets(
    source: DataSource, kinds: Sequence[ModelKind], schemes: Sequence[str]
) -> list[tuple[ModelKind, list[Fold]]]:
    """The folds as they are run: one task per model kind, scheme and group, its folds in series.

    A group's folds refit much the same data: the ``loo`` fold without ω_a fits, in its own
    structure choice, the data without ω_a and ω_b, as the fold without ω_b does. Run in one
    process, the second is the first's fit remembered (:mod:`ident.fit.memo`), the same bytes.
    """
    sets: list[tuple[ModelKind, list[Fold]]] = []
    for kind in kinds:
        for scheme in schemes:
            by_group: dict[tuple[str, str], list[Fold]] = {}
            for fold in folds(source, scheme):
                by_group.setdefault((fold.tank, fold.motion), []).append(fold)
            sets += [(kind, group_folds) for group_folds in by_group.values()]
    return sets


def _fold_set_task(task: tuple[DataSource, ModelKind, list[Fold], int]) -> list[Outcome]:
    """:func:`_fold_task` of each fold of a set (:func:`fold_sets`), in order, in this process."""
    from ident.fit.memo import remembering_fits

    source, kind, fold_set, effort = task
    with remembering_fits():
        return [_fold_task(source, kind, fold, effort) for fold in fold_set]


def _fold_task(source: DataSource, kind: ModelKind, fold: Fold, effort: int) -> Outcome:
    """One fold: the group's units refitted without its rows (at the search effort given), and
    the predictions of those rows."""
    from ident.fit.engine import engine  # here: the report reads the floor without loading the fitters

    reduced = _reduced(source, fold)
    # the fold's own held-out error would refit its folds again (the independent engine): unused here
    settings = FitSettings(kind=kind, options=FitOptions(search_effort=effort), held_out_error=False)
    chosen = engine(kind)
    held = source.table[fold.held_out(source.table)]
    outcome: Outcome = {}
    for tank, name in chosen.units(reduced):
        try:
            documents = chosen.fit_unit(reduced, tank, name, settings)
        except IdentError as exc:  # a unit the reduced data do not determine: its channels go unscored
            unit = [c for t, c in reduced.channels() if t == tank and chosen.unit_of(reduced, t, c) == name]
            outcome.update(dict.fromkeys(unit, f"{fold.describe()}: {exc}"))
            continue
        for document in documents:
            rows = held[held["channel"] == document.channel]
            if rows.empty:
                continue
            response = complex_response(rows)
            omega = rows["omega_rad_s"].to_numpy(float)
            if fold.amplitude_deg is None:  # the complex mean of every amplitude at each frequency
                points = np.unique(omega)
                measured = [response[omega == w].mean() for w in points]
            else:  # the held-out amplitude's own rows
                points, measured = omega, list(response)
            pairs = zip(document.freqresp(points), measured, strict=True)
            outcome[document.channel] = [(complex(p), complex(m)) for p, m in pairs]
    return outcome


@dataclass(frozen=True)
class Validation:
    """The held-out errors of each model kind and scheme, by ``tank/channel`` (None: not scored,
    with the reason in ``notes``), and the floor of the amplitude scheme."""

    data_file: str
    data_sha256: str
    errors: dict[str, dict[str, dict[str, float | None]]]
    notes: dict[str, dict[str, dict[str, str]]]
    amplitude_floor: dict[str, float] = field(default_factory=dict)

    def summary(self, kind: str, scheme: str) -> tuple[float | None, float | None]:
        """The median and the worst error of ``kind`` in ``scheme`` over the channels it scored."""
        values = [e for e in self.errors[kind][scheme].values() if e is not None]
        return (statistics.median(values), max(values)) if values else (None, None)

    def as_json(self) -> dict[str, object]:
        """The record ``ident validate --json`` prints: keyed by model kind, then scheme, then
        ``tank/channel``; ``notes``, the amplitude floor, each summary, and provenance beside."""
        record: dict[str, object] = dict(self.errors)
        record["summary"] = {
            kind: {
                scheme: dict(zip(("median", "worst"), self.summary(kind, scheme), strict=True)) for scheme in schemes
            }
            for kind, schemes in self.errors.items()
        }
        record["amplitude_floor"] = self.amplitude_floor
        record["notes"] = self.notes
        record["provenance"] = {
            "data_file": self.data_file,
            "data_sha256": self.data_sha256,
            "ident_version": __version__,
        }
        return record


def validate(
    source: DataSource,
    kinds: Sequence[ModelKind | str] = (ModelKind.SHARED,),
    schemes: Sequence[str] = SCHEMES,
    execute: Executor | None = None,
    on_done: Callable[[], None] | None = None,
    effort: int = 1,
) -> Validation:
    """Run every fold of ``schemes`` for each model kind of ``kinds`` (see the module docstring).

    ``execute`` runs the sets of folds (:func:`fold_sets`), which are independent (default:
    here, in series; a local pool or a Dask cluster, :mod:`ident._parallel`); ``on_done`` is
    called once per finished set; ``effort`` is every fold's search effort (``ident fit
    --search-effort``).
    """
    kinds = [ModelKind(k) for k in kinds]
    sets = fold_sets(source, kinds, schemes)
    done = (execute or local_executor(1))(
        _fold_set_task, [(source, k, f, effort) for k, f in sets], on_done or (lambda: None)
    )
    plan = [(kind, fold) for kind, fold_set in sets for fold in fold_set]
    outcomes = [outcome for set_outcomes in done for outcome in set_outcomes]
    points: dict[tuple[str, str, str], list[tuple[complex, complex]]] = {}
    notes: dict[str, dict[str, dict[str, str]]] = {k.value: {s: {} for s in schemes} for k in kinds}
    failed: set[tuple[str, str, str]] = set()
    for (kind, fold), outcome in zip(plan, outcomes, strict=True):
        for channel, result in outcome.items():
            key = (kind.value, fold.scheme, f"{fold.tank}/{channel}")
            if isinstance(result, str):
                failed.add(key)
                notes[kind.value][fold.scheme][key[2]] = result
            else:
                points.setdefault(key, []).extend(result)
    errors: dict[str, dict[str, dict[str, float | None]]] = {k.value: {s: {} for s in schemes} for k in kinds}
    for kind in kinds:
        for scheme in schemes:
            for tank, channel in source.channels():
                key = (kind.value, scheme, f"{tank}/{channel}")
                pairs = points.get(key)
                if key in failed or not pairs:
                    notes[kind.value][scheme].setdefault(
                        key[2], "no fold of this scheme: too few frequencies or amplitudes"
                    )
                    errors[kind.value][scheme][key[2]] = None
                else:
                    predicted, measured = zip(*pairs, strict=True)
                    errors[kind.value][scheme][key[2]] = held_out_error(predicted, measured)
    floor = amplitude_floor(source) if "amplitude" in schemes else {}
    return Validation(source.path, source.sha256, errors, notes, floor)


def amplitude_floor(source: DataSource) -> dict[str, float]:
    """Per channel, the error of predicting each amplitude's rows by the mean of the other
    amplitudes at the same frequency: what no amplitude-independent model can beat."""
    floor = {}
    for tank, channel in source.channels():
        rows = source.rows(tank, channel)
        response = complex_response(rows)
        omega = rows["omega_rad_s"].to_numpy(float)
        amplitude = rows["input_amplitude_deg"].to_numpy(float)
        if np.unique(amplitude).size < 2:
            continue
        others = [(omega == w) & (amplitude != a) for w, a in zip(omega, amplitude, strict=True)]
        scored = [k for k, mask in enumerate(others) if mask.any()]
        predicted = [response[others[k]].mean() for k in scored]
        floor[f"{tank}/{channel}"] = held_out_error(predicted, response[scored])
    return floor


def check_held_out_targets(documents: Sequence[ModelDocument], kind: str, data_sha256: str, data_file: str) -> None:
    """Raise :class:`DataError` for a document that was not fitted on the data ``data_sha256``
    names, or is not of ``kind``: its held-out errors would be another model's."""
    for document in documents:
        name = f"{document.tank}/{document.channel}"
        if document.provenance.data_sha256 != data_sha256:
            raise DataError(f"{name}: its model was fitted on {document.provenance.data_file}, not on "
                            f"{data_file}: its held-out errors would be another model's")  # fmt: skip
        if document.kind != kind:
            raise DataError(f"{name}: its model is of kind {document.kind}, not {kind}")


def with_held_out(documents: Sequence[ModelDocument], validation: Validation, kind: str) -> list[ModelDocument]:
    """``documents`` with ``metrics.held_out`` set to their channel's errors of ``kind`` in
    ``validation``, by scheme.

    Raises
    ------
    DataError
        for a document fitted on other data, or of another kind, than ``validation`` scored
        (:func:`check_held_out_targets`).
    """
    check_held_out_targets(documents, kind, validation.data_sha256, validation.data_file)
    scored = validation.errors[kind]
    updated = []
    for document in documents:
        name = f"{document.tank}/{document.channel}"
        held = {scheme: errors.get(name) for scheme, errors in scored.items()}
        metrics = document.metrics.model_copy(update={"held_out": round_floats(held)})
        updated.append(document.model_copy(update={"metrics": metrics}))
    return updated
