"""What the data resolve: the phase grid of Appendix B, the sign of the sloshing damping at each
data frequency, and FSC models kept inside the data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.data.resolution import imaginary_part_interval, phase_step_deg
from ident.models import load_model
from ident.source import DataSource

from .conftest import ROOT

runner = CliRunner()
VEHICLE = str(ROOT / "cfd_data" / "example_vehicle.yaml")


def test_appendix_b_phases_lie_on_an_11_25_degree_grid(shipped_source: DataSource) -> None:
    """192 of its 198 phases are multiples of 11.25° (1/32 period), the other 6 of 5.625°."""
    phases = shipped_source.table["output_phase_deg"].to_numpy()
    assert phase_step_deg(phases) == 11.25
    on_grid = np.abs(phases / 11.25 - np.round(phases / 11.25)) * 11.25 <= 0.0051
    assert on_grid.sum() == 192
    jittered = phases + np.random.default_rng(0).uniform(-3, 3, phases.size)
    assert phase_step_deg(jittered) is None


def test_the_interval_of_an_imaginary_part_is_the_worst_case_by_hand() -> None:
    """Im(2·e^{j0}) with ±10°: ±2 sin 10°; Im(e^{j80°}) with ±20° reaches 1 at 90°."""
    half = np.deg2rad(10.0)
    assert imaginary_part_interval([(2.0, 1.0 + 0j)], half) == pytest.approx((-2 * np.sin(half), 2 * np.sin(half)))
    low, high = imaginary_part_interval([(1.0, np.exp(1j * np.deg2rad(80.0)))], np.deg2rad(20.0))
    assert (low, high) == pytest.approx((np.sin(np.deg2rad(60.0)), 1.0))


def test_resultant_says_which_damping_signs_the_data_resolve(tmp_path: Path) -> None:
    """The issue's hand calculation: with ±5.6° in phase M_q,eq lies in [−1.5e3, +1.0e3] at 2.51
    and [−1.4e3, +1.4e3] at 3.14 rad/s (not resolved); 1.05–2.09 rad/s are stabilising."""
    out = tmp_path / "resultant.json"
    result = runner.invoke(app, ["resultant", "--vehicle", VEHICLE, "--out", str(out)])
    assert result.exit_code == 0, result.output
    rows = {round(r["omega_rad_s"], 2): r for r in json.loads(out.read_text())["damping_check"]}
    for omega in (1.05, 1.26, 1.57, 2.09):
        assert rows[omega]["data_sign"] == "stabilising" and rows[omega]["damping_data_high"] < 0
    for omega, (low, high) in {2.51: (-1.5e3, 1.0e3), 3.14: (-1.4e3, 1.4e3)}.items():
        assert rows[omega]["data_sign"] == "not resolved by the data"
        assert rows[omega]["damping_data_low"] == pytest.approx(low, abs=0.05e3)
        assert rows[omega]["damping_data_high"] == pytest.approx(high, abs=0.05e3)
    assert "not resolved by the data [-1.48e+03, +978]" in result.output
    assert "(not resolved by the data: at 3.14 rad/s" in result.output  # the model's band is no finding


def test_roll_damping_names_the_vehicle_file_assumption_behind_it() -> None:
    result = runner.invoke(app, ["resultant", "--vehicle", VEHICLE, "--axis", "roll"])
    assert result.exit_code == 0, result.output
    assert "assumption: lox/Fsy adds nothing to G_Ls" in result.output
    assert "zero at every data frequency only because of those zero offsets" in result.output


def test_fsc_past_the_data_is_refused_and_allowed_only_with_a_warning(tmp_path: Path) -> None:
    args = ["fsc", "--resultant", "pitch", "--vehicle", VEHICLE, "--band", "2:8", "--out-dir", str(tmp_path)]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 1 and refused.output.count("\n") == 1
    assert "outside the data (1.05–3.14 rad/s)" in refused.output and not any(tmp_path.iterdir())
    allowed = runner.invoke(app, [*args, "--allow-extrapolation"])
    assert allowed.exit_code == 0 and "warning: FSC points at" in allowed.output
    poles = load_model(tmp_path / "vehicle_G_Ms.json").poles
    assert poles.size == 0 or np.min(-poles.real / np.abs(poles)) >= 0.01


def test_no_fsc_model_has_a_pole_damped_below_one_percent() -> None:
    """Points of a nearly undamped mode (ζ = 0.001 at 3 rad/s): the exact fit has that pole, and
    it is not taken."""
    from ident.analysis.fsc import MIN_POLE_DAMPING, fit_fsc
    from ident.models.transfer_function import TransferFunction

    omega = np.array([1.5, 2.0, 2.5, 3.5])
    truth = TransferFunction([9.0], [1.0, 2 * 0.001 * 3.0, 9.0])
    fit = fit_fsc(omega, truth.freqresp(omega), allow_delay=False)
    poles = fit.result.model.poles
    assert poles.size == 0 or np.min(-poles.real / np.abs(poles)) >= MIN_POLE_DAMPING
