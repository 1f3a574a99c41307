"""A parametrisation of monic polynomials whose roots all lie in the left half-plane.

A real monic polynomial of order *n* is stable exactly when it factors as

.. math:: D(s) = \\prod_{k=1}^{\\lfloor n/2 \\rfloor} (s^2 + a_k s + b_k)
                 \\;\\cdot\\; (s + c)^{[n \\text{ odd}]}, \\qquad a_k, b_k, c > 0.

(A quadratic with positive coefficients has both roots in the open left half-plane, whether
they are a complex pair or two real roots.) The free parameters are the logarithms
:math:`\\ln a_k, \\ln b_k, \\ln c`, so every value an optimiser tries is a stable denominator:
stability is built in, not repaired by flipping poles afterwards.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def parameter_names(order: int) -> list[str]:
    """Names of the log-parameters, in the order :func:`stable_polynomial` takes them."""
    names = []
    for k in range(1, order // 2 + 1):
        names += [f"log_a{k}", f"log_b{k}"]
    if order % 2:
        names.append("log_c")
    return names


def stable_polynomial(log_params: ArrayLike, order: int) -> NDArray[np.float64]:
    """Monic coefficients (descending) of the stable polynomial with these log-parameters."""
    p = np.exp(np.asarray(log_params, dtype=float))
    if p.size != order:
        raise ValueError(f"a stable polynomial of order {order} takes {order} parameters, got {p.size}")
    coefficients = np.ones(1)
    for k in range(order // 2):
        coefficients = np.convolve(coefficients, [1.0, p[2 * k], p[2 * k + 1]])
    if order % 2:
        coefficients = np.convolve(coefficients, [1.0, p[-1]])
    return coefficients


def reflect_unstable(poles: ArrayLike, min_damping: float = 1e-9) -> NDArray[np.complex128]:
    r"""Mirror poles into the left half-plane, with a damping ratio of at least ``min_damping``.

    Used for starting points only: a pole with :math:`\mathrm{Re}\,p \ge -\zeta_{min}|p|`
    gets :math:`\mathrm{Re}\,p = -\max(|\mathrm{Re}\,p|, \zeta_{min}|p|)`, so that no start
    sits on (or across) the imaginary axis, where the fit is singular.
    """
    p = np.asarray(poles, dtype=complex).copy()
    floor = min_damping * np.maximum(np.abs(p), 1e-12)
    p.real = -np.maximum(np.abs(p.real), floor)
    return p


def log_params_from_poles(poles: ArrayLike) -> NDArray[np.float64]:
    """Log-parameters of the monic polynomial with these (left half-plane) roots.

    Complex poles are taken in conjugate pairs; real poles are paired in order of magnitude,
    and with an odd count the slowest real pole becomes the first-order factor.
    """
    p = reflect_unstable(poles)
    upper = p[p.imag > 1e-12 * np.maximum(np.abs(p), 1.0)]
    real = np.sort(p[np.abs(p.imag) <= 1e-12 * np.maximum(np.abs(p), 1.0)].real)[::-1]
    if 2 * upper.size + real.size != p.size:
        raise ValueError("poles must come in conjugate pairs")
    params: list[float] = []
    for pole in upper:
        params += [-2.0 * pole.real, abs(pole) ** 2]
    first_order = []
    if real.size % 2:
        first_order, real = [-real[0]], real[1:]
    for r1, r2 in zip(real[0::2], real[1::2], strict=True):
        params += [-(r1 + r2), r1 * r2]
    return np.log(np.array(params + first_order, dtype=float))
