"""One Levenberg–Marquardt run of MINPACK's ``lmder``, for the searches of the fitters.

Both the single-channel search (:mod:`ident.fit.optimize`) and the shared-mode search
(:mod:`ident.fit.group`) run thousands of small problems (15–40 residuals, 3–12 parameters).
``scipy.optimize.least_squares(method="lm")`` calls the same ``lmder`` but wraps the residual
and the Jacobian in its differentiable-function layer, which cost about a quarter of the time of
the automatic structure here; ``scipy.optimize.leastsq`` calls the functions directly. Same
algorithm, same defaults (``factor=100``, the Jacobian's column norms as scaling, which is
``x_scale="jac"``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from numpy.typing import NDArray
from scipy.optimize import leastsq

#: MINPACK's ``info`` when the evaluation budget ran out.
BUDGET_EXHAUSTED = 5
#: The tolerances of ``least_squares``, where a caller gives none.
DEFAULT_TOLERANCE = 1e-8


class SearchResult(NamedTuple):
    """Where one run stopped: parameters, cost ½‖r‖², evaluations, whether the budget ran out."""

    x: NDArray
    cost: float
    nfev: int
    exhausted: bool


def levenberg_marquardt(
    residual: Callable[[NDArray], NDArray],
    jacobian: Callable[[NDArray], NDArray],
    x0: NDArray,
    max_nfev: int,
    ftol: float = DEFAULT_TOLERANCE,
    xtol: float = DEFAULT_TOLERANCE,
    gtol: float = DEFAULT_TOLERANCE,
) -> SearchResult:
    """Minimise :math:`\\tfrac12\\lVert r(x)\\rVert^2` from ``x0`` with at most ``max_nfev``
    residual evaluations.

    ``jacobian(x)`` is :math:`\\partial r/\\partial x`, shape (len r, len x). The run stops when
    the relative reduction of the cost (``ftol``), the relative step (``xtol``) or the cosine
    between r and the Jacobian's columns (``gtol``) is small enough, or the budget runs out.
    """
    x, _, info, _, status = leastsq(
        residual, x0, Dfun=jacobian, full_output=True, ftol=ftol, xtol=xtol, gtol=gtol, maxfev=max_nfev
    )
    final = info["fvec"]
    return SearchResult(x, 0.5 * float(final @ final), int(info["nfev"]), status == BUDGET_EXHAUSTED)
