"""A parametrisation of monic polynomials whose roots all lie in the left half-plane.

A real monic polynomial of order *n* is stable exactly when it factors as

.. math:: D(s) = \\prod_{k=1}^{\\lfloor n/2 \\rfloor} (s^2 + a_k s + b_k)
                 \\;\\cdot\\; (s + c)^{[n \\text{ odd}]}, \\qquad a_k, b_k, c > 0.

(A quadratic with positive coefficients has both roots in the open left half-plane, whether
they are a complex pair or two real roots.) The free parameters are the logarithms
:math:`\\ln a_k, \\ln b_k, \\ln c`, so every value an optimiser tries is a stable denominator:
stability is built in, not repaired by flipping poles afterwards. Without the logarithms (the
coefficients themselves, of any sign) the same factors describe every real monic polynomial;
that is the parametrisation used when unstable poles are allowed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def parameter_names(order: int, log: bool = True) -> list[str]:
    """Names of the section parameters, in the order :func:`sections` takes them."""
    prefix = "log_" if log else ""
    names = []
    for k in range(1, order // 2 + 1):
        names += [f"{prefix}a{k}", f"{prefix}b{k}"]
    if order % 2:
        names.append(f"{prefix}c")
    return names


def sections(params: ArrayLike, order: int, log: bool = True) -> list[NDArray[np.float64]]:
    """The monic factors ``[1, a_k, b_k]`` (and ``[1, c]``) of the polynomial with these parameters.

    With ``log=True`` the parameters are :math:`\\ln a_k, \\ln b_k, \\ln c`: every value gives a
    stable polynomial. With ``log=False`` they are the coefficients themselves, of any sign.
    """
    p = np.asarray(params, dtype=float)
    if p.size != order:
        raise ValueError(f"a polynomial of order {order} takes {order} parameters, got {p.size}")
    p = np.exp(p) if log else p
    factors = [np.array([1.0, p[2 * k], p[2 * k + 1]]) for k in range(order // 2)]
    if order % 2:
        factors.append(np.array([1.0, p[-1]]))
    return factors


def product(factors: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    """Coefficients (descending) of the product of polynomials; ``[1]`` for none."""
    coefficients = np.ones(1)
    for factor in factors:
        coefficients = np.convolve(coefficients, factor)
    return coefficients


def stable_polynomial(log_params: ArrayLike, order: int) -> NDArray[np.float64]:
    """Monic coefficients (descending) of the stable polynomial with these log-parameters."""
    return product(sections(log_params, order))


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
    """Log-parameters of the monic polynomial with these roots, reflected into the left half-plane.

    Complex poles are taken in conjugate pairs; real poles are paired in order of magnitude,
    and with an odd count the slowest real pole becomes the first-order factor.
    """
    return np.log(section_params_from_poles(reflect_unstable(poles)))


def section_params_from_poles(poles: ArrayLike) -> NDArray[np.float64]:
    """Coefficients ``a_k, b_k`` (and ``c``) of the factors of the monic polynomial with these roots.

    The pairing is that of :func:`log_params_from_poles`; the roots may lie anywhere.
    """
    p = np.asarray(poles, dtype=complex)
    tolerance = 1e-12 * np.maximum(np.abs(p), 1.0)
    upper = p[p.imag > tolerance]
    real = p[np.abs(p.imag) <= tolerance].real
    real = real[np.argsort(np.abs(real), kind="stable")]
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
    return np.array(params + first_order, dtype=float)
