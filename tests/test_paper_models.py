"""The paper's Table 2 models: parsing of the damaged text and restoration of the lost signs."""

from __future__ import annotations

import numpy as np
import pytest

from ident.data import complex_response
from ident.paper.documents import paper_model
from ident.paper.table2 import PaperFormula, paper_formulas, parse_formula, table_2_text
from ident.source import DataSource

from .conftest import PAPER_CHANNELS, PRINTED_R_AND_R_SIGMA

# Table 2 with every sign restored, typed in from the paper: (num, den, delay in s)
RESTORED = {
    ("lox", "Fsx"): ([1908, 2980, -2603], [1, 0.9815, 3.43], 0.0),
    ("lox", "Fsz"): ([1183, 0, -722.3], [1], 0.0),
    ("lox", "Msy"): ([1.109e4, 1.195e4, 6.069e4, 1.099e4], [1, 1.055, 4.38, 1.101], 1.0),
    ("lox", "Fsy"): ([-416.7, 356, 2662], [1, 0.432, 14.86], 0.0),
    ("lox", "Msx"): ([505.9], [1], 0.0),
    ("lox", "Msz"): ([1.488e4, -2.523e4, -5.335e4], [1, 19.31, 23.62, 281.6], 0.0),
    ("kerosene", "Fsx"): ([417.8, 451.5, -735.5], [1, 1.171, 3.993], 0.0),
    ("kerosene", "Fsz"): ([-143.8, 0.002537, 75.78], [1], 0.0),
    ("kerosene", "Msy"): ([7571, 1664, 5.256e4], [1, 3.062, 10.79, 13.71], 0.0),
    ("kerosene", "Fsy"): ([500, 1830, 5642, 6913], [1, 3.952, 15.58, 43.12], 0.5),
    ("kerosene", "Msx"): ([283.1], [1], 0.0),
    ("kerosene", "Msz"): ([-577, -1931, -6009, -7073], [1, 3.519, 15.2, 37.03], 0.5),
}


def _formulas() -> dict[tuple[str, str], PaperFormula]:
    return {(f.tank, f.channel): f for f in paper_formulas()}


def test_twelve_rows_with_printed_R_and_r_sigma() -> None:
    formulas = _formulas()
    assert list(formulas) == PAPER_CHANNELS
    for key, (r_pct, r_sigma_pct) in PRINTED_R_AND_R_SIGMA.items():
        assert formulas[key].printed_R_pct == r_pct
        assert formulas[key].printed_r_sigma_pct == r_sigma_pct


@pytest.mark.parametrize("key", PAPER_CHANNELS, ids="/".join)
def test_restored_model_is_the_paper_model(key: tuple[str, str]) -> None:
    num, den, delay = RESTORED[key]
    model = paper_model(_formulas()[key])
    np.testing.assert_allclose(model.num, num, rtol=1e-12)
    np.testing.assert_allclose(model.den, den, rtol=1e-12)
    assert model.delay_s == delay


def test_table_2_and_tables_a6_a7_print_the_same_formulas() -> None:
    text = " ".join(table_2_text().split()).replace("283 . 1", "283.1")
    for formula in paper_formulas():
        assert " ".join(formula.text.split()).replace("283 . 1", "283.1") in text


def test_formula_reader_handles_the_damaged_forms() -> None:
    num, den, delay = parse_formula("e 0.5 s 577 s 3 1931 s 2 6009 s 7073 s 3 + 3.519 s 2 + 15.2 s + 37.03")
    assert delay == 0.5
    assert [(t.magnitude, t.power, t.sign_in_text) for t in num] == [
        (577.0, 3, "?"),
        (1931.0, 2, "-"),
        (6009.0, 1, "-"),
        (7073.0, 0, "-"),
    ]
    assert [(t.magnitude, t.power) for t in den] == [(1.0, 3), (3.519, 2), (15.2, 1), (37.03, 0)]
    num, den, delay = parse_formula("1908 s 2 + 2980 s 2603 s 2 + 0.9815 s + 3.43")
    assert [t.power for t in num] == [2, 1, 0] and num[2].magnitude == 2603.0
    assert delay == 0.0 and den[0].power == 2


def _phase_and_complex_error(formula: PaperFormula, signs: tuple[int, ...], source: DataSource) -> tuple[float, float]:
    from ident.models.transfer_function import TransferFunction

    rows = source.rows(formula.tank, formula.channel)
    g = complex_response(rows)
    num, den = formula.coefficients(signs)
    fitted = TransferFunction(num, den, formula.delay_s).freqresp(rows.omega_rad_s.to_numpy())
    phase_rms_deg = float(np.degrees(np.sqrt(np.mean(np.angle(fitted / g) ** 2))))
    return phase_rms_deg, float(np.linalg.norm(fitted - g) / np.linalg.norm(g))


@pytest.mark.parametrize("key", PAPER_CHANNELS, ids="/".join)
def test_restored_signs_fit_the_data_clearly_better_than_every_alternative(
    key: tuple[str, str], shipped_source: DataSource
) -> None:
    """Every sign the text leaves open (a vanished leading minus, each missing operator) is tried.

    The restored pattern must beat each alternative on the measured phases by at least 10° RMS;
    where both patterns give the same phases (within 1°), it must beat it on the complex
    response by at least 1.5×.
    """
    formula = _formulas()[key]
    restored = formula.restored_signs()
    phase, error = _phase_and_complex_error(formula, restored, shipped_source)
    alternatives = [p for p in formula.all_sign_patterns() if p != restored]
    assert len(alternatives) == 2 ** len(formula.open_sign_slots()) - 1 >= 1
    for pattern in alternatives:
        other_phase, other_error = _phase_and_complex_error(formula, pattern, shipped_source)
        if abs(other_phase - phase) <= 1.0:
            assert other_error >= 1.5 * error, (pattern, other_error, error)
        else:
            assert other_phase >= phase + 10.0, (pattern, other_phase, phase)


def test_gaps_in_the_text_are_minus_signs() -> None:
    """The data confirm the reading rule: a missing operator between terms is always a minus."""
    for formula in paper_formulas():
        for slot, sign in zip(formula.open_sign_slots(), formula.restored_signs(), strict=True):
            if slot > 0:
                assert formula.numerator[slot].sign_in_text == "-" and sign == -1


def test_every_paper_model_is_stable() -> None:
    for formula in paper_formulas():
        assert paper_model(formula).is_stable()
