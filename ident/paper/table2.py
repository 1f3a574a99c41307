"""The paper's fitted transfer functions (Table 2, Tables A6/A7), with their lost signs restored.

The verbatim extracted rows of Tables A6/A7 ship in ``table_a6_a7.txt`` beside this module, and
those of Table 2 in ``table_2.txt``. A formula reads, for example,
``e s 1.109 × 10 4 s 3 + 1.195 × 10 4 s 2 + … + 1.099 × 10 4 s 3 + 1.055 s 2 + 4.38 s + 1.101``.
The fraction bar is gone: the denominator is monic, so it starts at the first power of ``s``
printed without a coefficient. ``e s`` is the delay e^{-s} and ``e 0.5 s`` is e^{-0.5 s}.

Two kinds of sign are lost in the extraction:

* an operator between terms that is missing was a minus (a plus is always kept);
* a minus in front of the numerator may have vanished, so its leading sign is open.

:data:`RESTORED_LEADING_SIGN` fixes the leading sign of each channel. The choice was made from
the Appendix-B data: it is the pattern whose response matches the measured phases (and the
complex response) best, and ``tests/test_paper_models.py`` proves that against every sign
pattern the damaged text allows.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from ident.errors import DataError

TABLE_A6_A7_RESOURCE = "table_a6_a7.txt"
TABLE_2_RESOURCE = "table_2.txt"
CITATION = (
    "Liao, Y.; Zhang, S.; Xiong, Z.; Han, P. Prediction and Suppression of Liquid Propellant "
    "Sloshing-Induced Oscillation in RLV Terminal Flight. Aerospace 2026, 13(2), 148. "
    "doi:10.3390/aerospace13020148"
)

#: Leading sign of each numerator, restored from the data (see the module docstring).
RESTORED_LEADING_SIGN: dict[tuple[str, str], int] = {
    ("lox", "Fsx"): +1,
    ("lox", "Fsz"): +1,
    ("lox", "Msy"): +1,
    ("lox", "Fsy"): -1,
    ("lox", "Msx"): +1,
    ("lox", "Msz"): +1,
    ("kerosene", "Fsx"): +1,
    ("kerosene", "Fsz"): -1,
    ("kerosene", "Msy"): +1,
    ("kerosene", "Fsy"): +1,
    ("kerosene", "Msx"): +1,
    ("kerosene", "Msz"): -1,
}

_TANK_OF_TABLE = {"A6": "lox", "A7": "kerosene"}
_ROW = re.compile(
    r"^(?P<motion>[θϕ]) (?P<label>F ?s ?[xyz]|M ?s ?[xyz]) G .*? s = (?P<formula>.+?) "
    r"(?P<R>\d+(?:\.\d+)?)%(?P<rs>\d+(?:\.\d+)?)%$"
)


@dataclass(frozen=True)
class Term:
    """One printed term: magnitude, power of s, and how its sign reads in the text."""

    magnitude: float
    power: int
    sign_in_text: str  # "+" printed, "-" lost operator between terms, "?" open leading sign


@dataclass(frozen=True)
class PaperFormula:
    """A Table A6/A7 row as printed, parsed but with the open signs left open."""

    tank: str
    channel: str
    text: str
    numerator: tuple[Term, ...]
    denominator: tuple[Term, ...]
    delay_s: float
    printed_R_pct: float
    printed_r_sigma_pct: float

    def coefficients(self, signs: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (descending powers) for one choice of the open signs.

        ``signs`` gives one ±1 per entry of :meth:`open_sign_slots`.
        """
        slots = self.open_sign_slots()
        if len(signs) != len(slots):
            raise ValueError(f"expected {len(slots)} signs, got {len(signs)}")
        chosen = dict(zip(slots, signs, strict=True))
        num_degree = self.numerator[0].power
        num = np.zeros(num_degree + 1)
        for index, term in enumerate(self.numerator):
            num[num_degree - term.power] = chosen.get(index, 1) * term.magnitude
        if not self.denominator:
            return num, np.array([1.0])
        den_degree = self.denominator[0].power
        den = np.zeros(den_degree + 1)
        for term in self.denominator:
            den[den_degree - term.power] = term.magnitude
        return num, den

    def open_sign_slots(self) -> tuple[int, ...]:
        """Indices of numerator terms whose sign the damaged text leaves open.

        Every term whose sign did not survive as a printed ``+``: the leading term and each
        term after a missing operator. The text implies ``-`` for the latter; the test suite
        still checks both signs for every slot.
        """
        return tuple(i for i, t in enumerate(self.numerator) if t.sign_in_text != "+")

    def restored_signs(self) -> tuple[int, ...]:
        """The restored sign of each open slot: the data's leading sign, then ``-`` for gaps."""
        lead = RESTORED_LEADING_SIGN[self.tank, self.channel]
        return tuple(lead if i == 0 else -1 for i in self.open_sign_slots())

    def all_sign_patterns(self) -> list[tuple[int, ...]]:
        """Every sign pattern the damaged text allows."""
        return list(itertools.product((1, -1), repeat=len(self.open_sign_slots())))


