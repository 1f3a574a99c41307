"""How ``ident`` writes numbers, polynomials, poles and delays for people: on the terminal as
text, in the report as HTML. One formatter each, with ``html=True`` for the page.

Minus signs are the typographic −. A coefficient below :data:`NEGLIGIBLE` of its polynomial's
largest is left out of a displayed formula (the stored coefficients keep it).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike


class Rational(Protocol):
    """What a formula is written from (a :class:`ident.models.transfer_function.TransferFunction`)."""

    num: Any
    den: Any
    delay_s: float

    @property
    def den_order(self) -> int: ...


class Documented(Protocol):
    """What a delay line is written from (a :class:`ident.models.document.ModelDocument`)."""

    fit: Any
    delay_s: float

    @property
    def delay_stderr(self) -> float | None: ...


__all__ = [
    "describe_roots",
    "format_delay",
    "format_number",
    "format_poles",
    "format_polynomial",
    "format_root",
    "format_transfer_function",
    "natural_frequencies",
]

#: Coefficients this small against the largest are round-off, left out of displayed formulas.
NEGLIGIBLE = 1e-12


def format_number(value: float, digits: int = 4, html: bool = False) -> str:
    """``value`` to ``digits`` significant figures; in HTML with a real minus sign, and ×10ⁿ only
    when very large or small.

    Examples
    --------
    >>> format_number(18274.99), format_number(-3.9e-13, html=True)
    ('1.827e+04', '−3.9×10<sup>−13</sup>')
    """
    if not np.isfinite(value):  # the damping ratio of a root at s = 0
        return "n/a"
    if not html:
        return f"{value:.{digits}g}"
    if value != 0 and not 1e-4 <= abs(value) < 1e6:
        mantissa, exponent = f"{value:.{digits - 1}e}".split("e")
        mantissa = mantissa.rstrip("0").rstrip(".")
        return f"{mantissa}×10<sup>{int(exponent)}</sup>".replace("-", "−")
    text = np.format_float_positional(value, precision=digits, unique=False, fractional=False, trim="-")
    return text.replace("-", "−")


def format_polynomial(coefficients: ArrayLike, variable: str = "s", digits: int = 4, html: bool = False) -> str:
    """A polynomial in ``variable``, highest power first, round-off terms left out.

    Examples
    --------
    >>> format_polynomial([1183.0, 3.9e-13, -722.3])
    '1183 s^2 − 722.3'
    >>> format_polynomial([1183.0, 3.9e-13, -722.3], html=True)
    '1183&#8201;<i>s</i><sup>2</sup> − 722.3'
    """
    coefficients = np.asarray(coefficients, dtype=float)
    degree = coefficients.size - 1
    negligible = NEGLIGIBLE * np.max(np.abs(coefficients))
    terms: list[str] = []
    for k, c in enumerate(coefficients):
        power = degree - k
        if abs(c) <= negligible and coefficients.size > 1:
            continue
        magnitude = format_number(abs(c), digits, html)
        if power and magnitude == "1":
            magnitude = ""
        if html:
            symbol = "" if power == 0 else (f"<i>{variable}</i>" + (f"<sup>{power}</sup>" if power > 1 else ""))
            term = f"{magnitude}&#8201;{symbol}" if magnitude and symbol else magnitude + symbol
        else:
            symbol = "" if power == 0 else variable + (f"^{power}" if power > 1 else "")
            term = f"{magnitude} {symbol}" if magnitude and symbol else magnitude + symbol
        sign = "−" if c < 0 else "+"
        terms.append(("−" if c < 0 else "") + term if not terms else f" {sign} {term}")
    return "".join(terms) or "0"


def format_transfer_function(model: Rational, digits: int = 4, html: bool = False) -> str:
    """:math:`e^{-\\tau s}N(s)/D(s)` on one line, or in HTML with the fraction set as a fraction.

    Examples
    --------
    >>> from ident.models.transfer_function import TransferFunction
    >>> format_transfer_function(TransferFunction([-577.0, -1931.0], [1.0, 3.519], 0.5))
    'e^(−0.5 s) · (−577 s − 1931) / (s + 3.519)'
    """
    numerator = format_polynomial(model.num, digits=digits, html=html)
    several = model.delay_s and np.count_nonzero(model.num) > 1
    if html:
        body = numerator if not several else f"({numerator})"
        if model.den_order:
            denominator = format_polynomial(model.den, digits=digits, html=True)
            body = (
                f'<span class="frac"><span class="num">{numerator}</span><span class="den">{denominator}</span></span>'
            )
        if model.delay_s:
            delay = format_number(model.delay_s, digits, html=True)
            return f"<i>e</i><sup>−{delay}&#8201;<i>s</i></sup>&#8201;·&#8201;{body}"
        return body
    text = numerator
    if model.den_order > 0:
        text = f"({numerator}) / ({format_polynomial(model.den, digits=digits)})"
    elif several:
        text = f"({text})"
    return f"e^(−{model.delay_s:.{digits}g} s) · {text}" if model.delay_s else text


def format_root(root: complex, digits: int = 4, html: bool = False) -> str:
    """A real root, or the upper member of a conjugate pair as ``re ± imj``.

    Examples
    --------
    >>> format_root(-0.2 + 3.46j)
    '-0.2 ± 3.46j'
    """
    root = complex(root)
    real = format_number(root.real, digits, html)
    return f"{real} ± {format_number(abs(root.imag), digits, html)}j" if root.imag else real


def natural_frequencies(roots: ArrayLike) -> list[tuple[complex, float, float]]:
    r"""``(root, ωn, ζ)`` for each real root and each conjugate pair (upper member once).

    :math:`\omega_n = |p|` and :math:`\zeta = -\mathrm{Re}\,p/|p|`, as ``control.damp`` gives them;
    ζ < 0 marks a right half-plane root, ζ is NaN for a root at the origin.

    Examples
    --------
    >>> [(r, round(w, 4), round(z, 4)) for r, w, z in natural_frequencies([-1 + 2j, -1 - 2j, -3])]
    [((-1+2j), 2.2361, 0.4472), ((-3+0j), 3.0, 1.0)]
    """
    table = []
    for root in np.asarray(roots, dtype=complex):
        if root.imag < 0:
            continue
        natural = float(abs(root))
        table.append((complex(root), natural, float(-root.real / natural) if natural else float("nan")))
    return table


def describe_roots(roots: ArrayLike, html: bool = False) -> list[tuple[str, str, str]]:
    """Each root (conjugate pairs once) as (root, ωn in rad/s, ζ), formatted.

    Examples
    --------
    >>> describe_roots([-1 + 2j, -1 - 2j])
    [('-1 ± 2j', '2.236', '0.447')]
    """
    return [
        (format_root(root, 4, html), format_number(natural, 4, html), format_number(damping, 3, html))
        for root, natural, damping in natural_frequencies(roots)
    ]


def format_poles(roots: ArrayLike) -> str:
    """Poles with natural frequency and damping ratio on one line: ``-1 ± 2j (ωn 2.236 rad/s, ζ 0.447)``."""
    return "; ".join(f"{root} (ωn {natural} rad/s, ζ {damping})" for root, natural, damping in describe_roots(roots))


def format_delay(document: Documented, html: bool = False) -> str | None:
    """A model's delay with its standard error and the range it was searched over (or "fixed");
    None without a delay."""
    fit = document.fit
    number = lambda value, digits=4: format_number(value, digits, html)  # noqa: E731 - one style for all
    if fit is None or fit.delay_search is None:
        return f"{number(document.delay_s)} s (fixed)" if document.delay_s else None
    stderr = document.delay_stderr
    spread = "" if stderr is None else f" ± {number(stderr, 2 if html else 3)}"
    low, high = fit.delay_search.range_s
    return f"{number(document.delay_s)}{spread} s (searched {number(low)}–{number(high, 3)} s)"
