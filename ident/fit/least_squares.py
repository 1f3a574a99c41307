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
from scipy.linalg import lapack

__all__ = ["ScaledSolver", "solve_complex", "solve_scaled"]

_EPS = float(np.finfo(float).eps)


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


def _column_scales(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each column's norm of a matrix (M, P), or of each matrix of a stack (K, M, P); 1 for a zero
    column. np.linalg.norm's arithmetic, without its overhead."""
    scales = np.sqrt(np.add.reduce(a * a, axis=-2))
    if not np.logical_and.reduce(scales, axis=None):
        scales[scales == 0] = 1.0
    return scales


def _full_rank(diagonal: NDArray[np.float64], rows: int) -> NDArray[np.bool_]:
    """Whether R's ``diagonal`` (P,), or each row of diagonals (K, P), is above lstsq's relative
    cutoff ε·rows of its largest. The ufuncs' reductions, not ndarray.min and .max: the same
    numbers, without their wrappers."""
    magnitude = np.abs(diagonal)
    return np.minimum.reduce(magnitude, axis=-1) > _EPS * rows * np.maximum.reduce(magnitude, axis=-1)


class ScaledSolver:
    """:func:`solve_scaled` for one matrix a and many right-hand sides: the columns scaled to
    unit norm, then one QR, :math:`a D^{-1} = QR`, so that :math:`x = D^{-1}R^{-1}Q^Tb` and the
    residual's projection :math:`P^\\perp = I - QQ^T` cost two small products each.

    A search evaluates thousands of 15–40-row problems, where a call costs more in Python than
    in arithmetic; so LAPACK's QR (``dgeqrf``, ``dorgqr``) and triangular solve (``dtrtrs``) are
    called directly, which costs a third of :func:`numpy.linalg.qr` with a triangular solve, and
    the variable projection's Jacobian reuses the same Q. Where a's scaled columns are dependent
    to round-off (:math:`|R_{ii}|` below the relative cutoff ε·max(M, P) of lstsq's singular
    values), x is lstsq's minimum-norm solution instead, as :func:`solve_scaled` gives it.

    Examples
    --------
    >>> solver = ScaledSolver(np.array([[1.0, 1e6], [1.0, 2e6], [1.0, 3e6]]))
    >>> solver.solve(np.array([3.0, 5.0, 7.0])).round(9).tolist()
    [1.0, 2e-06]
    """

    def __init__(self, a: NDArray[np.float64]) -> None:
        scale = _column_scales(a)
        self._factor(a, scale, a / scale)

    @classmethod
    def stacked(cls, a: NDArray[np.float64]) -> list[ScaledSolver]:
        """``ScaledSolver(a[k])`` for each matrix of a stack a (K, M, P), the same to the last bit:
        the column norms and the scaling of every matrix are found at once, the QR of each on its own."""
        scales = _column_scales(a)
        scaled = a / scales[:, None, :]
        solvers = [cls.__new__(cls) for _ in range(len(a))]
        for solver, matrix, scale, matrix_scaled in zip(solvers, a, scales, scaled, strict=True):
            solver._factor(matrix, scale, matrix_scaled, rank_checked=False)
        count, rows, columns = a.shape
        if count and 0 < columns <= rows:  # the rank test of _factor, of every matrix at once
            full_rank = _full_rank(np.array([solver.r.diagonal() for solver in solvers]), rows)
            for solver, full in zip(solvers, full_rank.tolist(), strict=True):
                solver.full_rank = full
        return solvers

    def _factor(
        self,
        a: NDArray[np.float64],
        scale: NDArray[np.float64],
        scaled: NDArray[np.float64],
        rank_checked: bool = True,
    ) -> None:
        """Factor a, whose column norms (1 for a zero column) are ``scale``, from ``scaled`` = a/scale;
        ``rank_checked`` False leaves the test of R's diagonal to the caller (:meth:`stacked`)."""
        self.a = a
        rows, columns = a.shape
        self.scale = scale
        self.full_rank = columns <= rows
        if columns == 0 or not self.full_rank:
            self.q, self.r = np.zeros((rows, 0)), np.zeros((0, 0))
            return
        factors, tau, _, _ = lapack.dgeqrf(scaled)
        self.r = factors[:columns]  # R above the diagonal; dtrtrs reads no further
        self.q = lapack.dorgqr(factors, tau)[0]
        if rank_checked:
            self.full_rank = bool(_full_rank(self.r.diagonal(), rows))

    def solve(self, b: NDArray[np.float64]) -> NDArray[np.float64]:
        """x minimising ‖a x − b‖₂ (b of shape (M,) or (M, K))."""
        if not self.full_rank:
            return solve_scaled(self.a, b)
        if self.a.shape[1] == 0:
            return np.zeros((0, *b.shape[1:]))
        rotated = self.q.T @ b
        if b.ndim == 1:
            return lapack.dtrtrs(self.r, rotated)[0] / self.scale
        # a column at a time: OpenBLAS runs a triangular solve of several columns on threads, which
        # then spin, and on matrices this small that costs more CPU than the solve
        return np.stack([lapack.dtrtrs(self.r, column)[0] for column in rotated.T], axis=1) / self.scale[:, None]

    def project_out(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        """:math:`(I - QQ^T) d`: what of d (shape (M,) or (M, K)) a's columns do not span."""
        if not self.full_rank:
            q = np.linalg.qr(self.a)[0]  # the span of a, whatever its rank to round-off
            return d - q @ (q.T @ d)
        return d - self.q @ (self.q.T @ d)
