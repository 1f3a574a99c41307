"""Shared-mode group fits: held-out prediction, credible poles, shared modes, known systems."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from ident.analysis.commands import resultant_analysis, resultant_structure
from ident.cli.main import app
from ident.data.harmonic import complex_response, load_harmonic_csv
from ident.data.synthetic import simulate_harmonic
from ident.documents import model_filename
from ident.fit.credible import forbidden_poles, minimum_damping
from ident.fit.group.model import ChannelData, ChannelPart, GroupStructure, channel_basis
from ident.fit.group.problem import GroupProblem, _weighted_stack
from ident.fit.group.selection import cross_validate
from ident.fit.group.solve import fit_group
from ident.models import load_model
from ident.models.transfer_function import TransferFunction
from ident.source import DataSource

from .conftest import ROOT, WRITTEN

runner = CliRunner()
SHIPPED = ROOT / "cfd_data" / "appendix_b.csv"
MODELS = ROOT / "fitted_models"
GROUPS = {("lox", "pitch"), ("kerosene", "pitch"), ("lox", "roll"), ("kerosene", "roll")}


def _shipped_documents(shipped_source: DataSource) -> dict[tuple[str, str], object]:
    return {(t, c): load_model(MODELS / model_filename(t, c)) for t, c in shipped_source.channels()}


def test_cv_rel_err_is_what_deleting_a_frequency_from_the_csv_and_refitting_gives(tmp_path: Path) -> None:
    """LOX roll: every interior frequency deleted from the CSV in turn, the group refitted through
    the CLI with the shipped structure (``--structure-of``), the deleted runs predicted: the
    held-out errors equal the ``cv_rel_err`` of the shipped models."""
    table = load_harmonic_csv(SHIPPED)
    group = table[(table["tank"] == "lox") & (table["motion"] == "roll")]
    channels = list(dict.fromkeys(group["channel"]))
    shipped = {c: load_model(MODELS / f"lox_{c}.json") for c in channels}
    errors: dict[str, list[tuple[complex, complex]]] = {c: [] for c in channels}
    interior = sorted(group["omega_rad_s"].unique())[1:-1]
    assert interior == [2.09, 3.14, 3.7]
    for omega in interior:
        drop = (table["tank"] == "lox") & (table["motion"] == "roll") & (table["omega_rad_s"] == omega)
        reduced = tmp_path / f"without_{omega}.csv"
        table.loc[~drop].to_csv(reduced, index=False)
        out = tmp_path / f"out_{omega}"
        args = ["fit", "--tank", "lox", "--motion", "roll", "--data", str(reduced), "--out-dir", str(out)]
        result = runner.invoke(app, [*args, "--structure-of", str(MODELS / "lox_Fsy.json")])
        assert result.exit_code == 0, result.output
        for c in channels:
            predicted = load_model(out / f"lox_{c}.json").freqresp(np.array([omega]))[0]
            rows = table.loc[drop & (table["channel"] == c)]
            errors[c].append((predicted, complex(complex_response(rows).mean())))
    for c in channels:
        predicted, measured = np.array(errors[c]).T
        held_out = np.linalg.norm(predicted - measured) / np.linalg.norm(measured)
        # the CLI's fold models are written, and predict, with coefficients to 6 significant digits;
        # 0.15 rad/s from a mode of ζ 0.07 that rounding moves a prediction by ~1e-5
        assert shipped[c].metrics.cv_rel_err == pytest.approx(held_out, rel=1e-4), c


def test_folds_are_refitted_from_scratch_not_from_the_full_fit() -> None:
    """A fold's prediction is what fitting the group from scratch without that frequency gives:
    cross_validate against delete-and-refit, done here by hand with fit_group."""
    rows = pd.concat(
        simulate_harmonic(
            TransferFunction([100.0, 900.0], [1.0, 0.8, 4.0]),
            np.geomspace(0.8, 5.0, 7),
            [5, 10],
            channel=c,
            magnitude_noise=0.02,
            seed=k,
        )
        for k, c in enumerate(("F", "M"))
    )
    channels = [ChannelData(r.omega_rad_s.to_numpy(), complex_response(r), np.ones(len(r))) for _, r in
                rows.groupby("channel", sort=False)]  # fmt: skip
    part = ChannelPart(True, 0)
    structure = GroupStructure(1, 0, (part, part), (part, part))
    folds = np.unique(channels[0].omega)[1:-1]
    predicted, measured = [], []
    for omega in folds:
        kept = [ChannelData(c.omega[c.omega != omega], c.response[c.omega != omega], c.weights[c.omega != omega])
                for c in channels]  # fmt: skip
        fit = fit_group(kept, structure)
        predicted.append([m.freqresp(np.array([omega]))[0] for m in fit.models])
        measured.append([c.response[c.omega == omega].mean() for c in channels])
    predicted, measured = np.array(predicted), np.array(measured)
    by_hand = np.linalg.norm(predicted - measured, axis=0) / np.linalg.norm(measured, axis=0)
    np.testing.assert_allclose(cross_validate(channels, structure).cv_rel_errors, by_hand, rtol=1e-12)


def test_shipped_models_share_their_modes_within_each_group(shipped_source: DataSource) -> None:
    documents = _shipped_documents(shipped_source)
    seen = set()
    for document in documents.values():
        group = document.group
        assert group is not None, (document.tank, document.channel)
        seen.add((group.tank, group.motion))
        carriers = [documents[group.tank, c] for c in group.channels if group.parts[c].carries_modes]
        for other in carriers:
            assert other.den == carriers[0].den  # the same numbers, not merely close ones
            for mode in group.modes:
                pair = -mode.zeta * mode.omega_n_rad_s + 1j * mode.omega_n_rad_s * np.sqrt(complex(1 - mode.zeta**2))
                # both written to 6 digits: the mode's ωn and ζ, and the coefficients the poles come from
                assert np.min(np.abs(other.poles - pair)) < 10 * WRITTEN * mode.omega_n_rad_s
    assert seen == GROUPS


def test_quasi_static_channels_stay_polynomials(shipped_source: DataSource) -> None:
    """Fsz (the rigid inertia m x s² + …) and the roll moments Msx carry no modes."""
    documents = _shipped_documents(shipped_source)
    for tank in ("lox", "kerosene"):
        for channel in ("Fsz", "Msx"):
            assert documents[tank, channel].den == [1.0], (tank, channel)
        # the paper's Fsz is an inertia polynomial of order 2: ours too
        assert len(documents[tank, "Fsz"].num) == 3


def test_no_shipped_model_has_a_pole_the_data_cannot_place(shipped_source: DataSource) -> None:
    for (tank, channel), document in _shipped_documents(shipped_source).items():
        omega = shipped_source.rows(tank, channel)["omega_rad_s"].to_numpy(float)
        assert forbidden_poles(document.poles, omega) == [], (tank, channel, document.poles)


def test_forbidden_poles_follow_the_two_rules() -> None:
    data = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])

    def pair(omega_n: float, zeta: float) -> list[complex]:
        return [complex(-zeta * omega_n, omega_n * np.sqrt(1 - zeta**2))]

    # the automatic LOX Fsx structure of the landed code: ζ = 1.3e-7 at 4.79 rad/s, past 1.25 ω_max
    assert forbidden_poles(pair(4.79, 1.3e-7), data)
    assert not forbidden_poles(pair(4.79, 0.6), data)  # ζ ≥ 0.5 may lie outside the band
    # 1.82 rad/s is 13 % from the nearest data frequency: a resonance there needs 2ζ ≥ 0.13
    assert forbidden_poles(pair(1.82, 0.05), data)
    assert not forbidden_poles(pair(1.82, 0.07), data)
    assert not forbidden_poles(pair(2.0, 0.01), data)  # 4 % from 2.09
    assert not forbidden_poles([complex(-50.0, 0.0)], data)  # a real pole: ζ = 1


def test_the_parametrisation_cannot_express_a_forbidden_mode() -> None:
    """Any search vector within the bounds gives modes that forbidden_poles accepts."""
    rng = np.random.default_rng(7)
    omega = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])
    channel = ChannelData(omega, np.ones(omega.size, dtype=complex), np.ones(omega.size))
    problem = GroupProblem([channel], 2, 0, [ChannelPart(True, 0)], 2.0, False, omega)
    for _ in range(2000):
        z = rng.uniform(problem.lower, problem.upper)
        omega_n, zeta, _ = problem.modes(z)
        poles = [complex(-d * w, w * np.sqrt(complex(1 - d * d)).real) for w, d in zip(omega_n, zeta, strict=True)]
        assert forbidden_poles([p for p in poles if p.imag > 0], omega) == [], (omega_n, zeta)
    assert np.all(minimum_damping(np.array([1.82, 2.0, 3.9]), omega) >= [0.065, 0.005, 0.097])


def test_a_known_shared_system_is_recovered_with_no_orders_given(tmp_path: Path) -> None:
    """Two channels with one resonance and one real pole shared, different numerators and a delay
    on one; 9 frequencies × 3 amplitudes, 1 % / 0.5° noise; `ident fit --all`, nothing else."""
    omega_n, zeta, real = 2.0, 0.15, 0.8
    den = np.polymul([1.0, 2 * zeta * omega_n, omega_n**2], [1.0, real])
    force = TransferFunction([300.0, 500.0, 2000.0], den, 0.0)
    moment = TransferFunction([-4000.0, 1500.0], den, 0.3)
    w = np.geomspace(0.8, 4.0, 9)
    rows = pd.concat(
        simulate_harmonic(
            model, w, [5, 10, 20], channel=name, output_unit=unit, magnitude_noise=0.01, phase_noise_deg=0.5, seed=k
        )
        for k, (model, name, unit) in enumerate([(force, "F", "N"), (moment, "M", "N*m")])
    )
    data = tmp_path / "sim.csv"
    rows.to_csv(data, index=False)
    result = runner.invoke(app, ["fit", "--all", "--data", str(data), "--out-dir", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert "sim/pitch: structure selection" in result.stdout and result.stdout.count(" <\n") == 1
    f, m = (load_model(tmp_path / "out" / f"sim_{c}.json") for c in ("F", "M"))
    assert f.den == m.den  # shared
    (mode,) = f.group.modes
    assert abs(mode.omega_n_rad_s - omega_n) < 0.03 * omega_n and abs(mode.zeta - zeta) < 0.03 * zeta
    assert f.group.real_poles_rad_s == pytest.approx([real], rel=0.03)
    assert abs(m.delay_s - 0.3) < 0.05 and abs(f.delay_s) < 0.05


def test_the_damping_sign_agrees_with_the_cfd_means_where_they_are_clear(shipped_source: DataSource) -> None:
    """With the example vehicle: wherever the means' Im G_Ms exceeds 5 % of |G_Ms|, the model's
    M_q,eq has their sign; the landed per-channel models had +75 against −254 N·m·s/rad at 2.51."""
    record = resultant_analysis(
        ROOT / "cfd_data" / "example_vehicle.yaml", MODELS, "pitch", (1.0, 3.5), None,
        resultant_structure(4, 4), shipped_source,
    )  # fmt: skip
    checks = record["damping_check"]
    assert [row["omega_rad_s"] for row in checks] == [1.05, 1.26, 1.57, 2.09, 2.51, 3.14]
    assert all(row["signs_agree"] for row in checks if row["data_im_over_abs"] > 0.05)
    at_251 = next(row for row in checks if row["omega_rad_s"] == 2.51)
    assert at_251["damping_data"] < 0 and at_251["damping_model"] < 0
    # the positions of the example vehicle are those the Fsz inertia terms imply
    assert [arm["tank"] for arm in record["lever_arms"]] == ["lox", "kerosene"]
    assert all(abs(arm["deviation"]) < 0.01 for arm in record["lever_arms"])
    assert record["data_band_rad_s"] == [1.05, 3.14]  # as the JSON file holds it
    for low, high in record["destabilising_bands_extrapolated_rad_s"]:
        assert high <= 1.05 or low >= 3.14


def test_independent_fits_keep_the_paper_structures(shipped_source: DataSource, tmp_path: Path) -> None:
    """--poles independent is the per-channel fit of the table2 preset, with its CV recorded where
    every fold converges (LOX Fsx, 2/2), and said to be missing where one does not (LOX Msy, 3/3 + τ)."""
    for channel, orders in (("Fsx", (2, 2)), ("Msy", (3, 3))):
        args = ["fit", "--tank", "lox", "--channel", channel, "--poles", "independent", "--out-dir", str(tmp_path)]
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
        document = json.loads((tmp_path / f"lox_{channel}.json").read_text())
        assert (document["fit"]["num_order"], document["fit"]["den_order"]) == orders and document["group"] is None
        missing = [w for w in document["fit"]["warnings"] if w.startswith("no held-out error")]
        if channel == "Fsx":
            assert document["metrics"]["cv_rel_err"] > 0 and not missing
        else:
            assert document["metrics"]["cv_rel_err"] is None and len(missing) == 1


def test_a_fixed_structure_with_a_pole_the_data_cannot_place_warns(tmp_path: Path) -> None:
    """LOX Fsx as 2/4 alone: the landed automatic choice, with a pair at ζ ≈ 0 and 4.79 rad/s."""
    args = ["fit", "--tank", "lox", "--channel", "Fsx", "--num-order", "2", "--den-order", "4"]
    result = runner.invoke(app, [*args, "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    warnings = json.loads((tmp_path / "lox_Fsx.json").read_text())["fit"]["warnings"]
    assert any("where the data cannot place it" in w and "4.79" in w for w in warnings), warnings


def test_allow_out_of_band_widens_the_band_of_the_poles() -> None:
    omega = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])
    channel = ChannelData(omega, np.ones(omega.size, dtype=complex), np.ones(omega.size))
    strict = GroupProblem([channel], 1, 1, [ChannelPart(True, 0)], 2.0, False, omega)
    loose = GroupProblem([channel], 1, 1, [ChannelPart(True, 0)], 2.0, True, omega)
    assert strict.mode_band == pytest.approx((1.05 / 1.5, 1.25 * 3.14))
    assert strict.real_band == pytest.approx((0.105, 31.4))
    assert loose.mode_band == pytest.approx((0.0105, 314.0)) and loose.real_band == loose.mode_band
    _, zeta, _ = loose.modes(np.array([np.log(5.0 / loose.omega_scale), 0.0, 0.0]))
    assert zeta[0] < 0.01  # no damping floor either


@pytest.mark.parametrize("option", [["--method", "sk"], ["--no-refine"], ["--allow-unstable"]])
def test_options_of_a_fit_alone_are_refused_with_shared_poles(option: list[str], tmp_path: Path) -> None:
    result = runner.invoke(app, ["fit", "--tank", "lox", "--motion", "roll", *option, "--out-dir", str(tmp_path)])
    assert result.exit_code == 1 and "add --model independent" in result.output and option[0] in result.output
    assert not any(tmp_path.iterdir())


def test_a_pole_held_by_a_bound_of_the_search_is_named() -> None:
    """The bounds as docs/concepts.md states them: ωn ≤ 1.25 ω_max = 3.925, ζ ≤ ζ_min + 2, a real pole
    within a decade (≤ 31.4 rad/s)."""
    from ident.fit.credible import Mode, poles_on_bounds

    omega = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])
    assert poles_on_bounds([Mode(1.94, 0.30)], [0.9], omega) == []
    top = 1.25 * 3.14
    floor = minimum_damping(top, omega)[0]
    notes = poles_on_bounds([Mode(top * (1 - 1e-5), floor + 2.0 - 1e-5), Mode(1.94, 0.3)], [10 * 3.14 - 1e-4], omega)
    assert len(notes) == 2
    assert f"ωn = {top:.4g} rad/s, ζ = {floor + 2:.3g}" in notes[0] and f"−{10 * 3.14:.4g}" in notes[1]


def test_a_mode_on_the_damping_floor_is_named() -> None:
    from ident.fit.credible import Mode, modes_on_damping_floor

    # kerosene roll without its 3.7 rad/s runs: 4.11 rad/s is 23.6 % from 3.14, so ζ_min = 0.236/2
    omega = np.array([1.57, 2.09, 3.14, 6.28])
    floor = (4.11 - 3.14) / 4.11 / 2
    assert minimum_damping(4.11, omega)[0] == pytest.approx(floor, abs=1e-9)
    assert modes_on_damping_floor((Mode(4.11, floor), Mode(3.78, 0.168)), omega) == [Mode(4.11, floor)]


def test_a_structure_whose_mode_sits_on_the_damping_floor_is_not_chosen(
    shipped_source: DataSource, tmp_path: Path
) -> None:
    """Kerosene roll without its runs at 3.7 rad/s, the hold-out fold where no data lie near the
    resonance: the candidates that score best place the mode as lightly as the credibility floor
    lets them, so they are rejected, and the one chosen predicts the deleted runs within the
    0.45 that issue #11 asks of the roll Fsy and Msz."""
    table = load_harmonic_csv(SHIPPED)
    drop = (table["tank"] == "kerosene") & (table["motion"] == "roll") & (table["omega_rad_s"] == 3.7)
    reduced = tmp_path / "without_3.7.csv"
    table.loc[~drop].to_csv(reduced, index=False)
    args = ["fit", "--tank", "kerosene", "--motion", "roll", "--data", str(reduced), "--out-dir", str(tmp_path)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "sits on the damping floor: the data cannot place it" in result.output
    documents = [load_model(tmp_path / f"kerosene_{c}.json") for c in ("Fsy", "Msx", "Msz")]
    selection = documents[0].group.selection
    rejected = [c for c in selection.candidates if c.rejected]
    assert rejected and all("sits on the damping floor" in c.rejected for c in rejected)
    assert selection.candidates[selection.chosen].rejected is None
    data = np.array([1.57, 2.09, 3.14, 6.28])
    for mode in documents[0].group.modes:
        assert mode.zeta > minimum_damping(mode.omega_n_rad_s, data)[0] + 1e-3
    for document in documents:
        if document.channel in ("Fsy", "Msz"):
            rows = table.loc[drop & (table["channel"] == document.channel)]
            measured = complex(complex_response(rows).mean())
            predicted = document.freqresp(np.array([3.7]))[0]
            assert abs(predicted - measured) / abs(measured) <= 0.45, document.channel


def test_shipped_models_say_which_poles_their_bounds_hold(shipped_source: DataSource) -> None:
    """Each shipped model warns of exactly the shared poles that sit on a bound of the search, the
    bounds taken from the rule as docs/concepts.md states it: ωn in [ω_min/1.5, 1.25 ω_max], ζ at most
    ζ_min + 2, a real pole within a decade of the band; "on" within 0.1 %."""
    documents = _shipped_documents(shipped_source)
    for document in documents.values():
        group = document.group
        data = np.unique(shipped_source.rows(document.tank, document.channel)["omega_rad_s"])
        low, high = data.min(), data.max()

        def on(value: float, *bounds: float) -> bool:
            return any(abs(value - b) <= 1e-3 * b for b in bounds)

        expected = sum(
            on(m.omega_n_rad_s, low / 1.5, 1.25 * high) or on(m.zeta - minimum_damping(m.omega_n_rad_s, data)[0], 2.0)
            for m in group.modes
        ) + sum(on(p, low / 10, 10 * high) for p in group.real_poles_rad_s)
        expected *= group.part.carries_modes  # a quasi-static channel carries no poles
        warned = [w for w in document.fit.warnings if "sits on a bound of the search" in w]
        assert len(warned) == expected, (document.tank, document.channel, warned)


def test_dense_data_are_cross_validated_on_a_bounded_number_of_folds() -> None:
    from ident.fit.validation import MAX_FOLDS, held_out_frequencies

    sparse = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])
    assert held_out_frequencies(np.repeat(sparse, 3)).tolist() == [1.26, 1.57, 2.09, 2.51]
    dense = np.linspace(0.5, 10.0, 10_000)
    folds = held_out_frequencies(dense)
    assert folds.size == MAX_FOLDS and np.all(np.diff(folds) > 0)
    assert folds[0] > dense[0] and folds[-1] < dense[-1] and set(folds) <= set(dense)


