"""Linear starting fits: Levy's method and Sanathanan–Koerner iteration.

Both fit :math:`\\hat G(s) = N(s)/D(s)` with real coefficients, D monic of order *n* and N of
order *m*, to complex samples :math:`G_i = G(j\\omega_i)`.

Levy (1959) replaces the output error :math:`N/D - G` by the equation error
:math:`N(j\\omega_i) - G_i D(j\\omega_i)`, which is linear in the coefficients:

.. math:: \\min_{N, D} \\sum_i w_i^2\\, |N(j\\omega_i) - G_i D(j\\omega_i)|^2 .

Sanathanan & Koerner (1963) iterate it with :math:`w_i = 1/|D_{k-1}(j\\omega_i)|`, the previous
denominator, so that at convergence the weighted equation error equals the output error.

References
----------
E. C. Levy, "Complex-curve fitting", IRE Trans. Automatic Control AC-4 (1959) 37–43,
doi:10.1109/TAC.1959.6429401.
C. K. Sanathanan, J. Koerner, "Transfer function synthesis as a ratio of two complex
polynomials", IEEE Trans. Automatic Control 8 (1963) 56–58, doi:10.1109/TAC.1963.1105517.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.fit.least_squares import solve_complex


def levy(
    omega: ArrayLike,
    response: ArrayLike,
    num_order: int,
    den_order: int,
    weights: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Levy's linearised fit; returns ``(num, den)`` in descending powers, ``den`` monic.

    Parameters
    ----------
    omega
        Frequencies, shape (N,), in rad/s (or any consistent scaled unit).
    response
        Complex samples :math:`G_i`, shape (N,).
    weights
        Optional real weights :math:`w_i`, shape (N,).
    """
    s = 1j * np.asarray(omega, dtype=float)
    g = np.asarray(response, dtype=complex)
    w = np.ones(s.size) if weights is None else np.asarray(weights, dtype=float)
    num_columns = np.vander(s, num_order + 1)
    den_columns = np.vander(s, den_order + 1)
    # unknowns: N's m+1 coefficients, then D's n coefficients below the monic leading one
    matrix = np.hstack([num_columns, -g[:, None] * den_columns[:, 1:]]) * w[:, None]
    target = g * den_columns[:, 0] * w
    x = solve_complex(matrix, target)
    return x[: num_order + 1], np.concatenate([[1.0], x[num_order + 1 :]])


def sanathanan_koerner(
    omega: ArrayLike,
    response: ArrayLike,
    num_order: int,
    den_order: int,
    iterations: int = 30,
    tolerance: float = 1e-10,
    weights: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Sanathanan–Koerner iteration started from Levy's fit.

    ``weights`` (shape (N,)) multiply the SK weights :math:`1/|D_{k-1}|`. Returns
    ``(num, den, iterations_used)``. Stops when the denominator changes by less than
    ``tolerance`` (relative, 2-norm) between iterations.
    """
    s = 1j * np.asarray(omega, dtype=float)
    user = np.ones(s.size) if weights is None else np.asarray(weights, dtype=float)
    num, den = levy(omega, response, num_order, den_order, user)
    for iteration in range(1, iterations + 1):
        magnitude = np.abs(np.polyval(den, s))
        sk_weights = user / np.maximum(magnitude, 1e-12 * magnitude.max(initial=1.0))
        new_num, new_den = levy(omega, response, num_order, den_order, sk_weights)
        change = np.linalg.norm(new_den - den) / np.linalg.norm(new_den)
        num, den = new_num, new_den
        if change < tolerance:
            return num, den, iteration
    return num, den, iterations
