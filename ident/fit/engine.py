"""The engines behind ``ident fit``, one per model kind, and the one way into them.

An engine fits *units* of a data source, each into model documents: the shared-mode engine a
tank under one motion (:mod:`ident.fit.group.documents`), the per-channel engine one channel
(:mod:`ident.fit.channel.documents`), the mechanical-model engine a tank under one motion
(:mod:`ident.fit.emm.documents`). :func:`fit_document` fits the unit that holds one channel
and returns that channel's document; :func:`fit_documents` fits every unit of a source, on worker
processes. A new kind of model brings an :class:`Engine` and a :class:`~ident.fit.settings.ModelKind`;
nothing here branches on the kind.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ident._parallel import map_in_processes
from ident.fit.settings import FitSettings, ModelKind
from ident.models.document import ModelDocument
from ident.source import DataSource

__all__ = ["Engine", "engine", "fit_document", "fit_documents"]


@dataclass(frozen=True)
class Engine:
    """What a model kind's engine does: name its units of work, and fit one into documents.

    ``units(source)`` lists the units, as (tank, name) pairs; ``unit_of(source, tank, channel)``
    is the name of the unit that fits a channel; ``fit_unit(source, tank, name, settings)``
    returns the unit's documents, one per channel.
    """

    units: Callable[[DataSource], list[tuple[str, str]]]
    unit_of: Callable[[DataSource, str, str], str]
    fit_unit: Callable[[DataSource, str, str, FitSettings], list[ModelDocument]]


def _shared() -> Engine:
    from ident.fit.group.documents import fit_group_documents

    return Engine(
        units=lambda source: source.groups(),
        unit_of=lambda source, tank, channel: str(source.rows(tank, channel)["motion"].iloc[0]),
        fit_unit=lambda source, tank, motion, settings: fit_group_documents(source, tank, motion, settings),
    )


def _independent() -> Engine:
    from ident.fit.channel.documents import fit_channel_document

    return Engine(
        units=lambda source: source.channels(),
        unit_of=lambda source, tank, channel: channel,
        fit_unit=lambda source, tank, channel, settings: [fit_channel_document(source, tank, channel, settings)],
    )


def _emm() -> Engine:
    from ident.fit.emm.documents import fit_emm_documents

    return Engine(
        units=lambda source: source.groups(),
        unit_of=lambda source, tank, channel: str(source.rows(tank, channel)["motion"].iloc[0]),
        fit_unit=lambda source, tank, motion, settings: fit_emm_documents(source, tank, motion, settings),
    )


#: Each model kind's engine, built when first asked for (an engine imports its numerics).
ENGINES: dict[ModelKind, Callable[[], Engine]] = {
    ModelKind.SHARED: _shared,
    ModelKind.INDEPENDENT: _independent,
    ModelKind.EMM: _emm,
}


def engine(kind: ModelKind) -> Engine:
    """The engine of ``kind``."""
    return ENGINES[ModelKind(kind)]()


def fit_document(source: DataSource, tank: str, channel: str, settings: FitSettings | None = None) -> ModelDocument:
    """The model document of one channel of ``source``, fitted by the engine of ``settings.kind``
    (default: shared poles, so the channel's whole group is fitted and this channel's model has
    the group's modes)."""
    settings = settings or FitSettings()
    chosen = engine(settings.kind)
    documents = chosen.fit_unit(source, tank, chosen.unit_of(source, tank, channel), settings)
    return next(d for d in documents if d.channel == channel)


def _fit_task(task: tuple[DataSource, str, str, FitSettings]) -> list[ModelDocument]:
    source, tank, name, settings = task
    return engine(settings.kind).fit_unit(source, tank, name, settings)


def fit_documents(
    source: DataSource, settings: FitSettings | None = None, jobs: int = 1, on_done: Callable[[], None] | None = None
) -> list[ModelDocument]:
    """Every channel of ``source`` fitted, in file order; nothing is written.

    The units (:class:`Engine`) are independent and each fit is deterministic, so they run on
    ``jobs`` worker processes and the documents do not depend on ``jobs``. ``on_done`` is called
    once per finished unit (a progress bar).
    """
    settings = settings or FitSettings()
    tasks = [(source, tank, name, settings) for tank, name in engine(settings.kind).units(source)]
    results = map_in_processes(_fit_task, tasks, jobs, on_done)
    by_channel = {(d.tank, d.channel): d for documents in results for d in documents}
    return [by_channel[key] for key in source.channels()]
