"""The fitting engine: start methods, vector fitting, delay search, weighting, uncertainty,
stability, order selection and the global optimum on the paper's channels."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.data import complex_response
from ident.data.synthetic import gustavsen_ex2, gustavsen_ex2_model, gustavsen_ex2_poles, simulate_harmonic
from ident.errors import ModelSpecError
from ident.fit import FitOptions, Structure, fit_rational
from ident.fit.channel.problem import FitProblem
from ident.fit.channel.selection import candidate_structures, select_structure
from ident.fit.channel.structure import table2_preset
from ident.fit.channel.uncertainty import reported_parameters
from ident.fit.search import REPEAT_RTOL
from ident.fit.weighting import row_weights
from ident.models import load_model
from ident.models.transfer_function import ParallelForm, TransferFunction
from ident.source import DataSource

from .conftest import WRITTEN

runner = CliRunner()


def _pole_error(found: np.ndarray, true: np.ndarray) -> float:
    return max(np.min(np.abs(found - p)) / abs(p) for p in true)


@pytest.mark.parametrize("method", ["vf", "sk", "levy"])
def test_eighteen_pole_case_is_recovered_to_near_machine_precision(method: str) -> None:
    omega = 2 * np.pi * np.linspace(1.0, 1e5, 100)
    g = gustavsen_ex2(omega)
    result = fit_rational(omega, g, Structure(19, 18, "none"), FitOptions(method=method))
    # 1e-13: the response is evaluated from the parallel form; num/den alone give 1e-11 here
    assert result.model.parallel is not None
    assert np.linalg.norm(result.model.freqresp(omega) - g) / np.linalg.norm(g) < 1e-13
    assert _pole_error(result.model.poles, gustavsen_ex2_poles()) < 1e-12
    if method == "vf":  # vector fitting alone, before any refinement
        alone = fit_rational(omega, g, Structure(19, 18, "none"), FitOptions(method="vf", refine=False))
        assert np.linalg.norm(alone.model.freqresp(omega) - g) / np.linalg.norm(g) < 1e-13


@pytest.mark.parametrize(
    ("num_order", "den_order", "delay", "allow_unstable"),
    [(2, 3, "auto", False), (0, 0, "auto", False), (7, 7, "auto", False), (9, 8, "none", False), (7, 8, "auto", True),
     (3, 3, 0.2, True)],
)  # fmt: skip
def test_the_analytic_jacobian_matches_finite_differences(num_order, den_order, delay, allow_unstable) -> None:
    omega = np.geomspace(0.3, 20.0, 40)
    rng = np.random.default_rng(num_order * 10 + den_order)
    g = rng.standard_normal(40) + 1j * rng.standard_normal(40)
    structure = Structure(num_order, den_order, delay)
    problem = FitProblem(omega, g, rng.uniform(0.5, 2.0, 40), structure, 1.0, allow_unstable)
    assert problem.parallel == (den_order > 6)
    x = rng.uniform(-1.0, 1.0, structure.n_real_parameters)
    if structure.delay_is_free:
        x[-1] = 0.3
    numeric = np.empty((2 * omega.size, x.size))
    for k in range(x.size):
        step = np.zeros(x.size)
        step[k] = 1e-6
        numeric[:, k] = (problem.residual(x + step) - problem.residual(x - step)) / 2e-6
    np.testing.assert_allclose(problem.jacobian(x), numeric, rtol=1e-6, atol=1e-6 * np.abs(numeric).max())


@pytest.mark.parametrize(
    ("num_order", "den_order", "allow_unstable"),
    [(2, 3, False), (3, 4, True), (1, 5, False), (7, 8, False), (0, 0, False)],
)
def test_the_reported_parameters_jacobian_matches_finite_differences(num_order, den_order, allow_unstable) -> None:
    omega = np.geomspace(0.3, 20.0, 30)
    structure = Structure(num_order, den_order, "auto")
    problem = FitProblem(omega, np.ones(30, complex), np.ones(30), structure, 1.0, allow_unstable)
    x = np.random.default_rng(den_order).uniform(-1.0, 1.0, num_order + den_order + 2)
    _, _, analytic = reported_parameters(problem, x)
    numeric = np.empty_like(analytic)
    for k in range(x.size):
        step = np.zeros(x.size)
        step[k] = 1e-6
        numeric[:, k] = (reported_parameters(problem, x + step)[1] - reported_parameters(problem, x - step)[1]) / 2e-6
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-8 * np.abs(numeric).max())


def test_a_high_order_fit_keeps_its_written_precision_through_the_command_line_and_json(tmp_path: Path) -> None:
    """The JSON writes 6 significant digits (ident.models.rounding); in parallel form an 18-pole
    model over five decades keeps about that precision, its num/den alone far less."""
    omega = 2 * np.pi * np.linspace(1.0, 1e5, 100)
    exact = gustavsen_ex2_model()
    np.testing.assert_allclose(exact.freqresp(omega), gustavsen_ex2(omega), rtol=1e-14)
    data = tmp_path / "ex2.csv"
    simulate_harmonic(exact, omega, [1.0]).to_csv(data, index=False)
    args = ["fit", "--data", str(data), "--tank", "sim", "--channel", "F", "--num-order", "19", "--den-order", "18"]
    result = runner.invoke(app, [*args, "--method", "vf", "--delay", "none", "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    document = load_model(tmp_path / "sim_F.json")
    assert document.parallel_form is not None and len(document.parallel_form.sections) == 9
    g = gustavsen_ex2(omega)
    written = np.linalg.norm(document.freqresp(omega) - g) / np.linalg.norm(g)
    assert written < 10 * WRITTEN and document.metrics.rel_err == pytest.approx(written, rel=WRITTEN)
    coefficients_only = TransferFunction(document.num, document.den)  # what num/den alone can do
    assert np.linalg.norm(coefficients_only.freqresp(omega) - g) / np.linalg.norm(g) > 1000 * written


def test_a_high_order_fit_reports_its_parallel_form_parameters() -> None:
    omega = 2 * np.pi * np.linspace(1.0, 1e5, 100)
    g = gustavsen_ex2(omega) * (1 + 0.01 * np.random.default_rng(3).standard_normal(100))
    result = fit_rational(omega, g, Structure(19, 18, "none"), FitOptions(method="vf"))
    parallel = result.model.parallel
    values = {p.name: p.value for p in result.parameters}
    assert values["sections[0].num[1]"] == parallel.sections[0][0][1]
    assert values["sections[8].den[2]"] == parallel.sections[8][1][2]
    assert values["polynomial[0]"] == parallel.polynomial[0]
    assert len(values) == 19 + 1 + 18
    assert all(p.stderr is not None and p.stderr > 0 for p in result.parameters)
    natural = [a[2] for _, a in parallel.sections]
    assert natural == sorted(natural)  # sections in order of natural frequency, whatever the start
    # Levy's start lists its poles in another order and reaches the same optimum; SK alone lands in a
    # worse basin here (rel. error 0.0112 against 0.0075), and the added vector-fitting start fixes that
    for method in ("levy", "sk"):
        other = fit_rational(omega, g, Structure(19, 18, "none"), FitOptions(method=method))
        np.testing.assert_allclose([a[2] for _, a in other.model.parallel.sections], natural, rtol=1e-6)


def test_unstable_poles_are_kept_in_the_parallel_form_when_allowed() -> None:
    poles = np.array([-0.1 + 1j, -0.2 + 3j, 0.3 + 5j, -0.5 + 8j])
    true = TransferFunction(np.arange(1.0, 9.0), np.real(np.poly(np.concatenate([poles, poles.conj()]))))
    omega = np.geomspace(0.3, 20.0, 60)
    free = fit_rational(omega, true.freqresp(omega), Structure(7, 8, "none"), FitOptions(allow_unstable=True))
    assert free.model.parallel is not None
    np.testing.assert_allclose(np.sort_complex(free.model.poles), np.sort_complex(true.poles), rtol=1e-10)
    stable = fit_rational(omega, true.freqresp(omega), Structure(7, 8, "none"))
    assert np.all(stable.model.poles.real < 0)


@pytest.mark.parametrize(
    "true",
    [
        TransferFunction([1183.0, 0.0, -722.3]),  # Fsz: a pure polynomial
        TransferFunction([505.9]),  # Msx: a pure gain
        TransferFunction([2.0, 30.0, 5.0, 40.0], [1.0, 1.2, 9.0]),  # improper by one with poles
        TransferFunction([50.0], [1.0, 2.0, 6.0, 4.0]),  # relative degree 3
    ],
    ids=["polynomial", "gain", "improper", "relative-degree-3"],
)
@pytest.mark.parametrize("method", ["levy", "sk", "vf"])
def test_every_method_handles_any_relative_degree(true: TransferFunction, method: str) -> None:
    omega = np.geomspace(0.5, 6.0, 12)
    structure = Structure(true.num_order, true.den_order, "none")
    for refine in (False, True):
        result = fit_rational(omega, true.freqresp(omega), structure, FitOptions(method=method, refine=refine))
        np.testing.assert_allclose(result.model.freqresp(omega), true.freqresp(omega), rtol=1e-7)


def test_unstable_poles_are_reflected_by_default_and_kept_when_allowed() -> None:
    unstable = TransferFunction([4.0, 1.0], [1.0, -0.4, 4.0])
    omega = np.geomspace(0.5, 6.0, 12)
    g = unstable.freqresp(omega)
    for method in ("levy", "sk", "vf"):
        stable = fit_rational(omega, g, Structure(1, 2, "none"), FitOptions(method=method))
        assert np.all(stable.model.poles.real < 0)
    free = fit_rational(omega, g, Structure(1, 2, "none"), FitOptions(allow_unstable=True))
    np.testing.assert_allclose(np.sort_complex(free.model.poles), np.sort_complex(unstable.poles), rtol=1e-8)


def test_a_start_that_fits_to_round_off_skips_the_global_search() -> None:
    """Sparse data get random starts and screening searches, unless a linear start is already
    exact: then no fit can be better by more than its error, and it is the only start."""
    true = TransferFunction([300.0, 2000.0], [1.0, 0.3, 9.0])
    omega = np.geomspace(0.6, 6.0, 10)
    structure = Structure(1, 2, "none")
    exact = fit_rational(omega, true.freqresp(omega), structure)
    assert exact.starts == 1
    np.testing.assert_allclose(exact.model.freqresp(omega), true.freqresp(omega), rtol=1e-12)
    assert all(p.stderr is not None for p in exact.parameters)
    rng = np.random.default_rng(3)
    noisy = true.freqresp(omega) * (1 + 1e-3 * rng.standard_normal(omega.size))
    searched = fit_rational(omega, noisy, structure)
    assert searched.starts == 1 + FitOptions().random_starts


def test_a_higher_effort_converges_screened_starts_until_the_least_cost_is_found_twice(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Effort 1 converges the best screened start alone; effort 2 goes on converging the others,
    best first, until two reach the least cost (REPEAT_RTOL) or none is left."""
    from importlib import import_module

    optimize = import_module("ident.fit.channel.optimize")
    true = TransferFunction([300.0, 2000.0], [1.0, 0.3, 9.0])
    omega = np.geomspace(0.6, 6.0, 10)
    rng = np.random.default_rng(3)
    noisy = true.freqresp(omega) * (1 + 0.05 * rng.standard_normal(omega.size))
    converged: list[float] = []
    search = optimize._local_search

    def recording(problem, x0, max_nfev=None, stall=False):
        result = search(problem, x0, max_nfev, stall)
        if max_nfev is None:
            converged.append(result[1])
        return result

    monkeypatch.setattr(optimize, "_local_search", recording)
    first = fit_rational(omega, noisy, Structure(1, 2, "none"))
    assert len(converged) == 1
    converged.clear()
    fit = fit_rational(omega, noisy, Structure(1, 2, "none"), FitOptions(search_effort=2))
    least = min(converged)
    at_least = [cost - least <= REPEAT_RTOL * least for cost in converged]
    assert len(converged) >= 2 and at_least[-1]
    assert sum(at_least) == 2 or len(converged) == 2 * FitOptions().local_searches
    assert fit.cost <= first.cost * (1 + 1e-9)  # never worse than the best screened start's optimum


