"""R, r̄σ and the error measures: against the paper's printed numbers and analytic cases."""

from __future__ import annotations

import numpy as np
import pytest

from ident.data import complex_response
from ident.metrics import (
    channel_metrics,
    goodness_of_fit,
    magnitude_dispersion,
    nonlinearity_floor,
    relative_error,
)
from ident.paper.documents import paper_model
from ident.paper.table2 import paper_formulas
from ident.source import DataSource

from .conftest import PAPER_CHANNELS, PRINTED_R_AND_R_SIGMA

PITCH = [k for k in PAPER_CHANNELS if k[1] in ("Fsx", "Fsz", "Msy")]
ROLL = [k for k in PAPER_CHANNELS if k not in PITCH]


@pytest.mark.parametrize("key", PAPER_CHANNELS, ids="/".join)
def test_r_sigma_reproduces_tables_a6_a7_within_0_05_points(key: tuple[str, str], shipped_source: DataSource) -> None:
    rows = shipped_source.rows(*key)
    computed = magnitude_dispersion(rows.omega_rad_s, complex_response(rows), "paper")
    assert computed == pytest.approx(PRINTED_R_AND_R_SIGMA[key][1], abs=0.05)


def test_the_printed_r_sigma_formula_does_not_give_the_printed_numbers(shipped_source: DataSource) -> None:
    for key in PAPER_CHANNELS:
        rows = shipped_source.rows(*key)
        printed_formula = magnitude_dispersion(rows.omega_rad_s, complex_response(rows), "printed")
        assert printed_formula > 1.5 * PRINTED_R_AND_R_SIGMA[key][1] + 1.0


def _paper_R(key: tuple[str, str], source: DataSource) -> float:
    formula = next(f for f in paper_formulas() if (f.tank, f.channel) == key)
    return channel_metrics(paper_model(formula), source.rows(*key))["R_pct"]


@pytest.mark.parametrize("key", PITCH, ids="/".join)
def test_R_of_the_paper_models_reproduces_the_printed_R_on_pitch_channels(
    key: tuple[str, str], shipped_source: DataSource
) -> None:
    assert _paper_R(key, shipped_source) == pytest.approx(PRINTED_R_AND_R_SIGMA[key][0], abs=1.5)


def test_R_is_not_reproduced_on_most_roll_channels(shipped_source: DataSource) -> None:
    """What the documentation says: the printed roll R are not what Appendix C gives on this data."""
    computed = {k: _paper_R(k, shipped_source) for k in ROLL}  # None: undefined, for the Msx gains
    misses = [k for k, r in computed.items() if r is None or abs(r - PRINTED_R_AND_R_SIGMA[k][0]) > 5.0]
    assert len(misses) >= 5, misses


def test_goodness_of_fit_analytic_values() -> None:
    y = np.array([1 + 1j, 2 - 1j, 3 + 0j, 4 + 2j])
    assert goodness_of_fit(y, y) == 100.0
    assert goodness_of_fit(y, np.full(4, y.mean())) == pytest.approx(0.0)
    half = y.mean() + 0.5 * (y - y.mean())  # residual is half the deviation: ratio 1/4
    assert goodness_of_fit(y, half, "squared") == pytest.approx(75.0)
    assert goodness_of_fit(y, half, "root") == pytest.approx(50.0)
    with pytest.raises(ValueError, match="form"):
        goodness_of_fit(y, y, "cubed")  # type: ignore[arg-type]


def test_magnitude_dispersion_analytic_values() -> None:
    omega = np.array([1.0, 1.0, 2.0, 2.0])
    response = np.array([10.0, 1000.0, 100.0, 100.0])  # dB: 20, 60 (mean 40, s = 28.28) and 40, 40
    assert magnitude_dispersion(omega, response, "paper") == pytest.approx(100 * (np.sqrt(800) / 40) / 2)
    # linear, population: |1000−10|/2 over mean 505 at ω=1, 0 at ω=2
    assert magnitude_dispersion(omega, response, "printed") == pytest.approx(100 * (495 / 505) / 2)


def test_relative_error_and_floor() -> None:
    omega = np.array([1.0, 1.0, 2.0, 2.0])
    g = np.array([1.0, 3.0, 2j, 4j])
    assert relative_error(g, g) == 0.0
    assert relative_error(g, 2 * g) == pytest.approx(1.0)
    means = np.array([2.0, 2.0, 3j, 3j])
    assert nonlinearity_floor(omega, g) == pytest.approx(relative_error(g, means))
    assert nonlinearity_floor(omega, g) == pytest.approx(2.0 / np.sqrt(30.0))


def test_no_model_beats_the_nonlinearity_floor(shipped_source: DataSource) -> None:
    for formula in paper_formulas():
        metrics = channel_metrics(paper_model(formula), shipped_source.rows(formula.tank, formula.channel))
        assert metrics["rel_err"] >= metrics["nonlinearity_floor"]
