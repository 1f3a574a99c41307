"""Linear least squares in real unknowns, the inner solve of every fit.

Where a model is linear in some of its parameters (a numerator's coefficients, a channel's
residues on given poles), they are solved for exactly at each step. With complex data, the real
and imaginary parts are stacked: :math:`\\min_x \\lVert A x - b\\rVert` with
:math:`A = [\\mathrm{Re}\\,M;\\ \\mathrm{Im}\\,M]`, :math:`b = [\\mathrm{Re}\\,g;\\ \\mathrm{Im}\\,g]`. The
columns of A are scaled to unit norm first: powers of s over a decade of frequencies differ by
orders of magnitude, and an unscaled solve loses those digits.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["solve_complex", "solve_scaled"]


def solve_scaled(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """x minimising ‖a x − b‖₂, a of shape (M, P) real, each column scaled to unit norm first.

    Examples
    --------
    >>> a = np.array([[1.0, 1e6], [1.0, 2e6], [1.0, 3e6]])
    >>> solve_scaled(a, np.array([3.0, 5.0, 7.0])).round(9).tolist()
    [1.0, 2e-06]
    """
    if a.shape[1] == 0:
        return np.zeros(0)
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0] = 1.0
    x, *_ = np.linalg.lstsq(a / scale, b, rcond=None)
    return x / scale


def solve_complex(matrix: NDArray[np.complex128], target: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Real x minimising ‖matrix·x − target‖₂ for a complex matrix and target (stacked, then
    :func:`solve_scaled`)."""
    return solve_scaled(np.vstack([matrix.real, matrix.imag]), np.concatenate([target.real, target.imag]))