def test_a_choice_leaves_out_one_frequency_a_fold_until_four_interleaved_folds_leave_out_twelve_each() -> None:
    from ident.fit.group.selection import DENSE_FOLDS, choice_folds
    from ident.fit.validation import MAX_FOLDS

    def folds(n: int) -> list[list[float]]:
        omega = np.geomspace(0.5, 8.0, n)
        return [f.tolist() for f in choice_folds([ChannelData(omega, np.ones(n, complex), np.ones(n))])]

    assert folds(6) == [[w] for w in np.geomspace(0.5, 8.0, 6)[1:-1].tolist()]
    assert len(folds(DENSE_FOLDS * MAX_FOLDS + 2)) == MAX_FOLDS  # 48 interior: twelve of them, one each
    interior = np.geomspace(0.5, 8.0, 51)[1:-1].tolist()
    dense = folds(51)
    assert len(dense) == DENSE_FOLDS and min(len(f) for f in dense) >= MAX_FOLDS
    assert sorted(w for f in dense for w in f) == interior  # each interior frequency in exactly one fold
    assert dense[1] == interior[1::DENSE_FOLDS]


def test_the_projected_jacobian_matches_finite_differences_at_a_zero_residual() -> None:
    """Kaufman's Jacobian drops a term that vanishes when the residual does: exact there."""
    from scipy.optimize._numdiff import approx_derivative

    omega = np.geomspace(0.8, 4.0, 8)
    parts = [ChannelPart(True, 0, delay=True), ChannelPart(True, 1, delay=True), ChannelPart(True, 0, dc_zeros=2)]
    template = [ChannelData(omega, np.ones(omega.size, dtype=complex), np.ones(omega.size)) for _ in parts]
    problem = GroupProblem(template, 1, 1, parts, 2.0, False, omega)
    z = np.array([0.1, 0.2, 0.5, 0.3, 0.7])
    exact = []
    for c, part in enumerate(parts):  # data the model at z fits exactly
        rng = np.random.default_rng(c)
        x = rng.normal(size=part.n_linear(1, 1))
        basis = channel_basis(problem.s[c], part, *problem.modes(z), problem.omega_scale)
        basis = _weighted_stack(basis, problem.row_weights[c])
        response = (basis @ x)[: omega.size] + 1j * (basis @ x)[omega.size :]
        tau = problem.delays(z)[c]
        exact.append(
            ChannelData(omega, response * np.exp(-1j * omega * tau) / problem.row_weights[c], np.ones(omega.size))
        )
    problem = GroupProblem(exact, 1, 1, parts, 2.0, False, omega)
    assert np.max(np.abs(problem.residual(z))) < 1e-12
    numeric = approx_derivative(problem.residual, z, method="3-point")
    assert np.max(np.abs(problem.jacobian(z) - numeric)) < 1e-6 * np.max(np.abs(numeric))


