"""Fitting transfer functions to harmonic data: :func:`fit` and :func:`fit_all`, the one way in.

``fit`` fits one channel, ``fit_all`` every channel of a data file; both return model documents
(:class:`ident.models.document.ModelDocument`) and write nothing. :class:`FitSettings` holds
every choice, :class:`ModelKind` the kind of model, and so the engine that fits it
(:mod:`ident.fit.engine`): shared slosh modes per tank and motion (:mod:`ident.fit.group`, the
default) or each channel alone (:mod:`ident.fit.channel`). What both engines share is written
once: the search (:mod:`~ident.fit.search`), the delay (:mod:`~ident.fit.delay`), the credible
poles (:mod:`~ident.fit.credible`), validation and the parameter budget
(:mod:`~ident.fit.validation`), the covariance and band (:mod:`~ident.fit.band`), the weights
(:mod:`~ident.fit.weighting`) and the linear solve (:mod:`~ident.fit.least_squares`).

The other public names load when first used (PEP 562): a light submodule, such as
:mod:`ident.fit.delay`, can be imported without the numerics of the engines.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING

from ident._lazy import lazy_getattr

if TYPE_CHECKING:
    from ident.fit.settings import FitSettings
    from ident.models.document import ModelDocument
    from ident.source import DataSource

#: Public name → the submodule that defines it.
_LAZY = {
    "FitOptions": "ident.fit.settings",
    "FitResult": "ident.fit.channel.optimize",
    "FitSettings": "ident.fit.settings",
    "FittedParameter": "ident.fit.channel.uncertainty",
    "ModelKind": "ident.fit.settings",
    "Structure": "ident.fit.channel.structure",
    "default_max_delay": "ident.fit.delay",
    "fit_rational": "ident.fit.channel.optimize",
    "levy": "ident.fit.channel.linear",
    "parse_delay": "ident.fit.delay",
    "sanathanan_koerner": "ident.fit.channel.linear",
}

__all__ = sorted([*_LAZY, "fit", "fit_all"])


def _source(data: str | os.PathLike[str] | DataSource) -> DataSource:
    from ident.source import DataSource, load_source

    return data if isinstance(data, DataSource) else load_source(data)


def fit(
    data: str | os.PathLike[str] | DataSource, tank: str, channel: str, settings: FitSettings | None = None
) -> ModelDocument:
    """Fit one channel of a harmonic data file, and return its model document.

    With the default settings the channel's whole group (its tank under its motion) is fitted
    with shared slosh modes, chosen by cross-validation, and this channel's model is returned;
    ``FitSettings(kind="independent")`` fits the channel alone, in the paper's structure unless
    orders are given. Nothing is written: ``save_model`` writes a document.

    Parameters
    ----------
    data
        A harmonic CSV (the format of ``cfd_data/README.md``), or a loaded
        :class:`ident.source.DataSource`.
    tank, channel
        As in the data, e.g. ``"lox"`` and ``"Fsz"``.
    settings
        :class:`FitSettings`; default: shared modes.

    Examples
    --------
    The paper's Fsz of the LOX tank, 1183 s² − 722.3 in Table 2, refitted to its Appendix-B data:

    >>> import pathlib, tempfile
    >>> from ident import FitSettings, fit
    >>> from ident.paper.appendix_b import appendix_b_csv_text
    >>> data = pathlib.Path(tempfile.mkdtemp()) / "appendix_b.csv"
    >>> _ = data.write_text(appendix_b_csv_text())
    >>> model = fit(data, "lox", "Fsz", FitSettings(kind="independent"))
    >>> model.num, model.den, model.delay_s
    ([1186.03, 0.0, -717.264], [1.0], 0.0)
    """
    from ident.fit.engine import fit_document

    return fit_document(_source(data), tank, channel, settings)


def fit_all(
    data: str | os.PathLike[str] | DataSource,
    settings: FitSettings | None = None,
    jobs: int = 1,
    on_done: Callable[[], None] | None = None,
) -> list[ModelDocument]:
    """Fit every channel of a harmonic data file, in file order; one model document each.

    The units of work (a group, or a channel alone) run on ``jobs`` worker processes; the
    documents do not depend on ``jobs``. ``on_done`` is called once per finished unit.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from ident import FitSettings, fit_all
    >>> from ident.paper.appendix_b import appendix_b_csv_text
    >>> data = pathlib.Path(tempfile.mkdtemp()) / "appendix_b.csv"
    >>> _ = data.write_text(appendix_b_csv_text())
    >>> [f"{m.tank}/{m.channel}" for m in fit_all(data, FitSettings(kind="independent"))][:3]
    ['lox/Fsx', 'lox/Fsz', 'lox/Msy']
    """
    from ident.fit.engine import fit_documents

    return fit_documents(_source(data), settings, jobs, on_done)


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


def __dir__() -> list[str]:
    return __all__
