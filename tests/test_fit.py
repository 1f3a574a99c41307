"""The fitter: linear starts, known-system recovery, stability and the paper's channels."""

from __future__ import annotations

import numpy as np
import pytest

from ident.data import complex_response
from ident.data.synthetic import simulate_harmonic
from ident.errors import ModelSpecError
from ident.fit import Structure, fit_all, fit_rational, levy, sanathanan_koerner
from ident.fit.channel.stable import log_params_from_poles, stable_polynomial
from ident.metrics import channel_metrics
from ident.models.transfer_function import TransferFunction
from ident.paper.documents import paper_model
from ident.paper.table2 import paper_formulas
from ident.source import DataSource

from .conftest import PAPER_CHANNELS


def _matched_pole_error(found: np.ndarray, true: np.ndarray) -> float:
    """Largest relative distance of each true pole to its nearest fitted pole."""
    return max(np.min(np.abs(found - p)) / abs(p) for p in true)


def test_levy_and_sk_are_exact_on_noise_free_data() -> None:
    true = TransferFunction([2.0, -1.0, 5.0], [1.0, 0.8, 4.0, 1.5])
    omega = np.linspace(0.2, 5.0, 30)
    g = true.freqresp(omega)
    for num, den in (levy(omega, g, 2, 3), sanathanan_koerner(omega, g, 2, 3)[:2]):
        np.testing.assert_allclose(num, true.num, rtol=1e-8)
        np.testing.assert_allclose(den, true.den, rtol=1e-8)


def test_stable_parametrisation_round_trips_poles() -> None:
    poles = np.array([-0.3 + 2j, -0.3 - 2j, -1.5, -0.2, -4.0])
    coefficients = stable_polynomial(log_params_from_poles(poles), 5)
    np.testing.assert_allclose(np.sort_complex(np.roots(coefficients)), np.sort_complex(poles), rtol=1e-10)
    # unstable poles are reflected for a starting point, never kept
    assert np.all(np.roots(stable_polynomial(log_params_from_poles([0.5, -1.0]), 2)).real < 0)