def _tokens(formula: str) -> list[str]:
    joined = re.sub(r"(\d) \. (\d)", r"\1.\2", " ".join(formula.split()))
    return joined.split()


def _is_number(token: str) -> bool:
    return re.fullmatch(r"\d+(\.\d+)?", token) is not None


def _power_at(tokens: list[str], i: int) -> tuple[int, int]:
    """The power of ``s`` printed at token ``i`` (0 if none) and the index after it."""
    if i >= len(tokens) or tokens[i] != "s":
        return 0, i
    if i + 1 < len(tokens) and re.fullmatch(r"[1-9]", tokens[i + 1]):
        return int(tokens[i + 1]), i + 2
    return 1, i + 1


def parse_formula(formula: str) -> tuple[tuple[Term, ...], tuple[Term, ...], float]:
    """Split a printed formula into numerator terms, denominator terms and the delay (s).

    A term is ``[+] [c [× 10 k]] [s [p]]``; a single digit right after ``s`` is its power.
    Powers descend, so a coefficient followed by a power that does not descend is a constant
    and the bare ``s`` after it opens the denominator.
    """
    tokens = _tokens(formula)
    delay = 0.0
    if tokens[:1] == ["e"]:
        if len(tokens) > 2 and _is_number(tokens[1]) and tokens[2] == "s":
            delay, tokens = float(tokens[1]), tokens[3:]
        elif tokens[1:2] == ["s"]:
            delay, tokens = 1.0, tokens[2:]
        else:
            raise DataError(f"formula {formula!r}: cannot read the delay")
    numerator: list[Term] = []
    denominator: list[Term] = []
    i = 0
    while i < len(tokens):
        printed_plus = tokens[i] == "+"
        i += printed_plus
        magnitude, has_coefficient = 1.0, False
        if i < len(tokens) and _is_number(tokens[i]):
            magnitude, has_coefficient, i = float(tokens[i]), True, i + 1
            if tokens[i : i + 2] == ["×", "10"] and i + 2 < len(tokens):
                magnitude, i = magnitude * 10.0 ** int(tokens[i + 2]), i + 3
        power, after = _power_at(tokens, i)
        ascends = bool(numerator) and not denominator and power >= numerator[-1].power
        if has_coefficient and ascends:
            # "2603 s 2": the constant 2603 ends the numerator and "s 2" opens the denominator
            power, after = 0, i
        i = after
        if not has_coefficient and power == 0:
            raise DataError(f"formula {formula!r}: cannot read a term at token {i + 1}")
        if denominator or not has_coefficient:
            if denominator and not printed_plus:
                raise DataError(f"formula {formula!r}: a denominator operator is missing")
            denominator.append(Term(magnitude, power, "+"))
        else:
            sign = "+" if printed_plus else ("?" if not numerator else "-")
            numerator.append(Term(magnitude, power, sign))
    for part in (numerator, denominator):
        powers = [t.power for t in part]
        if powers != sorted(powers, reverse=True) or len(set(powers)) != len(powers):
            raise DataError(f"formula {formula!r}: powers of s are not strictly descending")
    if not numerator:
        raise DataError(f"formula {formula!r}: no numerator")
    return tuple(numerator), tuple(denominator), delay


def _resource(name: str) -> str:
    return resources.files("ident.paper").joinpath(name).read_text(encoding="utf-8")


def paper_formulas() -> list[PaperFormula]:
    """The twelve Table A6/A7 rows, in the paper's order (LOX then kerosene)."""
    formulas = []
    table = None
    for line in _resource(TABLE_A6_A7_RESOURCE).splitlines():
        heading = re.match(r"^Table (A[67])\.", line)
        if heading:
            table = heading.group(1)
            continue
        row = _ROW.match(line.strip())
        if not row:
            continue
        if table is None:
            raise DataError(f"{TABLE_A6_A7_RESOURCE}: a model row comes before any table title")
        channel = row.group("label").replace(" ", "")
        channel = channel[0] + channel[1:].lower()
        numerator, denominator, delay = parse_formula(row.group("formula"))
        formulas.append(
            PaperFormula(
                tank=_TANK_OF_TABLE[table],
                channel=channel,
                text=row.group("formula"),
                numerator=numerator,
                denominator=denominator,
                delay_s=delay,
                printed_R_pct=float(row.group("R")),
                printed_r_sigma_pct=float(row.group("rs")),
            )
        )
    return formulas


def table_2_text() -> str:
    """The verbatim Table 2 rows, kept to check that Table 2 and Tables A6/A7 agree."""
    return _resource(TABLE_2_RESOURCE)


@cache
def table2_orders() -> dict[tuple[str, str], tuple[int, int, bool]]:
    """The paper's structure of each of its 12 channels (Table 2): numerator order, denominator
    order, and whether it has a delay (the ``table2`` preset of independent fits,
    :func:`ident.fit.channel.structure.table2_preset`).

    Examples
    --------
    >>> table2_orders()["lox", "Fsz"], table2_orders()["lox", "Msy"]
    ((2, 0, False), (3, 3, True))
    """
    return {
        (f.tank, f.channel): (f.numerator[0].power, f.denominator[0].power if f.denominator else 0, bool(f.delay_s))
        for f in paper_formulas()
    }
