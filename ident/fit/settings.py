"""What a user chooses about a fit, validated once: the model kind, and the settings of each engine.

:class:`ModelKind` names the kinds of model ``ident`` fits (each has its engine,
:mod:`ident.fit.engine`); it is written into every model file (``fit.kind``). :class:`FitOptions`
holds how one channel's rational model is searched (:func:`ident.fit.channel.optimize.fit_rational`);
:class:`FitSettings`, everything ``ident fit`` takes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Literal

import numpy as np

from ident.errors import ModelSpecError
from ident.fit.delay import FREE, NONE
from ident.models.tanks import TankFile
from ident.models.transfer_function import MAX_DELAY_S

__all__ = ["FitOptions", "FitSettings", "ModelKind", "Weighting"]

#: Row weights of the output error (:mod:`ident.fit.weighting`).
Weighting = Literal["unweighted", "relative", "inverse-variance", "user"]
WEIGHTINGS: tuple[str, ...] = ("unweighted", "relative", "inverse-variance", "user")


class ModelKind(StrEnum):
    """The kinds of model: ``shared``, each tank under each motion fitted jointly with shared
    poles (:mod:`ident.fit.group`); ``independent``, each channel alone
    (:mod:`ident.fit.channel`); ``emm``, each tank under each motion as an equivalent
    mechanical model, slosh masses on springs (:mod:`ident.fit.emm`)."""

    SHARED = "shared"
    INDEPENDENT = "independent"
    EMM = "emm"


Method = Literal["levy", "sk", "vf"]
#: The most search effort a fit takes: starts grow like K² for two modes.
MAX_SEARCH_EFFORT = 4
METHODS: tuple[str, ...] = ("levy", "sk", "vf")


@dataclass(frozen=True)
class FitOptions:
    """How to fit; every field is recorded in the model's JSON."""

    method: Method = "vf"
    refine: bool = True
    allow_unstable: bool = False
    random_starts: int = 8
    local_searches: int = 4
    seed: int = 0
    max_delay_s: float | None = None
    uncertainty: bool = True  # report standard errors and the confidence band; the fit is the same either way
    polish: bool = True  # lmfit's trust-region polish of the converged search (step 3); it can move the fit
    stop_stalled: bool = False  # stop a converging search that no longer improves (see _local_search)
    #: K multiplies every engine's starting grid and its short local searches: a check that the
    #: search is converged (the fit should not change at K = 2), not a setting to tune
    search_effort: int = 1

    def __post_init__(self) -> None:
        if not (isinstance(self.search_effort, int) and 1 <= self.search_effort <= MAX_SEARCH_EFFORT):
            raise ModelSpecError(
                f"search_effort must be a whole number from 1 to {MAX_SEARCH_EFFORT}, got {self.search_effort!r}"
            )
        if self.method not in METHODS:
            raise ModelSpecError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.max_delay_s is not None and not (np.isfinite(self.max_delay_s) and 0 < self.max_delay_s <= MAX_DELAY_S):
            raise ModelSpecError(
                f"max_delay_s must be a number of seconds > 0 and ≤ {MAX_DELAY_S:g}, got {self.max_delay_s!r}"
            )

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class FitSettings:
    """Everything ``ident fit`` lets a user choose, with the library's defaults; validated here,
    once, for the library and the command line alike.

    ``kind`` is the model kind (:class:`ModelKind`). None (the default) is shared poles unless
    an order, a fixed delay or a bootstrap describes one channel's own fit: then independent.
    In independent fits ``num_order``/``den_order``/``delay`` of None take the ``table2``
    preset; an order of ``"auto"`` is chosen by cross-validation (:mod:`ident.fit.channel.selection`).

    Examples
    --------
    >>> FitSettings().kind, FitSettings(num_order=2, den_order=2).kind
    (<ModelKind.SHARED: 'shared'>, <ModelKind.INDEPENDENT: 'independent'>)
    >>> FitSettings(kind="shared", bootstrap=10)
    Traceback (most recent call last):
    ...
    ident.errors.ModelSpecError: bootstrap needs kind independent
    """

    num_order: int | Literal["auto"] | None = None
    den_order: int | Literal["auto"] | None = None
    delay: str | float | None = None
    weighting: Weighting = "unweighted"
    user_weights: dict[float, float] | None = None
    options: FitOptions = field(default_factory=FitOptions)
    bootstrap: int = 0
    kind: ModelKind | str | None = None
    allow_out_of_band: bool = False
    slosh_modes: int = 1
    tanks: TankFile | None = None
    #: each document's fixed-structure held-out error (``cv_rel_err``), for which the independent
    #: engine refits every fold of its channel; ``ident validate``'s folds, which score their own
    #: predictions and discard the documents, leave it out (the models are the same)
    held_out_error: bool = True

    def __post_init__(self) -> None:
        if self.kind is None:  # orders or a fixed delay describe one channel's own structure
            own = self.num_order is not None or self.den_order is not None or self.delay not in (None, FREE, NONE)
            object.__setattr__(self, "kind", ModelKind.INDEPENDENT if own or self.bootstrap else ModelKind.SHARED)
        try:
            object.__setattr__(self, "kind", ModelKind(self.kind))
        except ValueError:
            kinds = ", ".join(k.value for k in ModelKind)
            raise ModelSpecError(f"{{k}} must be one of {kinds}, got {self.kind!r}", k="kind") from None
        if self.slosh_modes != 1 and self.kind is not ModelKind.EMM:
            raise ModelSpecError("{m} sets the mechanical model's modes: it needs {k} emm", m="slosh_modes", k="kind")
        if self.tanks is not None and self.kind is not ModelKind.EMM:
            raise ModelSpecError("{t} checks a mechanical model: it needs {k} emm", t="tanks", k="kind")
        if not 1 <= self.slosh_modes <= 2:
            raise ModelSpecError(f"{{m}} must be 1 or 2, got {self.slosh_modes!r}", m="slosh_modes")
        if self.kind is ModelKind.EMM:
            if self.delay not in (None, NONE):
                raise ModelSpecError(
                    "a mechanical model has no delay: {d} does not go with {k} emm", d="delay", k="kind"
                )
            if self.allow_out_of_band:
                raise ModelSpecError("{a} does not go with {k} emm", a="allow_out_of_band", k="kind")
        if self.kind in (ModelKind.SHARED, ModelKind.EMM):
            if self.num_order is not None or self.den_order is not None:
                raise ModelSpecError(
                    f"{{n}} and {{d}} set one channel's own structure, which {{k}} {self.kind} does not take: "
                    "shared-mode fits choose their modes and each channel's part by cross-validation, and a "
                    "mechanical model's structure is its physics",
                    n="num_order",
                    d="den_order",
                    k="kind",
                )
            if self.delay not in (None, FREE, NONE):
                raise ModelSpecError(
                    "a fixed {d} needs {k} independent; shared fits take 'auto' or 'none'", d="delay", k="kind"
                )
            if self.bootstrap:
                raise ModelSpecError("{b} needs {k} independent", b="bootstrap", k="kind")
            default = FitOptions()
            alone = [name for name in ("method", "refine", "allow_unstable")
                     if getattr(self.options, name) != getattr(default, name)]  # fmt: skip
            if alone:
                raise ModelSpecError(
                    ", ".join("{" + name + "}" for name in alone) + " set how one channel is fitted alone: add {k} "
                    "independent",
                    **{name: name for name in alone},
                    k="kind",
                )
        if self.weighting not in WEIGHTINGS:
            raise ModelSpecError(f"{{w}} must be one of {', '.join(WEIGHTINGS)}, got {self.weighting!r}", w="weighting")
        if (self.user_weights is not None) != (self.weighting == "user"):
            raise ModelSpecError("{u} go with {w} user, and only with it", u="user_weights", w="weighting")