@pytest.mark.parametrize(("order", "n_points"), [(6, 10), (6, 100), (10, 100), (18, 100), (10, 1000)])
def test_the_refined_fit_is_more_accurate_than_vector_fitting_alone(order: int, n_points: int) -> None:
    """Noise-free data: vector fitting alone ends at a few 1e-15, the default fit (which refines
    it) at the round-off of the data, below 1e-15, several times closer."""
    natural = np.geomspace(1.0, 100.0, order // 2)
    poles = natural * (-0.1 + 1j * np.sqrt(0.99))
    omega = np.geomspace(0.3, 300.0, n_points)
    s = 1j * omega
    g = 0.5 + sum(
        w * (0.5 + 0.3j) / (s - p) + w * (0.5 - 0.3j) / (s - np.conj(p)) for w, p in zip(natural, poles, strict=True)
    )
    structure = Structure(order, order, "none")
    default = fit_rational(omega, g, structure).model.freqresp(omega)
    alone = fit_rational(omega, g, structure, FitOptions(method="vf", refine=False)).model.freqresp(omega)
    error_default = np.linalg.norm(default - g) / np.linalg.norm(g)
    error_alone = np.linalg.norm(alone - g) / np.linalg.norm(g)
    assert error_default < 1e-15
    assert error_default < 0.5 * error_alone


RECOVERY = {
    "resonance-with-delay": (TransferFunction([300.0, 2000.0], [1.0, 0.3, 9.0], 0.4), 1, 2),
    "third-order-real-pole-delay": (TransferFunction([50.0, 400.0, 900.0], [1.0, 2.6, 7.0, 6.5], 0.25), 2, 3),
    "improper-polynomial": (TransferFunction([1183.0, 0.0, -722.3]), 2, 0),
    "non-minimum-phase-with-delay": (TransferFunction([-400.0, 350.0, 2600.0], [1.0, 0.45, 15.0], 0.6), 2, 2),
    "two-resonances": (TransferFunction([10.0, 40.0, 900.0], [1.0, 0.5, 5.2, 1.0, 4.0]), 2, 4),
}


@pytest.mark.parametrize("name", list(RECOVERY))
def test_known_systems_are_recovered_from_the_command_line(name: str, tmp_path: Path) -> None:
    """8+ frequencies × 3 amplitudes, 1 % magnitude and 0.7° phase noise, 2 % amplitude dependence;
    ``ident fit --data … --delay auto`` gets every pole within 8 % and τ within 0.05 s."""
    true, m, n = RECOVERY[name]
    rows = simulate_harmonic(
        true, np.geomspace(0.6, 6.0, 10), [5, 10, 20], magnitude_noise=0.01, phase_noise_deg=0.7,
        amplitude_dependence=0.02, seed=11,
    )  # fmt: skip
    data = tmp_path / "sim.csv"
    rows.to_csv(data, index=False)
    args = ["fit", "--data", data, "--tank", "sim", "--channel", "F", "--num-order", m, "--den-order", n]
    result = runner.invoke(app, [*map(str, args), "--delay", "auto", "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "delay τ = " in result.stdout and "searched 0–" in result.stdout
    document = json.loads((tmp_path / "sim_F.json").read_text())
    model = TransferFunction(document["num"], document["den"], document["delay_s"])
    if n:
        assert _pole_error(model.poles, true.poles) < 0.08
    assert abs(model.delay_s - true.delay_s) < 0.05
    delay = next(p for p in document["fit"]["parameters"] if p["name"] == "delay_s")
    assert delay["stderr"] is not None and delay["stderr"] > 0
    assert delay["value"] == document["delay_s"]
    assert document["fit"]["delay_search"]["range_s"] == [0.0, pytest.approx(2 * np.pi / 6.0, rel=WRITTEN)]


def test_a_four_resonance_system_with_delay_is_recovered_in_parallel_form(tmp_path: Path) -> None:
    """8 poles (ζ 0.05–0.1 over 2–10 rad/s) and τ = 0.15 s, 30 frequencies × 3 amplitudes, the same
    noise as above: the fit runs in parallel form and gets every pole within 1 % and τ within 0.05 s."""
    sections = [([2.0, 30.0], [1.0, 0.2, 4.0]), ([-5.0, 60.0], [1.0, 0.5, 16.0]), ([10.0, -40.0], [1.0, 1.2, 36.0]),
                ([4.0, 300.0], [1.0, 2.0, 100.0])]  # fmt: skip
    true = TransferFunction.from_parallel(ParallelForm(sections, [1.0]), 0.15)
    rows = simulate_harmonic(
        true, np.geomspace(0.8, 15.0, 30), [5, 10, 20], magnitude_noise=0.01, phase_noise_deg=0.7,
        amplitude_dependence=0.02, seed=11,
    )  # fmt: skip
    rows.to_csv(tmp_path / "sim.csv", index=False)
    args = ["fit", "--data", str(tmp_path / "sim.csv"), "--tank", "sim", "--channel", "F", "--num-order", "8"]
    result = runner.invoke(app, [*args, "--den-order", "8", "--delay", "auto", "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    document = load_model(tmp_path / "sim_F.json")
    assert document.parallel_form is not None
    assert _pole_error(document.poles, true.poles) < 0.01
    assert abs(document.delay_s - 0.15) < 0.05 and document.delay_stderr > 0


def test_confounded_delay_is_warned_about(shipped_source: DataSource) -> None:
    rows = shipped_source.rows("lox", "Msy")
    result = fit_rational(rows.omega_rad_s, complex_response(rows), table2_preset()["lox", "Msy"])
    assert any("cannot be told apart" in w for w in result.warnings)
    # a pure delay on a first-order lag over a wide band is well identified: no warning
    true = TransferFunction([800.0], [1.0, 2.0], 0.5)
    sim = simulate_harmonic(true, np.geomspace(0.5, 10.0, 10), [5, 10, 20], magnitude_noise=0.01, seed=2)
    clear = fit_rational(sim.omega_rad_s, complex_response(sim), Structure(0, 1, "auto"))
    assert not any("cannot be told apart" in w for w in clear.warnings)
    assert abs(clear.model.delay_s - 0.5) < 0.02


def test_poles_the_data_cannot_place_are_warned_about(shipped_source: DataSource) -> None:
    """Kerosene Msy as 2/3 with a free delay: the real pole runs off to −534 rad/s (170× above
    the data) and trades with τ; the paper's own poles (1.6–2.9 rad/s) are inside the band."""
    rows = shipped_source.rows("kerosene", "Msy")
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    free = fit_rational(omega, g, Structure(2, 3, "auto"))
    [message] = [w for w in free.warnings if "the data cannot place it" in w]
    assert "× above the highest data frequency (1.05–3.14 rad/s)" in message
    paper = fit_rational(omega, g, table2_preset()["kerosene", "Msy"])
    assert not any("the data cannot place it" in w for w in paper.warnings)
    slow = TransferFunction([10.0], [1.0, 0.05])  # a pole at 0.05 rad/s under data from 1 rad/s
    sim = fit_rational(np.geomspace(1.0, 10.0, 8), slow.freqresp(np.geomspace(1.0, 10.0, 8)), Structure(0, 1, "none"))
    assert any("20× below the lowest" in w for w in sim.warnings)


def test_weighting_schemes(shipped_source: DataSource, tmp_path: Path) -> None:
    rows = shipped_source.rows("lox", "Fsz")
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    np.testing.assert_allclose(row_weights(omega, g, "relative"), 1 / np.abs(g))
    sigma_weights = row_weights(omega, g, "inverse-variance")
    assert np.all(sigma_weights > 0) and len(np.unique(sigma_weights)) <= 6
    structure = Structure(2, 0, "none")
    plain = fit_rational(omega, g, structure)
    relative = fit_rational(omega, g, structure, weights=row_weights(omega, g, "relative"))

    def worst_relative(model: TransferFunction) -> float:
        return float(np.max(np.abs(model.freqresp(omega) - g) / np.abs(g)))

    assert worst_relative(relative.model) < worst_relative(plain.model)
    user = row_weights(omega, g, "user", {w: 1.0 for w in np.unique(omega)})
    np.testing.assert_array_equal(user, np.ones(omega.size))
    with pytest.raises(ModelSpecError, match=r"no weight for ω = 3\.14"):
        row_weights(omega, g, "user", {w: 1.0 for w in np.unique(omega) if w != 3.14})
    with pytest.raises(ModelSpecError, match="two or more amplitudes"):
        row_weights(omega[:6], g[:6], "inverse-variance")


def test_user_weights_from_the_command_line(tmp_path: Path) -> None:
    weights = tmp_path / "w.csv"
    weights.write_text(
        "omega_rad_s,weight\n" + "".join(f"{w},{1 + k}\n" for k, w in enumerate([1.05, 1.26, 1.57, 2.09, 2.51, 3.14]))
    )
    args = ["fit", "--tank", "lox", "--channel", "Fsz", "--weighting", "user", "--weights", str(weights)]
    result = runner.invoke(app, [*args, "--out-dir", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "o" / "lox_Fsz.json").read_text())["fit"]["weighting"] == "user"


def test_uncertainty_correlations_band_and_bootstrap(tmp_path: Path) -> None:
    args = ["fit", "--tank", "lox", "--channel", "Fsx", "--bootstrap", "20", "--out-dir", str(tmp_path)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    fit = json.loads((tmp_path / "lox_Fsx.json").read_text())["fit"]
    assert all(p["stderr"] > 0 for p in fit["parameters"])
    correlation = np.array(fit["correlation"]["matrix"])
    np.testing.assert_allclose(np.diag(correlation), 1.0)
    np.testing.assert_allclose(correlation, correlation.T)
    assert fit["correlation"]["names"] == [p["name"] for p in fit["parameters"]]
    band = fit["confidence_band"]
    assert band["confidence"] == 0.95
    assert np.all(np.array(band["magnitude_lower"]) <= np.array(band["magnitude"]))
    assert np.all(np.array(band["magnitude"]) <= np.array(band["magnitude_upper"]))
    assert fit["bootstrap"]["replicates"] >= 15 and set(fit["bootstrap"]["stderr"]) == {
        p["name"] for p in fit["parameters"]
    }


def test_confidence_band_covers_the_true_response() -> None:
    """With the errors the covariance assumes (additive, equal variance), the 95 % band of |G|
    holds the true response at about 95 % of the grid points inside the data band."""
    true = TransferFunction([300.0, 2000.0], [1.0, 0.6, 9.0])
    omega = np.tile(np.geomspace(0.6, 6.0, 10), 3)
    sigma = 0.02 * np.sqrt(np.mean(np.abs(true.freqresp(omega)) ** 2))
    inside = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        g = true.freqresp(omega) + sigma * (rng.standard_normal(omega.size) + 1j * rng.standard_normal(omega.size))
        band = fit_rational(omega, g, Structure(1, 2, "none")).band
        within = (band.omega >= omega.min()) & (band.omega <= omega.max())
        exact = np.abs(true.freqresp(band.omega[within]))
        inside.append(np.mean(np.abs(exact - band.magnitude[within]) <= 1.96 * band.magnitude_stderr[within]))
    assert 0.88 <= np.mean(inside) <= 0.99


def test_order_selection_finds_the_true_structure() -> None:
    true = TransferFunction([300.0, 2000.0], [1.0, 0.6, 9.0])
    rows = simulate_harmonic(
        true, np.geomspace(0.6, 6.0, 10), [5, 10, 20], magnitude_noise=0.01, phase_noise_deg=0.7, seed=4
    )
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    result, scores = select_structure(omega, g, candidate_structures(10, None, None, "none"))
    assert len(scores) >= 15 and all(s.bic is not None for s in scores)
    # The folds are refitted from scratch, so a larger structure may predict the left-out
    # frequencies as well as the true one (here 5/4, CV 0.012 against 1/2's 0.017, with 1 %
    # noise): the choice is any structure that holds the true resonance and predicts no worse.
    true_cv = next(s.cv_rel_err for s in scores if (s.structure.num_order, s.structure.den_order) == (1, 2))
    chosen = next(s for s in scores if s.structure == result.structure)
    assert chosen.cv_rel_err <= true_cv
    resonance = true.poles[true.poles.imag > 0][0]
    assert np.min(np.abs(result.model.poles - resonance)) < 0.02 * abs(resonance)


def test_order_selection_from_the_command_line(tmp_path: Path) -> None:
    args = ["fit", "--tank", "lox", "--channel", "Fsx", "--num-order", "auto", "--den-order", "auto"]
    result = runner.invoke(app, [*args, "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "order selection (leave-one-frequency-out CV with the one-standard-error rule" in result.stdout
    assert "CV_err" in result.stdout and " <" in result.stdout
    selection = json.loads((tmp_path / "lox_Fsx.json").read_text())["fit"]["order_selection"]
    assert selection["chosen"] in [[c["num_order"], c["den_order"]] for c in selection["candidates"]]
    assert "fewest parameters" in selection["rule"]


def test_cross_validation_scores_do_not_depend_on_the_method(shipped_source: DataSource) -> None:
    """Kerosene Fsx: each fold is refitted from scratch with the method's own starts, and the three
    methods reach the same fold optima, to 10⁻⁴ (the flatness of the delay valley). Before, the
    folds were refitted from the full fit, and once from the method's poles too, when the CV
    error of 4/3 + τ was 0.188 with SK and 0.245 with vector fitting. Now 4/3 + τ has a fold
    whose search does not converge (a pole and the numerator drift off together along a valley):
    with every method, it is not cross-validated, rather than scored where its search stopped."""
    rows = shipped_source.rows("kerosene", "Fsx")
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    candidates = [Structure(2, 2, "auto"), Structure(3, 2, "auto"), Structure(4, 3, "auto")]
    scores = {
        method: [s.cv_rel_err for s in select_structure(omega, g, candidates, FitOptions(method=method))[1]]
        for method in ("vf", "sk", "levy")
    }
    assert scores["vf"][2] is None and None not in scores["vf"][:2]
    for method in ("sk", "levy"):
        assert scores[method][2] is None
        np.testing.assert_allclose(scores[method][:2], scores["vf"][:2], rtol=1e-4)


def test_a_candidate_structure_never_fits_worse_than_one_nested_in_it(shipped_source: DataSource) -> None:
    """LOX Fsy, every candidate of `--num-order auto --den-order auto --delay auto`: one more
    coefficient never raises the error. The global search alone left 0/4 + τ 17 % above 0/3 + τ
    in cost; the refits from the nested fits close that."""
    rows = shipped_source.rows("lox", "Fsy")
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    _, scores = select_structure(omega, g, candidate_structures(np.unique(omega).size, None, None, "auto"))
    error = {(s.structure.num_order, s.structure.den_order): s.rel_err for s in scores}
    assert len(error) >= 15
    for (m, n), value in error.items():
        for nested in ((m - 1, n), (m, n - 1)):
            if nested in error:
                assert value <= error[nested] * (1 + 1e-4), ((m, n), nested)


def test_impossible_structures_are_refused() -> None:
    with pytest.raises(ModelSpecError, match="no structure can be chosen automatically from 1 frequencies"):
        candidate_structures(1, None, None, "none")
    result = runner.invoke(app, ["fit", "--tank", "lox", "--channel", "Msy", "--num-order", "9", "--den-order", "auto"])
    assert result.exit_code == 1 and "no structure can be chosen" in result.stderr


def test_nonlinearity_floor_ratio_is_reported(shipped_source: DataSource) -> None:
    from ident.fit.engine import fit_document

    document = fit_document(shipped_source, "kerosene", "Msz")
    metrics = document.metrics
    assert metrics.rel_err_over_floor == pytest.approx(metrics.rel_err / metrics.nonlinearity_floor, rel=WRITTEN)
    assert 1.0 <= metrics.rel_err_over_floor < 1.01  # the fit is as good as a linear model can be here


GLOBAL = [key for key, structure in table2_preset().items() if structure.den_order > 0]  # the rest are linear


@pytest.mark.parametrize("key", GLOBAL, ids="/".join)
def test_restarts_from_other_points_find_no_better_stable_fit(key, shipped_source: DataSource) -> None:
    """Our default fit against 40 more random stable starts at every delay on the grid."""
    rows = shipped_source.rows(*key)
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    structure = table2_preset()[key]
    ours = fit_rational(omega, g, structure)
    many = fit_rational(omega, g, structure, FitOptions(random_starts=40, local_searches=40, seed=12345))
    assert ours.cost <= many.cost * (1 + 1e-6)
