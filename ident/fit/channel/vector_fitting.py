"""Relaxed vector fitting with a polynomial part of any order.

Vector fitting (Gustavsen & Semlyen 1999) relocates a set of poles :math:`a_k` by solving, at
each iteration, the linear least-squares problem

.. math:: \\sum_{k=1}^{n} \\frac{c_k}{s - a_k} + \\sum_{p=0}^{q} e_p s^p
          \\;\\approx\\; \\sigma(s) f(s), \\qquad
          \\sigma(s) = \\tilde d + \\sum_{k=1}^{n} \\frac{\\tilde c_k}{s - a_k},

and taking the zeros of :math:`\\sigma` as the new poles. The relaxed form (Gustavsen 2006)
leaves :math:`\\tilde d` free and adds the non-triviality condition
:math:`\\operatorname{Re}\\sum_i \\sigma(s_i) = N`, which speeds up pole relocation. The zeros of
:math:`\\sigma` are the eigenvalues of :math:`A - b\\,\\tilde c^T/\\tilde d` for a real
realisation :math:`\\sigma(s) = \\tilde d + \\tilde c^T (sI - A)^{-1} b`, and unstable ones are
reflected into the left half-plane after each iteration.

The classic method carries a polynomial part :math:`d + es` (q ≤ 1). Here *q* is any order ≥ 0,
so improper models such as Fsz = 1183 s² − 722.3 (n = 0, q = 2) are covered too. The caller
fits the numerator of the order it wants on the poles found, in the same partial-fraction basis
where it can (see :mod:`ident.fit.channel.optimize`).

Real-valued basis. A real pole contributes :math:`1/(s-a)`; a complex pair
:math:`a = \\alpha + j\\beta` contributes :math:`1/(s-a) + 1/(s-\\bar a)` and
:math:`j/(s-a) - j/(s-\\bar a)`, realised by :math:`A = [[\\alpha, \\beta], [-\\beta, \\alpha]]`,
:math:`b = [2, 0]^T`.

References
----------
B. Gustavsen, A. Semlyen, "Rational approximation of frequency domain responses by vector
fitting", IEEE Trans. Power Delivery 14 (1999) 1052–1061, doi:10.1109/61.772353.
B. Gustavsen, "Improving the pole relocating properties of vector fitting", IEEE Trans. Power
Delivery 21 (2006) 1587–1592, doi:10.1109/TPWRD.2005.860281.
D. Deschrijver, M. Mrozowski, T. Dhaene, D. De Zutter, "Macromodeling of multiport systems using
a fast implementation of the vector fitting method", IEEE Microw. Wireless Compon. Lett. 18 (2008)
383–385, doi:10.1109/LMWC.2008.922585.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.fit.channel.stable import reflect_unstable
from ident.fit.least_squares import solve_complex


def starting_poles(omega: ArrayLike, n_poles: int) -> NDArray[np.complex128]:
    """Gustavsen's start: lightly damped complex pairs log-spaced over the band (α = β/100).

    With an odd order one real pole is added at the geometric middle of the band.
    """
    w = np.asarray(omega, dtype=float)
    w = w[w > 0]
    low, high = w.min(), w.max()
    pairs = np.geomspace(low, high, n_poles // 2) if n_poles >= 2 else np.zeros(0)
    poles = [p for beta in pairs for p in (-beta / 100 + 1j * beta, -beta / 100 - 1j * beta)]
    if n_poles % 2:
        poles.append(-np.sqrt(low * high) + 0j)
    return np.array(poles, dtype=complex)


def _split(poles: NDArray[np.complex128]) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    tolerance = 1e-12 * np.maximum(np.abs(poles), 1.0)
    real = poles[np.abs(poles.imag) <= tolerance].real
    upper = poles[poles.imag > tolerance]
    return real, upper


def _basis(s: NDArray[np.complex128], poles: NDArray[np.complex128]) -> tuple[NDArray, NDArray, NDArray]:
    """Partial-fraction columns (N, n), and the realisation (A, b) that produces them."""
    real, upper = _split(poles)
    columns, blocks, inputs = [], [], []
    for a in real:
        columns.append(1.0 / (s - a))
        blocks.append(np.array([[a]]))
        inputs.append([1.0])
    for a in upper:
        first, second = 1.0 / (s - a), 1.0 / (s - np.conj(a))
        columns += [first + second, 1j * first - 1j * second]
        blocks.append(np.array([[a.real, a.imag], [-a.imag, a.real]]))
        inputs.append([2.0, 0.0])
    size = sum(b.shape[0] for b in blocks)
    state = np.zeros((size, size))  # by hand: at these sizes scipy's block_diag is mostly call overhead
    k = 0
    for block in blocks:
        state[k : k + block.shape[0], k : k + block.shape[0]] = block
        k += block.shape[0]
    return np.array(columns).T.reshape(s.size, size), state, np.concatenate(inputs) if inputs else np.zeros(0)


def vector_fitting(
    omega: ArrayLike,
    response: ArrayLike,
    n_poles: int,
    polynomial_order: int,
    weights: ArrayLike | None = None,
    iterations: int = 20,
    initial_poles: ArrayLike | None = None,
    stable: bool = True,
    tolerance: float = 1e-6,
) -> tuple[NDArray[np.complex128], int]:
    """Relocate ``n_poles`` poles by relaxed vector fitting; returns ``(poles, iterations_used)``.

    Parameters
    ----------
    omega
        Frequencies, shape (N,), rad/s (or a consistent scaled unit); use scaled units
        (ω/ω₀ near 1) for high orders.
    response
        Complex samples, shape (N,).
    polynomial_order
        Order *q* of the polynomial part :math:`\\sum_{p\\le q} e_p s^p`; -1 for none.
    weights
        Real weights per sample, shape (N,).
    stable
        Reflect unstable poles into the left half-plane after each iteration.
    tolerance
        Relative change of the poles at which the iterations stop. On the paper's sparse,
        noisy channels the change shrinks by a factor of only 2–25 per iteration, so a tighter
        tolerance costs iterations that the refinement makes up anyway; noise-free data of the
        fitted order reach round-off in two iterations.
    """
    s = 1j * np.asarray(omega, dtype=float)
    f = np.asarray(response, dtype=complex)
    w = np.ones(s.size) if weights is None else np.asarray(weights, dtype=float)
    poles = starting_poles(omega, n_poles) if initial_poles is None else np.asarray(initial_poles, dtype=complex)
    if n_poles == 0:
        return np.zeros(0, dtype=complex), 0
    polynomial = s[:, None] ** np.arange(polynomial_order + 1)[None, :]
    # the relaxation row weighs as one sample of mean size (vectfit3's norm(f)/N)
    scale = np.linalg.norm(w * f) / s.size
    used = 0
    for iteration in range(1, iterations + 1):
        used = iteration
        phi, state, inputs = _basis(s, poles)
        # unknowns: c (n) and e (q+1) of the fit, then c~ (n) and d~ (1) of σ; rows weighted
        matrix = np.hstack([phi, polynomial, -f[:, None] * phi, -f[:, None]]) * w[:, None]
        n_fit = phi.shape[1] + polynomial.shape[1]
        # the fit's unknowns enter only the data rows, whose right side is 0: eliminating them
        # by QR leaves R22 y ≈ 0 for y = (c~, d~) (Deschrijver et al. 2008)
        r = np.linalg.qr(np.vstack([matrix.real, matrix.imag]), mode="r")
        constraint = scale * np.concatenate([phi.real.sum(axis=0), [s.size]])
        reduced = np.vstack([r[n_fit:, n_fit:], constraint[None, :]])
        target = np.zeros(reduced.shape[0])
        target[-1] = scale * s.size
        y = solve_complex(reduced.astype(complex), target.astype(complex))
        c_tilde, d_tilde = y[:-1], y[-1]
        if abs(d_tilde) < 1e-8:
            d_tilde = 1e-8 if d_tilde >= 0 else -1e-8
        new_poles = np.linalg.eigvals(state - np.outer(inputs, c_tilde) / d_tilde)
        new_poles = reflect_unstable(new_poles) if stable else new_poles
        new_poles = _conjugate_symmetric(new_poles)
        change = np.linalg.norm(np.sort_complex(new_poles) - np.sort_complex(poles)) / np.linalg.norm(poles)
        poles = new_poles
        if change < tolerance:
            break
    return poles, used


def _conjugate_symmetric(poles: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Make an eigenvalue set exactly conjugate-symmetric (real ones exactly real)."""
    real, upper = _split(poles)
    return np.concatenate([real.astype(complex), upper, np.conj(upper)])
