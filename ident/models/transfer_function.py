"""The transfer-function model: G(s) = e^{-τs} N(s)/D(s).

Coefficients are float arrays in descending powers of s (the scipy.signal and MATLAB
convention). ``den[0] == 1`` (monic) unless the model is a polynomial, where ``den == [1]``.
The input is an attitude angle in rad; the output is a force (N) or a moment (N*m).

A fitted model may also carry its rational part in *parallel form* (:class:`ParallelForm`), a
sum of first- and second-order sections plus a polynomial. It is the same function, but where
the coefficients of N and D of a high order cannot represent it to round-off, the sections can:
the response of an 18-pole fit over five decades is good to about 11 digits from its
coefficients and to about 14 from its sections. So the response and the poles are computed
from the sections.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import ModelSpecError
from ident.models.formatting import format_transfer_function
from ident.models.rounding import SIGNIFICANT_DIGITS, round_float, round_floats

#: Limits of a model, far beyond any sloshing model (order ≤ 6, |c| ≤ 10⁶, τ ≤ 2 s) and tight
#: enough that a corrupt or hostile file is refused instead of hanging or overflowing an export.
MAX_COEFFICIENTS = 65
MAX_COEFFICIENT = 1e100
MAX_DELAY_S = 100.0


def _clean_part(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """One coefficient vector: 1-D, finite, real, leading zeros dropped (one zero is kept)."""
    array = np.atleast_1d(np.asarray(values, dtype=float))
    if array.ndim != 1 or array.size == 0:
        raise ModelSpecError(f"{name} must be a non-empty 1-D list of coefficients")
    if array.size > MAX_COEFFICIENTS:
        raise ModelSpecError(f"{name} has {array.size} coefficients; at most {MAX_COEFFICIENTS} (order 64)")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ModelSpecError(f"{name}[{bad[0]}] is {array[bad[0]]}, not a finite number")
    nonzero = np.flatnonzero(array)
    return array[nonzero[0] :].copy() if nonzero.size else np.zeros(1)


@dataclass(frozen=True, eq=False, init=False)
class ParallelForm:
    r"""The rational part as a sum of low-order sections and a polynomial.

    .. math:: \frac{N(s)}{D(s)} = \sum_k \frac{b_k(s)}{a_k(s)} + E(s),
              \qquad D(s) = \prod_k a_k(s),

    with each :math:`a_k` monic of order 1 or 2 and :math:`b_k` of lower order (a partial
    fraction expansion in real arithmetic, Gustavsen & Semlyen 1999), all in descending powers
    of s. It is what the fits of :mod:`ident.fit.channel.optimize` produce above denominator order 6
    when the numerator order is at least the denominator order − 1.

    Parameters
    ----------
    sections
        ``(b_k, a_k)`` pairs of coefficient sequences.
    polynomial
        Coefficients of E(s); empty or ``[0.0]`` for a strictly proper model.
    """

    sections: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...]
    polynomial: NDArray[np.float64]

    def __init__(self, sections: Sequence[tuple[ArrayLike, ArrayLike]], polynomial: ArrayLike = (0.0,)) -> None:
        checked = []
        for k, (num, den) in enumerate(sections):
            b, a = _clean_part(num, f"sections[{k}].num"), _clean_part(den, f"sections[{k}].den")
            if a.size not in (2, 3) or a[0] == 0.0 or b.size >= a.size:
                raise ModelSpecError(
                    f"sections[{k}] must have a denominator of order 1 or 2 and a numerator of lower order"
                )
            b, a = b / a[0], a / a[0]
            b.setflags(write=False)
            a.setflags(write=False)
            checked.append((b, a))
        object.__setattr__(self, "sections", tuple(checked))
        e = _clean_part(polynomial if np.size(polynomial) else [0.0], "polynomial")
        e.setflags(write=False)
        object.__setattr__(self, "polynomial", e)

    def evaluate(self, s: ArrayLike) -> NDArray[np.complex128]:
        """The rational part at complex ``s``, summed section by section."""
        s = np.asarray(s, dtype=complex)
        total = np.polyval(self.polynomial, s).astype(complex)
        with np.errstate(all="ignore"):
            for b, a in self.sections:
                total = total + np.polyval(b, s) / np.polyval(a, s)
        return total

    def num_den(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(num, den)`` of the same rational part; see :func:`expand_parallel`."""
        return expand_parallel(self.sections, self.polynomial)

    def poles(self) -> NDArray[np.complex128]:
        """Roots of the sections' denominators."""
        roots = [_factor_roots(a) for _, a in self.sections]
        return np.concatenate(roots) if roots else np.zeros(0, dtype=complex)


