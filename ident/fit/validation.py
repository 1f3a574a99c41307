"""Validation: which frequencies a fold leaves out, the held-out error, and the parameter budget.

**Folds.** Leave-one-frequency-out CV leaves out each interior frequency in turn: every one but
the lowest and the highest, since leaving out an end tests extrapolation, and moves the band in
which the credible poles may lie. CFD campaigns have five to ten frequencies, and then every
interior one is a fold. Dense data (a measured or simulated response at hundreds or thousands of
frequencies) would need as many refits, each from scratch; there the folds are :data:`MAX_FOLDS`
interior frequencies evenly spaced by rank, which keeps each fold a frequency deleted and
refitted (what ``ident validate`` and a fixed structure's ``cv_rel_err`` do). A group's
structure choice on dense data folds them otherwise (:func:`ident.fit.group.selection.choice_folds`).

**The held-out error** of a channel is

.. math:: e = \\lVert \\hat G_{-f}(\\omega_f) - \\bar G(\\omega_f)\\rVert \\,/\\, \\lVert \\bar G(\\omega_f)\\rVert

over its held-out frequencies f, :math:`\\bar G` the complex mean of the CFD rows at ω_f and
:math:`\\hat G_{-f}` the model fitted without them.

**The parameter budget.** The complex means at N frequencies are 2N real numbers, so a structure
with more than 2N real parameters is not determined by them; a fold, with one frequency left out,
determines 2(N − 1). Within a shared-mode group each channel's own parameters must also leave one
of its real numbers to the residual (``spare=1``): a part that interpolated its channel would
weigh the shared poles with nothing.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["held_out_error", "held_out_error_stderr", "held_out_frequencies", "parameter_budget"]

#: The most frequencies left out, one per fold.
MAX_FOLDS = 12


def held_out_frequencies(omega: ArrayLike) -> NDArray[np.float64]:
    """The interior frequencies of ``omega`` that the folds leave out, ascending.

    Examples
    --------
    >>> held_out_frequencies([1.05, 1.26, 1.57, 2.09, 1.05, 2.51, 3.14]).tolist()
    [1.26, 1.57, 2.09, 2.51]
    """
    interior = np.unique(np.asarray(omega, dtype=float))[1:-1]
    if interior.size <= MAX_FOLDS:
        return interior
    return interior[np.round(np.linspace(0, interior.size - 1, MAX_FOLDS)).astype(int)]


def held_out_error(predicted: ArrayLike, measured: ArrayLike) -> float:
    """:math:`\\lVert\\hat G - \\bar G\\rVert / \\lVert\\bar G\\rVert` over the held-out frequencies
    (the module docstring); 0 measured counts as a norm of 1.

    Examples
    --------
    >>> round(held_out_error([1.1 + 0j, 2j], [1.0 + 0j, 2j]), 4)
    0.0447
    """
    predicted, measured = np.asarray(predicted, dtype=complex), np.asarray(measured, dtype=complex)
    return float(np.linalg.norm(predicted - measured) / (np.linalg.norm(measured) or 1.0))


def held_out_error_stderr(predicted: ArrayLike, measured: ArrayLike) -> float:
    """The standard error of :func:`held_out_error` from the scatter of its folds.

    With :math:`d_f = |\\hat G_{-f} - \\bar G_f|^2` over F folds and :math:`e^2 = \\sum_f d_f / \\sum_f
    |\\bar G_f|^2`, the sum of F draws has standard error :math:`\\sqrt F\\,\\mathrm{sd}(d)`, so

    .. math:: \\mathrm{se}(e) = \\frac{\\sqrt F\\,\\mathrm{sd}(d)}{2\\,e\\sum_f |\\bar G_f|^2}.

    With the 3–4 folds of a CFD campaign it is a rough figure: what the one-standard-error rule
    needs, a scale for how far apart two held-out errors must be for the folds to tell them apart.

    Examples
    --------
    >>> round(held_out_error_stderr([1.1 + 0j, 2j, 3.0], [1.0 + 0j, 2j, 3.3]), 4)
    0.0339
    """
    predicted, measured = np.asarray(predicted, dtype=complex), np.asarray(measured, dtype=complex)
    d = np.abs(predicted - measured) ** 2
    total = float(np.sum(np.abs(measured) ** 2)) or 1.0
    error = np.sqrt(np.sum(d) / total)
    if d.size < 2 or error == 0.0:
        return 0.0
    return float(np.sqrt(d.size) * np.std(d, ddof=1) / (2 * error * total))


def parameter_budget(n_frequencies: int, left_out: int = 0, spare: int = 0) -> int:
    """The most real parameters that the complex means at ``n_frequencies`` determine, with
    ``left_out`` of them held out and ``spare`` real numbers left to the residual.

    Examples
    --------
    >>> parameter_budget(6), parameter_budget(6, left_out=1), parameter_budget(6, left_out=1, spare=1)
    (12, 10, 9)
    """
    return 2 * (n_frequencies - left_out) - spare
