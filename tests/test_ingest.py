"""CFD histories to harmonic rows: readers, extraction accuracy, quality warnings, the command."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.data import load_harmonic_csv
from ident.data.extraction import extract_harmonic
from ident.data.synthetic import simulate_history
from ident.data.timeseries import History, join_segments, read_history
from ident.errors import DataError
from ident.models.transfer_function import TransferFunction

from .conftest import TEST_DATA
from .data.make_cfd_samples import SAMPLES

runner = CliRunner()
OMEGA, AMPLITUDE = SAMPLES["omega"], SAMPLES["amplitude_deg"]


def _expected(model: TransferFunction, scale: float = 1.0) -> tuple[float, float]:
    g = model.freqresp([OMEGA])[0]
    return scale * np.deg2rad(AMPLITUDE) * abs(g), float(np.degrees(np.angle(g)))


def _assert_recovered(amplitude: float, phase: float, model: TransferFunction, scale: float = 1.0) -> None:
    true_amplitude, true_phase = _expected(model, scale)
    assert amplitude == pytest.approx(true_amplitude, rel=0.005)
    assert abs((phase - true_phase + 180) % 360 - 180) < 0.5


CASES = [
    ("starccm", [TEST_DATA / "starccm_monitors.csv"], "Fz Monitor", "force", 1.0),
    ("starccm", [TEST_DATA / "starccm_monitors.csv"], "My Monitor: Moment (N-m)", "moment", 1.0),
    ("openfoam", [TEST_DATA / "openfoam" / "postProcessing" / "forces"], "force.total_z", "force", 1.0),
    ("openfoam", [TEST_DATA / "openfoam" / "postProcessing" / "forces"], "moment.total_y", "moment", 1.0),
    ("openfoam", [TEST_DATA / "openfoam" / "postProcessing" / "forces"], "force.pressure_z", "force", 0.9),
    ("openfoam", [TEST_DATA / "openfoam_forces.dat"], "force.total_z", "force", 1.0),
    ("openfoam", [TEST_DATA / "openfoam_forces.dat"], "moment.viscous_y", "moment", 0.1),
    ("csv", [TEST_DATA / "generic.csv"], "Fz", "force", 1.0),
]


@pytest.mark.parametrize(("file_format", "files", "column", "kind", "scale"), CASES)
def test_every_format_recovers_amplitude_and_phase(file_format, files, column, kind, scale) -> None:
    """Within 0.5 % and 0.5° of the known system, including the restarted OpenFOAM run."""
    history = read_history(files, file_format, column)
    estimate = extract_harmonic(history.time, history.value, OMEGA)
    _assert_recovered(estimate.amplitude, estimate.phase_deg, SAMPLES[kind], scale)
    assert estimate.warnings == ()


def test_restart_segments_are_joined_with_the_restart_winning() -> None:
    folder = TEST_DATA / "openfoam" / "postProcessing" / "forces"
    joined = read_history([folder], "openfoam", "force.total_z")
    first = read_history([folder / "0" / "force.dat"], "openfoam", "force.total_z")
    second = read_history([folder / "12.5" / "force.dat"], "openfoam", "force.total_z")
    assert np.all(np.diff(joined.time) > 0)
    assert joined.time.size == np.sum(first.time < second.time[0]) + second.time.size
    np.testing.assert_array_equal(joined.value[-second.time.size :], second.value)
    # the same two files given one by one, in either order
    again = read_history([folder / "12.5" / "force.dat", folder / "0" / "force.dat"], "openfoam", "force.total_z")
    np.testing.assert_array_equal(again.value, joined.value)


def test_mean_is_reported_and_removed() -> None:
    history = read_history([TEST_DATA / "generic.csv"], "csv", "Fz")
    estimate = extract_harmonic(history.time, history.value, OMEGA)
    assert estimate.mean == pytest.approx(55.0, abs=0.01 * estimate.amplitude)


def test_phase_is_relative_to_the_motion_time_origin() -> None:
    model = SAMPLES["force"]
    t, _, f = simulate_history(model, AMPLITUDE, OMEGA, 40.0, time_origin_s=0.7, seed=3)
    estimate = extract_harmonic(t, f, OMEGA, time_origin=0.7)
    _assert_recovered(estimate.amplitude, estimate.phase_deg, model)


def test_a_growing_history_is_flagged_as_not_periodic() -> None:
    t, _, f = simulate_history(SAMPLES["moment"], AMPLITUDE, OMEGA, 30.0, growth_tau_s=15.0, seed=4)
    warnings = extract_harmonic(t, f, OMEGA).warnings
    assert any("not yet periodic" in w for w in warnings), warnings


def test_a_coarse_time_step_is_flagged() -> None:
    t, _, f = simulate_history(SAMPLES["force"], AMPLITUDE, OMEGA, 40.0, samples_per_period=9, adaptive=False, seed=5)
    warnings = extract_harmonic(t, f, OMEGA).warnings
    assert any("time step too coarse" in w for w in warnings), warnings


def test_strong_harmonics_are_flagged_and_reported() -> None:
    t, _, f = simulate_history(SAMPLES["force"], AMPLITUDE, OMEGA, 40.0, harmonics=(0.2, 0.1), seed=6)
    estimate = extract_harmonic(t, f, OMEGA, harmonics=3)
    assert any("THD" in w for w in estimate.warnings)
    assert [k for k, _, _ in estimate.harmonics] == [2, 3]
    assert estimate.harmonics[0][1] == pytest.approx(0.2 * _expected(SAMPLES["force"])[0], rel=0.02)


def test_too_few_periods_is_an_error() -> None:
    t, _, f = simulate_history(SAMPLES["force"], AMPLITUDE, OMEGA, 2.5, seed=7)
    with pytest.raises(DataError, match="too few periods"):
        extract_harmonic(t, f, OMEGA)


def _ingest(out: Path, *extra: str, files: list[Path] | None = None, column: str = "Fz"):
    args = [
        "ingest", *map(str, files or [TEST_DATA / "generic.csv"]), "--format", "csv", "--column", column,
        "--tank", "lox", "--channel", "Fsz", "--omega-rad-s", str(OMEGA), "--out", str(out), "--unit", "N", *extra,
    ]  # fmt: skip
    return runner.invoke(app, args)


def test_ingest_appends_rows_and_refuses_duplicates(tmp_path: Path) -> None:
    out = tmp_path / "harmonic.csv"
    result = _ingest(out, "--amplitude-deg", "10")
    assert result.exit_code == 0, result.output
    assert re.search(r"mean \(stationary part, removed\) \S+ N\n", result.stdout)  # with its unit
    rows = load_harmonic_csv(out)
    assert len(rows) == 1 and rows.source_table[0].startswith("generic.csv@")
    _assert_recovered(rows.output_amplitude[0], rows.output_phase_deg[0], SAMPLES["force"])
    before = out.read_bytes()
    again = _ingest(out, "--amplitude-deg", "10")
    assert again.exit_code == 1 and "already has a row" in again.stderr and "--replace" in again.stderr
    assert out.read_bytes() == before
    other = _ingest(out, "--amplitude-deg", "20")
    assert other.exit_code == 0 and len(load_harmonic_csv(out)) == 2
    replaced = _ingest(out, "--amplitude-deg", "10", "--replace")
    assert replaced.exit_code == 0 and len(load_harmonic_csv(out)) == 2


def test_motion_read_from_a_column(tmp_path: Path) -> None:
    out = tmp_path / "h.csv"
    result = _ingest(out, "--motion-column", "theta_deg")
    assert result.exit_code == 0, result.output
    rows = load_harmonic_csv(out)
    assert rows.input_amplitude_deg[0] == pytest.approx(AMPLITUDE, rel=1e-3)
    _assert_recovered(rows.output_amplitude[0], rows.output_phase_deg[0], SAMPLES["force"])


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("time,Fx\n0,1\n1,2\n", "no column 'Fz'"),
        ("time,Fz\n0,1\n0.5,oops\n1,2\n", "line 3, column 'Fz': 'oops' is not a number"),
        ("time,Fz\n0,1\n1,2\n0.5,3\n", "sample 3: time 0.5 does not increase"),
        ("time,Fz\n0,1\n1,2\n2,3\n", "too few periods"),
    ],
)
def test_bad_histories_fail_cleanly_and_write_nothing(tmp_path: Path, content: str, fragment: str) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    out = tmp_path / "h.csv"
    result = _ingest(out, "--amplitude-deg", "10", files=[bad])
    assert result.exit_code == 1
    assert fragment in result.stderr and "Traceback" not in result.output
    assert not out.exists()


def test_unparseable_openfoam_line(tmp_path: Path) -> None:
    bad = tmp_path / "force.dat"
    source = (TEST_DATA / "openfoam" / "postProcessing" / "forces" / "0" / "force.dat").read_text().splitlines()
    source[10] = source[10].replace("\t", "\tx", 1)
    bad.write_text("\n".join(source) + "\n")
    with pytest.raises(DataError, match=r"force.dat, line 11: cannot read"):
        read_history([bad], "openfoam", "total_z")


def test_join_lets_the_later_segment_win_where_segments_overlap() -> None:
    a = History(np.array([0.0, 1.0, 2.0]), np.zeros(3), "a")
    b = History(np.array([1.5, 2.5]), np.ones(2), "b")
    joined = join_segments([a, b])
    np.testing.assert_array_equal(joined.time, [0.0, 1.0, 1.5, 2.5])


def test_end_to_end_files_to_ingest_to_fit(tmp_path: Path) -> None:
    """Histories of a known system at 8 frequencies × 3 amplitudes → ingest → fit → the system."""
    true = TransferFunction([300.0, 2000.0], [1.0, 0.6, 9.0], 0.3)
    out = tmp_path / "harmonic.csv"
    for k, omega in enumerate(np.geomspace(0.8, 6.0, 8)):
        for amplitude in (5.0, 10.0, 20.0):
            t, _, f = simulate_history(true, amplitude, omega, 14 * 2 * np.pi / omega, seed=k, offset=12.0)
            path = tmp_path / f"run_{k}_{amplitude:g}.csv"
            np.savetxt(path, np.column_stack([t, f]), delimiter=",", header="time,Fz", comments="")
            args = [
                "ingest", str(path), "--format", "csv", "--column", "Fz", "--tank", "sim", "--channel", "Fz",
                "--omega-rad-s", f"{omega:.6f}", "--amplitude-deg", str(amplitude), "--unit", "N", "--out", str(out),
            ]  # fmt: skip
            assert runner.invoke(app, args).exit_code == 0
    assert len(load_harmonic_csv(out)) == 24
    fit_args = ["fit", "--data", str(out), "--tank", "sim", "--channel", "Fz", "--num-order", "1", "--den-order", "2"]
    fit = runner.invoke(app, [*fit_args, "--delay", "auto", "--out-dir", str(tmp_path / "models")])
    assert fit.exit_code == 0, fit.output
    document = json.loads((tmp_path / "models" / "sim_Fz.json").read_text())
    model = TransferFunction(document["num"], document["den"], document["delay_s"])
    for pole in true.poles:
        assert np.min(np.abs(model.poles - pole)) / abs(pole) < 0.02
    assert abs(model.delay_s - 0.3) < 0.02