CASES = {
    "lightly damped resonance with delay": TransferFunction([300.0, 2000.0], [1.0, 0.3, 9.0], 0.4),
    "third order, real pole and delay": TransferFunction([50.0, 400.0, 900.0], [1.0, 2.6, 7.0, 6.5], 0.25),
    "improper polynomial (Fsz-like)": TransferFunction([1183.0, 0.0, -722.3], [1.0], 0.0),
    "non-minimum phase, no delay": TransferFunction([-400.0, 350.0, 2600.0], [1.0, 0.45, 15.0], 0.0),
}
STRUCTURES = {
    "lightly damped resonance with delay": Structure(1, 2, "auto"),
    "third order, real pole and delay": Structure(2, 3, "auto"),
    "improper polynomial (Fsz-like)": Structure(2, 0, "none"),
    "non-minimum phase, no delay": Structure(2, 2, "none"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_known_system_recovery(name: str) -> None:
    """8 frequencies × 3 amplitudes, 1 % magnitude and 0.7° phase noise, slight amplitude dependence.

    Poles within 8 %, delay within 0.05 s, and the response within 2 % of the true one over the
    band (2-norm), 5 % at any frequency: the unweighted fit favours the large-magnitude end.
    """
    true = CASES[name]
    omega = np.geomspace(0.8, 6.0, 8)
    rows = simulate_harmonic(
        true, omega, [5, 10, 20], magnitude_noise=0.01, phase_noise_deg=0.7, amplitude_dependence=0.02, seed=7
    )
    result = fit_rational(rows.omega_rad_s, complex_response(rows), STRUCTURES[name])
    model = result.model
    assert model.is_stable()
    if true.den_order:
        assert _matched_pole_error(model.poles, true.poles) < 0.08
    assert abs(model.delay_s - true.delay_s) < 0.05
    dense = np.geomspace(0.8, 6.0, 50)
    fitted, exact = model.freqresp(dense), true.freqresp(dense)
    assert np.linalg.norm(fitted - exact) / np.linalg.norm(exact) < 0.02
    assert np.max(np.abs(fitted - exact) / np.abs(exact)) < 0.05


def test_too_few_points_for_the_model_order_is_refused() -> None:
    rows = simulate_harmonic(TransferFunction([1.0], [1.0, 1.0]), [1.0, 2.0, 3.0], [5, 10])
    with pytest.raises(ModelSpecError, match=r"too few points for the model order: .* 8 real parameters, but 3"):
        fit_rational(rows.omega_rad_s, complex_response(rows), Structure(3, 4, "none"))


def test_fits_are_deterministic() -> None:
    true = CASES["third order, real pole and delay"]
    rows = simulate_harmonic(true, np.geomspace(0.8, 6.0, 8), [5, 10, 20], magnitude_noise=0.01, seed=3)
    first = fit_rational(rows.omega_rad_s, complex_response(rows), Structure(2, 3, "auto"))
    second = fit_rational(rows.omega_rad_s, complex_response(rows), Structure(2, 3, "auto"))
    assert first.model == second.model
    assert first.parameters == second.parameters


@pytest.fixture(scope="module")
def our_fits(shipped_source: DataSource) -> dict[tuple[str, str], object]:
    """The paper's structures fitted alone (``--poles independent``), as ``ident table`` shows them."""
    from ident.fit.settings import FitSettings

    return {(d.tank, d.channel): d for d in fit_all(shipped_source, FitSettings(kind="independent"))}


@pytest.mark.parametrize("key", PAPER_CHANNELS, ids="/".join)
def test_every_channel_fits_no_worse_than_the_paper(key, our_fits, shipped_source: DataSource) -> None:
    """Complex relative error over every row of the channel (all amplitudes), ours ≤ paper's."""
    rows = shipped_source.rows(*key)
    g = complex_response(rows)
    formula = next(f for f in paper_formulas() if (f.tank, f.channel) == key)
    paper_error = np.linalg.norm(paper_model(formula).freqresp(rows.omega_rad_s) - g) / np.linalg.norm(g)
    ours = our_fits[key]
    assert ours.metrics.rel_err <= paper_error * (1 + 1e-9)
    assert ours.transfer_function.is_stable()
    assert ours.fit.num_order == paper_model(formula).num_order
    assert ours.fit.den_order == paper_model(formula).den_order
    assert (ours.delay_s > 0) == (formula.delay_s > 0)


def test_our_fits_beat_the_paper_clearly_where_the_paper_is_far_from_the_optimum(
    our_fits, shipped_source: DataSource
) -> None:
    """The distance to the per-frequency means drops ≥ 2× on the five channels issue 3 names."""
    formulas = {(f.tank, f.channel): f for f in paper_formulas()}
    for key in [("lox", "Msy"), ("lox", "Fsy"), ("lox", "Msz"), ("kerosene", "Fsy"), ("kerosene", "Msz")]:
        ours = our_fits[key].metrics.rel_err_means
        theirs = channel_metrics(paper_model(formulas[key]), shipped_source.rows(*key))["rel_err_means"]
        assert theirs >= 2.0 * ours, (key, theirs, ours)


def test_with_a_free_delay_on_every_channel_no_channel_is_worse_than_the_paper(shipped_source: DataSource) -> None:
    """``ident fit --all --delay auto``: τ = 0 is inside the search range, so freeing it never loses."""
    from ident.fit.settings import FitSettings

    formulas = {(f.tank, f.channel): f for f in paper_formulas()}
    for document in fit_all(shipped_source, FitSettings(delay="auto", kind="independent")):
        formula = formulas[document.tank, document.channel]
        paper = channel_metrics(paper_model(formula), shipped_source.rows(document.tank, document.channel))
        assert document.metrics.rel_err <= paper["rel_err"] * (1 + 1e-9), (document.tank, document.channel)
        assert document.transfer_function.is_stable()
        assert document.fit.delay_search is not None
