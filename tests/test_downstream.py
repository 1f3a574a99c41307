"""Downstream use: exports and round trips, Monte Carlo sets, resultant moments, damping, FSC."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from scipy import signal
from typer.testing import CliRunner

from ident.analysis.monte_carlo import sample_models
from ident.analysis.resultant import (
    destabilising_bands,
    load_vehicle,
    resultant_response,
    susceptible_frequency,
)
from ident.cli.main import app
from ident.data.synthetic import gustavsen_ex2, gustavsen_ex2_model
from ident.errors import DataError, ModelSpecError
from ident.models import TransferFunction, load_model, save_model
from ident.models.document import load_models
from ident.models.export import export_text, pade_error, state_space, to_control
from ident.models.transfer_function import ParallelForm

from .conftest import ROOT

runner = CliRunner()
VEHICLE = ROOT / "cfd_data" / "example_vehicle.yaml"
OMEGA = np.geomspace(0.5, 7.0, 60)


PAPER_MODELS = ROOT / "fitted_models" / "paper"  # proper models of fixed structure, without a delay but LOX Msy


@pytest.mark.parametrize("name", ["lox_Fsx", "lox_Msz", "kerosene_Msy", "kerosene_Fsx"])
def test_json_to_control_and_scipy_round_trip_within_1e_12(name: str, tmp_path: Path) -> None:
    document = load_model(save_model(load_model(PAPER_MODELS / f"{name}.json"), tmp_path / "m.json"))
    ours = document.freqresp(OMEGA)
    via_control = document.to_control()(1j * OMEGA)
    _, via_scipy = signal.freqresp(document.to_scipy(), OMEGA)
    assert np.max(np.abs(via_control - ours) / np.abs(ours)) < 1e-12
    assert np.max(np.abs(via_scipy - ours) / np.abs(ours)) < 1e-12
    realisation = state_space(document.transfer_function)
    assert np.max(np.abs(realisation.freqresp(OMEGA) - ours) / np.abs(ours)) < 1e-12


def test_exported_scripts_rebuild_the_model() -> None:
    model = load_model(PAPER_MODELS / "lox_Fsx.json").transfer_function
    namespace: dict = {}
    exec(export_text(model, "control", (0.5, 7.0)), namespace)
    assert np.max(np.abs(namespace["G"](1j * OMEGA) - model.freqresp(OMEGA)) / np.abs(model.freqresp(OMEGA))) < 1e-12
    exec(export_text(model, "scipy", (0.5, 7.0)), namespace)
    _, h = signal.freqresp(namespace["G"], OMEGA)
    assert np.max(np.abs(h - model.freqresp(OMEGA)) / np.abs(model.freqresp(OMEGA))) < 1e-12
    matlab = export_text(TransferFunction([1.0, 2.0], [1.0, 3.0], 0.5), "matlab", (0.5, 7.0))
    assert "tf([1.0 2.0], [1.0 3.0], 'InputDelay', 0.5);" in matlab


def test_pade_export_states_its_error_bound_and_meets_it() -> None:
    model = load_model(PAPER_MODELS / "lox_Msy.json").transfer_function
    text = export_text(model, "control", (0.5, 6.28))
    assert "largest relative error of the whole response" in text
    stated = float(text.split("largest relative error of the whole response ")[1].split(" ")[0])
    namespace: dict = {}
    exec(text, namespace)
    band = np.geomspace(0.5, 6.28, 200)
    actual = np.max(np.abs(namespace["G"](1j * band) - model.freqresp(band)) / np.abs(model.freqresp(band)))
    assert actual <= stated * 1.0001 and stated <= 1e-3
    assert pade_error(model, 2, band) > pade_error(model, 8, band)


def test_improper_model_state_space_with_input_derivative_gains() -> None:
    fsz = TransferFunction([1183.0, 0.0, -722.3])
    realisation = state_space(fsz)
    np.testing.assert_allclose(realisation.input_derivative_gains, [0.0, 1183.0], atol=1e-12)
    assert realisation.D.item() == pytest.approx(-722.3)
    improper = TransferFunction([2.0, 30.0, 5.0, 40.0], [1.0, 1.2, 9.0])
    assert np.max(np.abs(state_space(improper).freqresp(OMEGA) - improper.freqresp(OMEGA))) < 1e-9 * np.max(
        np.abs(improper.freqresp(OMEGA))
    )
    assert "signal.TransferFunction([1183.0, 0.0, -722.3], [1.0])" in export_text(fsz, "scipy", (0.5, 7.0))
    with pytest.raises(ValueError, match=r"improper|proper"):
        control.tf2ss(control.tf([1183.0, 0.0, -722.3], [1.0]))  # why the treatment is needed


def test_a_parallel_form_exports_as_a_block_diagonal_state_space() -> None:
    omega = 2 * np.pi * np.linspace(1.0, 1e5, 100)
    exact = gustavsen_ex2(omega)
    model = gustavsen_ex2_model()
    modal = state_space(model)
    assert modal.A.shape == (18, 18) and np.count_nonzero(modal.A) == 2 + 3 * 8
    np.testing.assert_allclose(modal.input_derivative_gains, [2e-5])
    assert np.linalg.norm(modal.freqresp(omega) - exact) / np.linalg.norm(exact) < 1e-13
    companion = state_space(TransferFunction(model.num, model.den))  # from the coefficients alone
    assert np.linalg.norm(companion.freqresp(omega) - exact) / np.linalg.norm(exact) > 1e-12


def test_a_proper_parallel_form_exports_to_control_and_matlab_as_its_state_space() -> None:
    """Gustavsen's ex2 without its s term: python-control and MATLAB get the block-diagonal
    realisation, exact to round-off, where a tf from num/den loses three digits more."""
    omega = 2 * np.pi * np.linspace(1.0, 1e5, 100)
    proper = TransferFunction.from_parallel(ParallelForm(gustavsen_ex2_model().parallel.sections, [0.2]))
    exact = proper.freqresp(omega)

    def error(response: np.ndarray) -> float:
        return float(np.linalg.norm(response - exact) / np.linalg.norm(exact))

    assert error(to_control(proper)(1j * omega)) < 1e-13
    assert error(control.tf(proper.num.tolist(), proper.den.tolist())(1j * omega)) > 1e-12
    namespace: dict = {}
    exec(export_text(proper, "control", (omega.min(), omega.max())), namespace)
    assert error(namespace["G"](1j * omega)) < 1e-13
    delayed = TransferFunction(proper.num, proper.den, 0.5, proper.parallel)
    matlab = export_text(delayed, "matlab", (omega.min(), omega.max()))
    assert matlab.endswith("G = ss(A, B, C, D, 'InputDelay', 0.5);\n")
    a_text = matlab.split("A = [")[1].split("];")[0]
    a_matrix = np.array([[float(v) for v in row.split()] for row in a_text.split(";")])
    np.testing.assert_array_equal(a_matrix, state_space(delayed).A)


def test_export_and_schema_commands(tmp_path: Path) -> None:
    result = runner.invoke(app, ["export", str(ROOT / "fitted_models" / "lox_Fsz.json"), "--format", "statespace"])
    assert result.exit_code == 0 and json.loads(result.stdout)["input_derivative_gains"][1] == pytest.approx(
        1186, rel=1e-3
    )
    schema = runner.invoke(app, ["schema"])
    assert schema.exit_code == 0 and json.loads(schema.stdout)["title"] == "ModelDocument"
    # a choice the command does not have is a usage error (exit 2), naming the flag and the choices
    bad = _ident("export", str(ROOT / "fitted_models" / "lox_Fsz.json"), "--format", "excel")
    assert bad.returncode == 2 and "'--format'" in bad.stderr
    assert "'excel' is not one of 'control', 'scipy', 'matlab', 'statespace'" in bad.stderr


def test_monte_carlo_is_reproducible_and_matches_the_requested_spread(tmp_path: Path) -> None:
    model = load_model(ROOT / "fitted_models" / "lox_Msy.json").transfer_function
    first = sample_models(model, 2000, 0.5, 0.7, seed=5)
    second = sample_models(model, 2000, 0.5, 0.7, seed=5)
    assert [s.delta for s in first] == [s.delta for s in second]
    deltas = np.array([s.delta for s in first])
    taus = np.array([s.tau_s for s in first])
    n = deltas.size
    # the sample standard deviation of n normal draws has a relative standard error of 1/sqrt(2(n-1))
    assert deltas.std(ddof=1) == pytest.approx(0.5 / 3, rel=3 / np.sqrt(2 * (n - 1)))
    assert taus.std(ddof=1) == pytest.approx(0.7 / 3, rel=3 / np.sqrt(2 * (n - 1)))
    assert abs(deltas.mean()) < 3 * (0.5 / 3) / np.sqrt(n)
    late = next(s for s in first if s.tau_s > 0)
    early = next(s for s in first if s.tau_s < 0)
    assert late.applies_to == "sloshing" and late.model.delay_s == pytest.approx(model.delay_s + late.tau_s)
    assert early.applies_to == "compensation" and early.model.delay_s == model.delay_s
    np.testing.assert_allclose(late.model.num, (1 + late.delta) * model.num)
    out = tmp_path / "set.json"
    args = ["sample", str(ROOT / "fitted_models" / "lox_Msy.json"), "--n", "50", "--seed", "3", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    record = json.loads(out.read_text())
    assert record["n"] == 50 and record["samples"][0]["applies_to"] in ("sloshing", "compensation")


def test_damping_sign_on_an_analytic_case() -> None:
    """A moment k·q (G = k s, k > 0) is in phase with pitch rate: M_q,eq = +k, destabilising."""
    from ident.analysis.resultant import Resultant

    omega = np.geomspace(1.0, 3.0, 20)
    for k, destabilising in ((500.0, True), (-500.0, False)):
        moment = Resultant("pitch", omega, TransferFunction([k, 0.0]).freqresp(omega), {})
        np.testing.assert_allclose(moment.damping, k)
        assert bool(destabilising_bands(omega, moment.damping)) is destabilising


def test_lever_arm_sign_a_downward_force_forward_pitches_the_nose_down(tmp_path: Path) -> None:
    vehicle = load_vehicle(VEHICLE)
    models = load_models(ROOT / "fitted_models" / "paper")
    omega = np.array([2.09])
    total = resultant_response(vehicle, models, "pitch", omega)
    lox = vehicle.tanks["lox"].position_m[0]
    parts = models["lox", "Msy"].freqresp(omega) - lox * models["lox", "Fsz"].freqresp(omega)
    np.testing.assert_allclose(total.contributions["lox"], parts, rtol=1e-12)
    assert lox > 0 and vehicle.tanks["kerosene"].position_m[0] < 0


def test_destabilising_band_of_the_paper_models() -> None:
    """The paper: adverse over 1–3.5 rad/s, strongest near 1.5 and above 2.5 rad/s. With the assumed
    tank positions the paper's own Table 2 models are adverse only above about 3 rad/s."""
    from scipy.optimize import brentq

    vehicle = load_vehicle(VEHICLE)
    models = load_models(ROOT / "fitted_models" / "paper")

    def damping_by_hand(w: float) -> float:
        """Σ_k Msy_k − x_k Fsz_k (tanks on the x axis, parallel frames), Im/ω, from num/den/τ alone."""
        s, total = 1j * w, 0j
        for tank in ("lox", "kerosene"):
            x = vehicle.tanks[tank].position_m[0]
            for channel, factor in (("Msy", 1.0), ("Fsz", -x)):
                m = models[tank, channel]
                total += factor * np.exp(-m.delay_s * s) * np.polyval(m.num, s) / np.polyval(m.den, s)
        return total.imag / w

    omega = np.geomspace(1.0, 3.5, 400)
    moment = resultant_response(vehicle, models, "pitch", omega)
    bands = destabilising_bands(omega, moment.damping)
    onset = brentq(damping_by_hand, 2.0, 3.4)  # one sign change in the band: negative below, positive above
    assert damping_by_hand(1.5) < 0 < damping_by_hand(3.45)
    assert len(bands) == 1 and bands[0][0] == pytest.approx(onset, abs=0.01) and bands[0][1] == pytest.approx(3.5)
    modes = [1.35, 2.55, 3.3]
    ssf, table = susceptible_frequency(moment, modes)
    adverse = [w for w in modes if damping_by_hand(w) > 0]
    assert adverse == [3.3] and ssf == 3.3 and len(table) == 3


