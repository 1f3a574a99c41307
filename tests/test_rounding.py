"""The data's resolution in the uncertainty: phases printed on a grid are a measurement error
(uniform, σ = step/√12) that the standard errors and the 95 % band carry (issue #25)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from ident.cli.main import app
from ident.data import complex_response
from ident.data.resolution import phase_sigma_rad
from ident.data.synthetic import simulate_harmonic
from ident.fit import Structure, fit_rational
from ident.fit.group.model import ChannelData, ChannelPart, GroupStructure
from ident.fit.group.solve import fit_group
from ident.fit.group.uncertainty import group_uncertainty
from ident.models.transfer_function import TransferFunction
from ident.source import DataSource

from .conftest import ROOT

runner = CliRunner()
STEP_DEG = 11.25
FREQUENCIES = np.geomspace(1.0, 6.0, 10)


def _quantised(true: TransferFunction, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """10 frequencies × 3 amplitudes of ``true`` with 1 % gain and 0.5° phase noise, the phases
    then printed on the 11.25° grid."""
    rows = simulate_harmonic(true, FREQUENCIES, [5, 10, 20], magnitude_noise=0.01, phase_noise_deg=0.5, seed=seed)
    rows["output_phase_deg"] = np.round(rows["output_phase_deg"] / STEP_DEG) * STEP_DEG
    return rows["omega_rad_s"].to_numpy(float), complex_response(rows)


def _random_system(seed: int) -> TransferFunction:
    """A second-order load, ωn 2–4 rad/s, ζ 0.1–0.4. It varies from set to set so that the
    rounding does too: on one fixed system the rounding is a fixed bias."""
    rng = np.random.default_rng(1000 + seed)
    wn, zeta, gain, zero = rng.uniform(2, 4), rng.uniform(0.1, 0.4), rng.uniform(100, 1000), rng.uniform(2, 10)
    return TransferFunction([gain, gain * zero], [1.0, 2 * zeta * wn, wn**2])


def _covered(true: TransferFunction, model: TransferFunction, band) -> tuple[float, float]:
    """The share of the data frequencies where the 95 % band of |G| and of ∠G holds the truth."""
    grid = np.log(band.omega)
    at = np.log(FREQUENCIES)
    magnitude_half = np.interp(at, grid, band.magnitude_multiplier * band.magnitude_stderr)
    phase_half = np.interp(at, grid, band.phase_multiplier * band.phase_stderr_deg)
    exact, fitted = true.freqresp(FREQUENCIES), model.freqresp(FREQUENCIES)
    magnitude = np.abs(np.abs(exact) - np.abs(fitted)) <= magnitude_half
    phase = np.abs(np.degrees(np.angle(exact / fitted))) <= phase_half
    return float(np.mean(magnitude)), float(np.mean(phase))


def test_the_band_covers_the_truth_on_quantised_data() -> None:
    """200 data sets with phases on the 11.25° grid: with the grid's σ the 95 % band holds the
    true |G| and ∠G at 93–97 % of the data frequencies (issue #25); without it at about 73 % and
    50 %. Measured: 96.2 % and 96.9 %. Before the scatter beside the rounding was estimated by
    restricted likelihood and the band took the uniform shape of the rounding, 98.3 % and 97.6 %."""
    sigma = phase_sigma_rad(STEP_DEG)
    with_grid, without = [], []
    for seed in range(200):
        true = _random_system(seed)
        omega, response = _quantised(true, seed)
        fit = fit_rational(omega, response, Structure(1, 2, "none"), phase_sigma_rad=sigma)
        with_grid.append(_covered(true, fit.model, fit.band))
        if seed < 40:
            blind = fit_rational(omega, response, Structure(1, 2, "none"))
            without.append(_covered(true, blind.model, blind.band))
    magnitude, phase = np.mean(with_grid, axis=0)
    assert 0.93 <= magnitude <= 0.97 and 0.93 <= phase <= 0.97, (magnitude, phase)
    assert max(np.mean(without, axis=0)) < 0.85


def test_the_shared_engine_carries_the_grid_into_its_band() -> None:
    """The joint covariance of a shared-mode group (two loads of one mode) carries the same
    rounding: over 40 quantised data sets its band of |G| and ∠G covers 93–97 % of the data
    frequencies (measured 96.3 % and 96.8 %; over 200: 96.8 % and 96.4 %); without the grid its
    phase band covers about 58 %."""
    sigma = phase_sigma_rad(STEP_DEG)
    structure = GroupStructure(1, 0, (ChannelPart(True, 0),) * 2, (ChannelPart(True, 0),) * 2)
    covered: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
    for seed in range(40):
        true = _random_system(seed)
        second = TransferFunction(-0.5 * true.num[::-1], true.den)  # another load of the same mode
        omega, response = _quantised(true, seed)
        _, response_b = _quantised(second, 10_000 + seed)
        for known in (True, False):
            channels = [
                ChannelData(omega, response, np.ones(omega.size), sigma if known else None),
                ChannelData(omega, response_b, np.ones(omega.size), sigma if known else None),
            ]
            fit = fit_group(channels, structure)
            band = group_uncertainty(fit, channels).bands[0]
            covered[known].append(_covered(true, fit.models[0], band))
    magnitude, phase = np.mean(covered[True], axis=0)
    assert 0.93 <= magnitude <= 0.97 and 0.93 <= phase <= 0.97, (magnitude, phase)
    assert np.mean(covered[False], axis=0)[1] < 0.8


def test_the_shipped_data_say_their_grid(shipped_source: DataSource, tmp_path) -> None:
    """Appendix B's phases lie on 11.25° (192 of 198 rows) and its output amplitudes on whole
    newtons (N·m); every shipped model records both, and ident fit says them."""
    assert shipped_source.phase_step_deg() == STEP_DEG
    assert shipped_source.amplitude_step() == 1.0
    for path in sorted((ROOT / "fitted_models").glob("**/*.json")):
        if path.parent.name != "paper":
            fit = json.loads(path.read_text())["fit"]
            assert fit["phase_step_deg"] == STEP_DEG and fit["output_amplitude_step"] == 1.0, path
    result = runner.invoke(app, ["fit", "--tank", "lox", "--channel", "Fsz", "--out-dir", str(tmp_path)])
    assert result.exit_code == 0 and "phases on a 11.25° grid, a rounding of σ = 3.25°" in result.output
    assert "output amplitudes on a grid of 1 (N, N*m as printed), a rounding of σ = 0.289, 1.9 % of" in result.output
    assert phase_sigma_rad(None) is None
    assert np.degrees(phase_sigma_rad(STEP_DEG)) == pytest.approx(STEP_DEG / np.sqrt(12))


def test_inverse_variance_weights_carry_the_grid() -> None:
    """Amplitudes that print the same gain and phase have no spread: without the grid their
    frequency took the largest weight there is (the floor of σ); with it, σ_j² gains
    σ_φ²·mean|G|², so a rounded frequency weighs by what its rounding leaves unknown."""
    from ident.fit.weighting import row_weights

    omega = np.repeat([1.0, 2.0, 3.0, 4.0], 3)
    response = np.array([1 + 1j, 1.1 + 1j, 0.9 + 1j, 2, 2, 2, 3j, 3.3j, 2.7j, -1, -1.2, -0.8], dtype=complex)
    sigma_phi = phase_sigma_rad(STEP_DEG)
    plain = row_weights(omega, response, "inverse-variance")
    rounded = row_weights(omega, response, "inverse-variance", phase_sigma_rad=sigma_phi)
    spread = np.array([0.1, 0.0, 0.3, 0.2])  # the sample spread at each frequency
    assert np.allclose(plain, 1 / np.repeat(np.maximum(spread, 0.1 * np.median(spread)), 3))
    mean_sq = np.array([np.mean(np.abs(response[3 * k : 3 * k + 3]) ** 2) for k in range(4)])
    expected = np.sqrt(spread**2 + sigma_phi**2 * mean_sq)
    assert np.allclose(rounded, 1 / np.repeat(np.maximum(expected, 0.1 * np.median(expected)), 3), rtol=1e-12)
    assert rounded[3] == pytest.approx(1 / (2 * sigma_phi))  # ω = 2: all the rounding, none of the spread
    assert np.array_equal(row_weights(omega, response, "unweighted", phase_sigma_rad=sigma_phi), np.ones(12))


def test_the_half_width_of_a_uniform_rounding_plus_a_normal_rest() -> None:
    """The 95 % half-width (in standard deviations) of c·U + N(0, v − c²), U uniform of unit
    variance, against the coverage integrated numerically: 1.96 with no rounding, 0.95·√3 =
    1.645 with nothing else, and in between otherwise."""
    from scipy.integrate import quad
    from scipy.optimize import brentq
    from scipy.stats import norm

    from ident.fit.band import Z_95, half_width_multipliers

    def integrated(c: float) -> float:
        a, s = np.sqrt(3.0) * c, np.sqrt(1.0 - c**2)

        def coverage(q: float) -> float:
            inside = quad(lambda u: norm.cdf((q - u) / s) - norm.cdf((-q - u) / s), -a, a, epsabs=1e-13)[0]
            return inside / (2 * a) - 0.95

        return brentq(coverage, 0.5, 3.0, xtol=1e-12)

    shares = np.array([0.2, 0.5, 0.8, 0.95])
    terms = np.column_stack([shares, 0.1 * shares])  # the largest term is kept uniform
    got = half_width_multipliers(np.ones(4), terms)
    assert got == pytest.approx([integrated(c) for c in shares], abs=1e-7)
    assert np.all(np.diff(got) < 0) and got[0] < Z_95
    assert half_width_multipliers(np.ones(2), np.array([[1.0], [1.0 + 1e-9]])) == pytest.approx(0.95 * np.sqrt(3.0))
    assert np.array_equal(half_width_multipliers(np.ones(3), None), np.full(3, Z_95))
    assert np.array_equal(half_width_multipliers(np.ones(2), np.array([[0.0], [1e-14]])), np.full(2, Z_95))


def test_the_scatter_beside_a_known_rounding_is_not_inflated() -> None:
    """s² of a residual of known scatter plus a known rounding (``scatter_beside_rounding``):
    without rounding it is ‖r‖²/dof; with a rounding 30 times the scatter it averages the
    true s² within 4 % (measured 1.001), where subtracting the rounding's mean share and
    clipping at 0 (the estimate before) averages 31 times it, clipped in 57 % of the draws."""
    from ident.fit.band import scatter_beside_rounding

    assert scatter_beside_rounding(12.0, 8, np.zeros(0), np.zeros(0)) == pytest.approx(1.5, rel=1e-14)
    rng = np.random.default_rng(7)
    dof, spread, s2 = 50, np.full(10, 900.0), 1.0
    restricted, clipped = [], []
    for _ in range(2000):
        along = rng.normal(0.0, np.sqrt(s2 + spread))
        squares = float(along @ along) + s2 * rng.chisquare(dof - spread.size)
        restricted.append(scatter_beside_rounding(squares, dof, along, spread))
        clipped.append(max(squares - spread.sum(), 0.0) / dof)
    assert np.mean(restricted) == pytest.approx(s2, rel=0.04)
    assert np.mean(clipped) > 10 * s2
    # the same residual to its last bits gives the same s² to round-off
    along = rng.normal(0.0, np.sqrt(s2 + spread))
    squares = float(along @ along) + 40.0
    nudged = scatter_beside_rounding(squares * (1 + 4e-16), dof, along * (1 - 2e-16), spread)
    assert nudged == pytest.approx(scatter_beside_rounding(squares, dof, along, spread), rel=1e-12)


def test_the_amplitude_grid_is_the_coarsest_most_rows_share(shipped_source: DataSource) -> None:
    """Appendix B's amplitudes are whole units, 84 % of them multiples of 5 (under the 90 % a
    grid needs, so the grid is 1); printed to two decimals they lie on 0.01; as a sine fit
    returns them, on none. Zeros, signs and NaN do not count."""
    from ident.data.resolution import amplitude_step

    amplitudes = shipped_source.table["output_amplitude"].to_numpy(float)
    assert np.mean(amplitudes % 5 == 0) == pytest.approx(0.843, abs=1e-3)
    assert amplitude_step(amplitudes) == 1.0
    assert amplitude_step(amplitudes * 10) == 10.0 and amplitude_step(np.append(amplitudes, [0.0, np.nan])) == 1.0
    exact = amplitudes * np.random.default_rng(1).uniform(0.9, 1.1, amplitudes.size)
    assert amplitude_step(exact) is None
    assert amplitude_step(np.round(exact, 2)) == 0.01 and amplitude_step(-np.round(exact, 2)) == 0.01
    assert amplitude_step([]) is None and amplitude_step([0.0]) is None


@settings(max_examples=200, deadline=None, derandomize=True)  # the same examples on every run
@given(
    st.floats(1e-6, 1e6),
    st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=6),
)
def test_a_half_width_lies_between_its_parts_and_the_normal(variance: float, shares: list[float]) -> None:
    """Whatever the rounding terms, the 95 % half-width q of an error of variance v, its largest
    rounding term c uniform and the rest normal (s² = v − c²), is at least each part's own,
    0.95·√3·c and 1.96·s (a sum of independent symmetric unimodal errors is less peaked than
    either part), and at most the normal's 1.96·√v; it does not change when the terms and the
    variance scale together."""
    from ident.fit.band import Z_95, half_width_multipliers

    terms = np.sqrt(variance) * np.array(shares)[None, :] / max(1.0, float(np.sqrt(np.sum(np.square(shares)))))
    q = half_width_multipliers(np.array([variance]), terms)[0] * np.sqrt(variance)
    c = float(np.max(np.abs(terms)))
    parts = max(0.95 * np.sqrt(3.0) * c, Z_95 * np.sqrt(max(variance - c**2, 0.0)))
    assert parts * (1 - 1e-9) <= q <= Z_95 * np.sqrt(variance) * (1 + 1e-9)
    rescaled = half_width_multipliers(np.array([4.0 * variance]), 2.0 * terms)[0]
    assert rescaled * np.sqrt(variance) == pytest.approx(q, rel=1e-9)