def _factor_roots(a: NDArray[np.float64]) -> NDArray[np.complex128]:
    """Roots of a monic ``[1, a1]`` or ``[1, a1, a0]``, by the cancellation-free quadratic formula."""
    if a.size == 2:
        return np.array([-a[1]], dtype=complex)
    root = np.sqrt(complex(a[1] ** 2 - 4.0 * a[2]))
    if root.imag:
        return np.array([(-a[1] + root) / 2, (-a[1] - root) / 2])
    big = -(a[1] + np.copysign(root.real, a[1])) / 2  # the root of larger magnitude
    return np.array([big, a[2] / big if big else 0.0], dtype=complex)


def expand_parallel(
    sections: Sequence[tuple[NDArray, NDArray]], polynomial: NDArray
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r""":math:`N = \sum_k b_k \prod_{j \ne k} a_j + E D` and :math:`D = \prod_k a_k` (descending).

    Uses prefix and suffix products of the :math:`a_k`, so the cost grows as the square of
    the order, not its cube.
    """
    factors = [a for _, a in sections]
    before = [np.ones(1)]  # before[k] = a_0 ⋯ a_{k−1}; after[k] = a_k ⋯ a_{K−1}
    for a in factors:
        before.append(np.convolve(before[-1], a))
    after = [np.ones(1)]
    for a in reversed(factors):
        after.append(np.convolve(after[-1], a))
    after.reverse()
    den = before[-1]
    terms = [np.convolve(polynomial, den)] if np.size(polynomial) else []
    terms += [np.convolve(np.convolve(before[k], b), after[k + 1]) for k, (b, _) in enumerate(sections)]
    num = np.zeros(max((term.size for term in terms), default=1))
    for term in terms:
        num[num.size - term.size :] += term
    return num, den


@dataclass(frozen=True, eq=False, init=False)
class TransferFunction:
    """A SISO transfer function with an input delay.

    Parameters
    ----------
    num, den
        Numerator and denominator coefficients, descending powers of s. The denominator is
        normalised to be monic.
    delay_s
        Input delay τ ≥ 0 in seconds: the model is :math:`e^{-\\tau s} N(s)/D(s)`.
    parallel
        The same rational part in parallel form, if known; then the response and the poles
        are computed from it. It must agree with ``num``/``den`` (see :data:`PARALLEL_RTOL`).
        Equality and hashing look at ``num``, ``den`` and ``delay_s`` only.
    """

    num: NDArray[np.float64]
    den: NDArray[np.float64]
    delay_s: float = 0.0
    parallel: ParallelForm | None = None

    def __init__(
        self, num: ArrayLike, den: ArrayLike = (1.0,), delay_s: float = 0.0, parallel: ParallelForm | None = None
    ) -> None:
        numerator = _clean_part(num, "num")
        denominator = _clean_part(den, "den")
        if denominator[0] == 0.0:
            raise ModelSpecError("den is all zeros")
        if not np.isfinite(delay_s) or not 0 <= delay_s <= MAX_DELAY_S:
            raise ModelSpecError(f"delay_s must be a number of seconds from 0 to {MAX_DELAY_S:g}, got {delay_s}")
        scale = denominator[0]
        largest = max(np.max(np.abs(numerator)), np.max(np.abs(denominator))) / abs(scale)
        if largest > MAX_COEFFICIENT:
            raise ModelSpecError(f"a coefficient of the monic model is {largest:.3g}; at most {MAX_COEFFICIENT:g}")
        object.__setattr__(self, "num", numerator / scale)
        object.__setattr__(self, "den", denominator / scale)
        object.__setattr__(self, "delay_s", float(delay_s))
        self.num.setflags(write=False)
        self.den.setflags(write=False)
        if parallel is not None:
            _check_agreement(self.num, self.den, parallel)
        object.__setattr__(self, "parallel", parallel)

    @classmethod
    def from_parallel(cls, parallel: ParallelForm, delay_s: float = 0.0) -> TransferFunction:
        """The model whose rational part is ``parallel``, with its ``num``/``den`` expanded."""
        num, den = parallel.num_den()
        return cls(num, den, delay_s, parallel)

    def rounded(self) -> TransferFunction:
        """The model as a model document writes it (:mod:`ident.models.rounding`): coefficients
        and delay to :data:`~ident.models.rounding.SIGNIFICANT_DIGITS` significant digits. A
        parallel form is rounded section by section, and ``num``/``den`` are expanded from it.

        Examples
        --------
        >>> TransferFunction([1183.04871, 0.0, -722.34567], [1.0]).rounded().num.tolist()
        [1183.05, 0.0, -722.346]
        """
        delay = round_float(self.delay_s)
        if self.parallel is None:
            return TransferFunction(round_floats(self.num.tolist()), round_floats(self.den.tolist()), delay)
        sections = [(round_floats(b.tolist()), round_floats(a.tolist())) for b, a in self.parallel.sections]
        parallel = ParallelForm(sections, round_floats(self.parallel.polynomial.tolist()))
        num, den = parallel.num_den()
        return TransferFunction(round_floats(num.tolist()), round_floats(den.tolist()), delay, parallel)

    @property
    def num_order(self) -> int:
        return self.num.size - 1

    @property
    def den_order(self) -> int:
        return self.den.size - 1

    @property
    def is_pure_gain(self) -> bool:
        """G(s) = K: no dynamics and no delay."""
        return self.num_order == 0 and self.den_order == 0 and self.delay_s == 0.0

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TransferFunction):
            return NotImplemented
        return (
            np.array_equal(self.num, other.num)
            and np.array_equal(self.den, other.den)
            and self.delay_s == other.delay_s
        )

    def __hash__(self) -> int:
        return hash((self.num.tobytes(), self.den.tobytes(), self.delay_s))

    def freqresp(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """Complex response :math:`G(j\\omega)` at frequencies ``omega`` (rad/s)."""
        w = np.asarray(omega, dtype=float)
        s = 1j * w
        if self.parallel is not None:
            rational = self.parallel.evaluate(s)
        else:
            with np.errstate(all="ignore"):
                rational = np.polyval(self.num, s) / np.polyval(self.den, s)
        return rational * np.exp(-s * self.delay_s)

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Roots of the denominator, sorted by natural frequency then imaginary part."""
        roots = self.parallel.poles() if self.parallel is not None else np.roots(self.den)
        return _sorted(roots)

    @property
    def zeros(self) -> NDArray[np.complex128]:
        """Roots of the numerator (finite zeros of the rational part)."""
        return _sorted(np.roots(self.num))

    def is_stable(self) -> bool:
        """True if every pole lies strictly in the left half-plane."""
        return bool(np.all(self.poles.real < 0))

    def __str__(self) -> str:
        return format_transfer_function(self)

    def __repr__(self) -> str:
        return f"TransferFunction({format_transfer_function(self)})"

    def _repr_html_(self) -> str:
        """The fraction set as a fraction, in a notebook."""
        return format_transfer_function(self, html=True)


def _sorted(roots: NDArray) -> NDArray[np.complex128]:
    roots = np.asarray(roots).astype(complex)
    order = np.lexsort((roots.imag, np.abs(roots)))
    return roots[order]


#: Largest difference allowed between ``num``/``den`` and those expanded from a parallel form,
#: relative to the largest coefficient of each: the expansion is exact to the digits written.
PARALLEL_RTOL = 10.0 ** (1 - SIGNIFICANT_DIGITS)


def _check_agreement(num: NDArray, den: NDArray, parallel: ParallelForm) -> None:
    expanded_num, expanded_den = parallel.num_den()
    for name, given, expanded in (("num", num, expanded_num), ("den", den, expanded_den)):
        width = max(given.size, expanded.size)
        a = np.pad(given, (width - given.size, 0))
        b = np.pad(expanded, (width - expanded.size, 0))
        scale = max(np.max(np.abs(a)), np.max(np.abs(b)), np.finfo(float).tiny)
        if np.max(np.abs(a - b)) > PARALLEL_RTOL * scale:
            raise ModelSpecError(f"the parallel form disagrees with {name}: it expands to {b.tolist()}")