def test_resultant_and_fsc_commands(tmp_path: Path) -> None:
    out = tmp_path / "resultant.json"
    result = runner.invoke(app, ["resultant", "--vehicle", str(VEHICLE), "--modes", "2.55,1.35", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "sloshing-susceptible frequency (SSF)" in result.stdout
    record = json.loads(out.read_text())
    assert record["rational_fit"]["stable"] and "assumed" in record["vehicle"]["assumptions"]
    fsc = runner.invoke(app, ["fsc", "--tank", "lox", "--channel", "Msy", "--points", "1.57,2.09,2.51",
                              "--out-dir", str(tmp_path / "fsc")])  # fmt: skip
    assert fsc.exit_code == 0, fsc.output
    document = load_model(tmp_path / "fsc" / "lox_Msy.json")
    assert document.fit.method == "fsc" and document.fit.num_order <= 2 and document.fit.den_order <= 2
    assert document.fit.settings.in_band_rel_err < 0.05
    assert document.fit.settings.out_of_band_max_rel_dev is not None
    # 3 points and 3 or more parameters: the in-band error checks little, so it is scored where it did not fit
    assert document.fit.settings.interpolates and "checks little" in fsc.stdout
    assert document.fit.settings.unseen_rel_err > 10 * document.fit.settings.in_band_rel_err
    ms = runner.invoke(app, ["fsc", "--resultant", "pitch", "--vehicle", str(VEHICLE), "--band", "1.5:3",
                             "--out-dir", str(tmp_path / "fsc")])  # fmt: skip
    assert ms.exit_code == 0, ms.output
    resultant_fsc = load_model(tmp_path / "fsc" / "vehicle_G_Ms.json")
    assert resultant_fsc.transfer_function.is_stable()
    assert 0 < resultant_fsc.fit.settings.unseen_rel_err < 1  # against the CFD means' resultant


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("name: x\nassumptions: a\nframe: 'body: x forward, y right, z down; origin at the CG'\ntanks: {}\n",
         "field tanks"),
        ("name: x\nassumptions: a\nframe: 'body: x forward, y right, z down; origin at the CG'\nlength_unit: ft\n"
         "tanks: {lox: {position_m: [1, 0, 0]}}\n", "field length_unit"),
        ("name: x\nassumptions: a\nframe: 'body: x forward, y right, z down; origin at the CG'\n"
         "tanks: {lox: {position_m: [1, 0]}}\n", "field tanks.lox.position_m"),
        ("tanks: [unclosed\n", "not valid YAML/JSON"),
    ],
)  # fmt: skip
def test_bad_vehicle_files(tmp_path: Path, content: str, fragment: str) -> None:
    path = tmp_path / "vehicle.yaml"
    path.write_text(content)
    with pytest.raises(DataError, match=fragment):
        load_vehicle(path)