def test_merging_a_frequencys_rows_leaves_the_search_on_the_rows_problem(monkeypatch: pytest.MonkeyPatch) -> None:
    """Eight amplitudes per frequency, with scatter and unequal weights, two delayed channels:
    the merged problem (:func:`per_frequency`) has the rows' cost, gradient, Gauss–Newton matrix
    and optimality cosine at every point, so the fit finds the same poles and delays."""
    from importlib import import_module

    from ident.fit.group.problem import per_frequency
    from ident.fit.group.solve import fit_poles
    from ident.fit.search import optimality

    rng = np.random.default_rng(3)
    omega = np.repeat(np.geomspace(0.8, 4.0, 6), 8)
    truth = 1.0 / (-(omega**2) + 2 * 0.1 * 2.0j * omega + 4.0)
    parts = [ChannelPart(True, 0, delay=True), ChannelPart(True, 1, delay=True)]
    channels = [
        ChannelData(
            omega,
            (k + 1) * truth * np.exp(-0.05j * omega) * (1 + 0.2 * rng.normal(size=omega.size)),
            rng.uniform(0.5, 2.0, omega.size),
        )
        for k in range(2)
    ]
    assert per_frequency(channels[0]).omega.size == 6
    sparse = ChannelData(omega[::4], channels[0].response[::4], channels[0].weights[::4])
    assert per_frequency(sparse) is sparse  # 2 rows a frequency: kept as they are

    def problem() -> GroupProblem:
        return GroupProblem(channels, 1, 0, parts, 0.3, False, np.unique(omega))

    merged = problem()
    merged_fit = fit_poles(channels, 1, 0, parts, 0.3)
    with monkeypatch.context() as patch:
        for name in ("ident.fit.group.problem", "ident.fit.group.solve"):  # ident.fit is also a function
            patch.setattr(import_module(name), "per_frequency", lambda c: c)
        rows = problem()
        rows_fit = fit_poles(channels, 1, 0, parts, 0.3)
    assert merged.residual(merged.lower).size < rows.residual(rows.lower).size
    for z in rng.uniform(merged.lower, np.minimum(merged.upper, 1.0), size=(5, merged.lower.size)):
        jm, rm, jr, rr = merged.jacobian(z), merged.residual(z), rows.jacobian(z), rows.residual(z)
        assert merged.cost(z) == pytest.approx(rows.cost(z), rel=1e-12)
        np.testing.assert_allclose(jm.T @ rm, jr.T @ rr, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(jm.T @ jm, jr.T @ jr, rtol=1e-10, atol=1e-13)
        free = np.ones(z.size, dtype=bool)
        assert optimality(jm, rm, free) == pytest.approx(optimality(jr, rr, free), rel=1e-9)
    pairs = [(m.omega_n, m.zeta) for fit in (merged_fit, rows_fit) for m in fit.modes]
    assert pairs[0] == pytest.approx(pairs[1], rel=1e-9)
    assert merged_fit.cost == pytest.approx(rows_fit.cost, rel=1e-10)


def test_report_and_table_work_on_data_without_the_papers_channels(tmp_path: Path) -> None:
    """A user's own tank: shared modes fitted with no orders given, then reported and tabled."""
    den = np.polymul([1.0, 0.6, 4.0], [1.0, 1.0])
    rows = pd.concat(
        simulate_harmonic(
            TransferFunction(num, den),
            np.geomspace(0.8, 4.0, 7),
            [5, 10],
            tank="aft",
            channel=name,
            magnitude_noise=0.01,
            seed=k,
        )
        for k, (num, name) in enumerate([([300.0, 500.0, 2000.0], "F"), ([-4000.0, 1500.0], "M")])
    )
    data = tmp_path / "mine.csv"
    rows.to_csv(data, index=False)
    models, out = tmp_path / "models", tmp_path / "report"
    assert runner.invoke(app, ["fit", "--all", "--data", str(data), "--out-dir", str(models)]).exit_code == 0
    result = runner.invoke(app, ["report", "--data", str(data), "--models", str(models), "--out", str(out)])
    assert result.exit_code == 0, result.output
    page = (out / "index.html").read_text()
    assert "aft / pitch" in page and "held-out error" in page
    table = runner.invoke(app, ["table", "--data", str(data), "--models", str(models), "--json"])
    records = json.loads(table.stdout)
    assert table.exit_code == 0 and [(r["tank"], r["channel"]) for r in records] == [("aft", "F"), ("aft", "M")]
    assert all(r["paper"] is None and r["ours"] is None for r in records)  # no paper model to compare with


def test_a_grounded_part_recovers_a_load_that_vanishes_like_s2_and_its_errors_are_consistent() -> None:
    """The slosh force of a spring–mass tank, s²(Z s² + g)·m/q − A s², sampled exactly with a
    companion moment: the grounded structure fits it to 1e-8, its DC gain is exactly 0, and the
    covariance's derivatives of a grounded channel match finite differences."""
    from scipy.optimize._numdiff import approx_derivative

    from ident.fit.group.uncertainty import _Parameters, dc_gains

    omega = np.geomspace(1.0, 3.2, 6)
    q = [1.0, 2 * 0.08 * 1.8, 1.8**2]
    force = TransferFunction(np.polysub(500.0 * np.array([0.4, 0.0, 9.81, 0.0, 0.0]), np.polymul([300.0, 0, 0], q)), q)
    moment = TransferFunction(np.polyadd([-2000.0, 0.0, 4000.0, 0.0, 0.0], [0, 0, 0, 900.0, 6000.0]), q)
    channels = [ChannelData(omega, tf.freqresp(omega), np.ones(omega.size)) for tf in (force, moment)]
    parts = (ChannelPart(True, 0, dc_zeros=2), ChannelPart(True, 2))
    fit = fit_group(channels, GroupStructure(1, 0, parts, parts))
    assert max(fit.rel_errors) < 1e-8
    assert fit.modes[0].omega_n == pytest.approx(1.8, rel=1e-8) and fit.modes[0].zeta == pytest.approx(0.08, rel=1e-7)
    grounded = fit.models[0]
    assert np.all(grounded.num[-2:] == 0.0) and grounded.freqresp(np.array([0.0]))[0] == 0.0
    assert dc_gains(fit, channels)[0][0] == 0.0
    parameters = _Parameters(fit)
    theta = parameters.values
    band = np.geomspace(0.5, 5.0, 7)
    for channel in range(2):
        _, analytic = parameters.response(theta, channel, band)

        def stacked(t: np.ndarray, c: int = channel) -> np.ndarray:
            g = parameters.response(t, c, band)[0]
            return np.concatenate([g.real, g.imag])

        numeric = approx_derivative(stacked, theta, method="3-point")
        assert np.allclose(
            np.vstack([analytic.real, analytic.imag]), numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max()
        )
        assert np.allclose(parameters.response(theta, channel, band)[0], fit.models[channel].freqresp(band), rtol=1e-12)


def test_the_shipped_slosh_forces_say_what_was_decided_at_dc() -> None:
    """The slosh force has no static part (the weight is excluded from the loads): LOX Fsx, whose
    DC gain the data do not resolve, ships grounded (exactly 0 at DC, like s²); where the data
    resolve a DC gain or reject the zero, the model keeps its DC gain and the JSON says why."""
    decisions = {}
    for tank, channel in [("lox", "Fsx"), ("kerosene", "Fsx"), ("lox", "Fsy"), ("kerosene", "Fsy")]:
        document = load_model(MODELS / model_filename(tank, channel))
        decisions[tank, channel] = document.group.selection.dc_decision
        if document.group.part.dc_zeros:
            assert np.all(np.asarray(document.num)[-2:] == 0.0)
    assert load_model(MODELS / "lox_Fsx.json").group.part.dc_zeros == 2
    assert decisions["lox", "Fsx"].startswith("grounded: the data do not resolve the DC gain")
    assert "the data resolve a DC gain" in decisions["kerosene", "Fsx"]
    assert all("the data reject a zero at DC" in decisions[t, "Fsy"] for t in ("lox", "kerosene"))
    assert load_model(MODELS / "lox_Fsz.json").group.selection.dc_decision is not None  # one per group


def test_doubling_the_search_effort_changes_no_choice(shipped_source: DataSource) -> None:
    """--search-effort 2 scores a grid with twice the frequencies and twice the short searches,
    in every fold too; a converged search then chooses the same structure, with the same modes
    and the same held-out errors (issue #25), and the JSON records the effort."""
    from ident.errors import ModelSpecError
    from ident.fit.engine import engine
    from ident.fit.settings import FitOptions, FitSettings, ModelKind

    fits = {
        effort: engine(ModelKind.SHARED).fit_unit(
            shipped_source, "lox", "pitch", FitSettings(options=FitOptions(search_effort=effort))
        )
        for effort in (1, 2)
    }
    for once, twice in zip(fits[1], fits[2], strict=True):
        assert twice.fit.settings.search_effort == 2 and once.fit.settings.search_effort == 1
        # one mode and one real pole: (7 frequencies · 3 dampings) · 4 real poles, then (14 · 3) · 8
        assert (once.fit.settings.starts, twice.fit.settings.starts) == (84, 336)
        chosen = [d.group.selection.candidates[d.group.selection.chosen] for d in (once, twice)]
        assert chosen[0].model_dump() == chosen[1].model_dump()
        assert [m.omega_n_rad_s for m in once.group.modes] == pytest.approx(
            [m.omega_n_rad_s for m in twice.group.modes], rel=1e-6
        )
    with pytest.raises(ModelSpecError, match="search_effort"):
        FitOptions(search_effort=0)
    refused = runner.invoke(app, ["fit", "--all", "--search-effort", "9", "--out-dir", "unused"])
    assert refused.exit_code != 0 and "--search-effort" in refused.output
