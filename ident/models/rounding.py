"""The precision at which ``ident`` writes numbers: what makes its files the same on every CPU.

A fit's last digits depend on the CPU. Two BLAS builds (OpenBLAS's kernels for two CPU
generations, say) add and multiply in different orders, so a converged search lands some
:math:`10^{-11}` (relative) apart on one CPU and on the other: that is the spread measured over
every number of the shipped models, with the searches converged (:mod:`ident.fit.search`).
Written in full, every file would differ in its last digits from one machine to the next.

So every float that ``ident`` writes into a model is rounded to :data:`SIGNIFICANT_DIGITS`
significant digits, far beyond what the data hold (the CFD amplitudes and phases of Appendix B
carry 2–3 digits, the phases a step of 11.25°) and far above the spread: only a number within
10⁻¹¹ of a rounding boundary can still flip, about one number in 10⁵.

The model itself is rounded before it is scored (:meth:`ident.models.transfer_function.
TransferFunction.rounded`), so the metrics in a file are those of the coefficients in it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["SIGNIFICANT_DIGITS", "round_float", "round_floats"]

#: Significant digits of every float written into a model document.
SIGNIFICANT_DIGITS = 6


def round_float(value: float) -> float:
    """``value`` to :data:`SIGNIFICANT_DIGITS` significant digits (−0 as 0).

    Examples
    --------
    >>> round_float(1183.04871), round_float(-0.0), round_float(2.5e-7)
    (1183.05, 0.0, 2.5e-07)
    """
    return float(f"{value:.{SIGNIFICANT_DIGITS - 1}e}") + 0.0


def round_floats(value: Any) -> Any:
    """Every finite float in a JSON-like value (dicts, lists, numbers, strings) rounded by
    :func:`round_float`.

    Examples
    --------
    >>> round_floats({"num": [1186.0322737201, 0.0, -717.26409001], "n_rows": 18})
    {'num': [1186.03, 0.0, -717.264], 'n_rows': 18}
    """
    if isinstance(value, dict):
        return {key: round_floats(item) for key, item in value.items()}
    if isinstance(value, list):
        return [round_floats(item) for item in value]
    if isinstance(value, float) and np.isfinite(value):
        return round_float(value)
    return value