def test_a_tank_with_no_model_or_a_unit_error_is_refused(tmp_path: Path) -> None:
    vehicle = load_vehicle(VEHICLE)
    models = load_models(ROOT / "fitted_models")
    missing = {k: v for k, v in models.items() if k != ("kerosene", "Fsz")}
    with pytest.raises(ModelSpecError, match="tank 'kerosene' of the vehicle has no model for Fsz"):
        resultant_response(vehicle, missing, "pitch", OMEGA)
    wrong = dict(models)
    wrong["lox", "Msy"] = models["lox", "Fsz"]  # a force where a moment belongs
    with pytest.raises(ModelSpecError, match="lox/Msy: expected N\\*m per rad"):
        resultant_response(vehicle, wrong, "pitch", OMEGA)
    result = runner.invoke(app, ["resultant", "--vehicle", str(tmp_path / "none.yaml")])
    assert result.exit_code == 1 and "none.yaml: no such file" in result.stderr


def _ident(*args: str) -> subprocess.CompletedProcess:
    """The command as a user runs it (its usage errors on one line, not in typer's test box)."""
    return subprocess.run([sys.executable, "-m", "ident", *args], capture_output=True, text=True, cwd=ROOT)


def test_an_axis_that_is_not_pitch_or_roll_is_a_usage_error() -> None:
    result = _ident("resultant", "--vehicle", str(VEHICLE), "--axis", "yaw")
    assert result.returncode == 2 and "'--axis'" in result.stderr
    assert "'yaw' is not one of 'pitch', 'roll'" in result.stderr


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["resultant", "--vehicle", str(VEHICLE), "--modes", "abc"], "--modes must be comma-separated"),
        (["fsc", "--tank", "lox", "--channel", "Msy", "--points", "1.57"], "--points needs 2 or more"),
        (["fsc", "--tank", "lox", "--channel", "Msy", "--band", "3:2"], "--band needs 0 < LOW < HIGH"),
        (["fsc", "--tank", "lox", "--channel", "Msy", "--points", "1.6,2.0"], "the data have no frequency 1.6"),
        (["fsc", "--tank", "lox", "--channel", "Msy"], "give either --points or --band"),
        (["sample", str(ROOT / "fitted_models" / "lox_Msy.json"), "--amplitude-3sigma", "-1"], "3σ values"),
    ],
)
def test_bad_downstream_options(args: list[str], fragment: str, tmp_path: Path) -> None:
    result = runner.invoke(app, [*args, *(["--out-dir", str(tmp_path)] if args[0] == "fsc" else [])])
    assert result.exit_code == 1, result.output
    assert fragment in result.stderr and "Traceback" not in result.output


def test_resultant_and_model_set_records_follow_their_published_schemas(tmp_path: Path) -> None:
    from pydantic import ValidationError

    from ident.analysis.records import ModelSet, ResultantRecord, checked

    out = tmp_path / "r.json"
    assert (
        runner.invoke(app, ["resultant", "--vehicle", str(VEHICLE), "--modes", "2.55", "--out", str(out)]).exit_code
        == 0
    )
    record = json.loads(out.read_text())
    assert checked(ResultantRecord, record) == record
    with pytest.raises(ValidationError):
        ResultantRecord.model_validate({**record, "colour": "blue"})
    sample = runner.invoke(app, ["sample", str(ROOT / "fitted_models" / "lox_Msy.json"), "--n", "4"])
    assert checked(ModelSet, json.loads(sample.stdout)) == json.loads(sample.stdout)
    for kind, title in (("resultant", "ResultantRecord"), ("model-set", "ModelSet")):
        schema = json.loads(runner.invoke(app, ["schema", "--kind", kind]).stdout)
        assert schema["title"] == title and schema["additionalProperties"] is False
