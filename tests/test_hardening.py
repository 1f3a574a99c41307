"""Nothing lost, nothing silently wrong, no tracebacks: the failure classes of issue #13.

Each test here failed on the code before the fix it names.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ident._files import write_text_atomic
from ident.data import complex_response, load_harmonic_csv
from ident.data.synthetic import simulate_history, write_starccm_csv
from ident.data.timeseries import History, join_segments, read_history
from ident.errors import DataError
from ident.ingest import Motion, harmonic_rows
from ident.models.transfer_function import TransferFunction

from .conftest import ROOT, SHIPPED_DATA, TEST_DATA

FSZ = TransferFunction([1183.0, 0.0, -722.3])


def _ident(*args: str, cwd: Path = ROOT, **options) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ident", *args], capture_output=True, text=True, cwd=cwd, timeout=300, **options
    )


def _one_error_line(result: subprocess.CompletedProcess) -> None:
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    assert sum(line.startswith("error: ") for line in result.stderr.splitlines()) == 1, result.stderr


# --- readers: truncated files, units, gaps ---------------------------------------------------


@pytest.mark.parametrize(
    ("source", "file_format", "column"),
    [
        (TEST_DATA / "starccm_monitors.csv", "starccm", "Fz Monitor"),
        (TEST_DATA / "generic.csv", "csv", "Fz"),
        (TEST_DATA / "openfoam" / "postProcessing" / "forces" / "12.5" / "force.dat", "openfoam", "force.total_z"),
        (TEST_DATA / "openfoam_forces.dat", "openfoam", "force.total_z"),
    ],
)
def test_a_history_cut_mid_line_is_refused(tmp_path: Path, source: Path, file_format: str, column: str) -> None:
    """A run still writing ends without a line end; its last number may be cut and still parse."""
    text = source.read_text()
    cut = text.rindex("\n", 0, len(text) - 1) + 12  # a dozen characters into the last line
    spoiled = tmp_path / source.name
    spoiled.write_text(text[:cut])
    with pytest.raises(DataError, match="the last line is truncated") as caught:
        read_history([spoiled], file_format, column)
    assert f"line {text[:cut].count(chr(10)) + 1}" in str(caught.value)


def _star_segment(path: Path, t: np.ndarray, f: np.ndarray, unit: str) -> Path:
    write_starccm_csv(str(path), t, {f"Fz Monitor: Force ({unit})": f})
    return path


def test_restart_segments_in_kn_are_converted_and_unknown_units_refused(tmp_path: Path) -> None:
    t, _, f = simulate_history(FSZ, 10.0, 2.09, 40.0, seed=2)
    first, second = t < 14.0, t >= 12.5
    in_newtons = _star_segment(tmp_path / "b.csv", t[second], f[second], "N")
    in_kilonewtons = _star_segment(tmp_path / "a.csv", t[first], f[first] / 1000.0, "kN")
    joined = read_history([in_kilonewtons, in_newtons], "starccm", "Fz Monitor")
    assert joined.unit == "N"
    np.testing.assert_allclose(joined.value, f, rtol=1e-8)
    in_pounds = _star_segment(tmp_path / "c.csv", t[first], f[first] / 4.448, "lbf")
    with pytest.raises(DataError, match="different units"):
        read_history([in_pounds, in_newtons], "starccm", "Fz Monitor")


def test_a_gap_between_restart_segments_is_an_error_not_a_singular_matrix() -> None:
    a = History(np.linspace(0.0, 10.0, 101), np.zeros(101), "a.dat")
    b = History(np.linspace(20.0, 30.0, 101), np.zeros(101), "b.dat")
    with pytest.raises(DataError, match=r"b\.dat: starts at t = 20 s, 10 s after a\.dat ends"):
        join_segments([a, b])


def test_a_restart_that_ends_before_the_segment_it_replaces_warns(tmp_path: Path) -> None:
    """Issue #24: a restart cut short silently dropped the earlier segment's later periods."""
    t, _, f = simulate_history(FSZ, 10.0, 2.09, 40.0, seed=3)
    first, restart = t < 40.0, (t >= 12.5) & (t < 25.0)
    segments = [_star_segment(tmp_path / "a.csv", t[first], f[first], "N"),
                _star_segment(tmp_path / "b.csv", t[restart], f[restart], "N")]  # fmt: skip
    rows = harmonic_rows(segments, "starccm", {"Fsz": "Fz Monitor"}, "lox", "pitch", Motion(2.09, 10.0))
    (warning,) = [w for w in rows[0].estimate.warnings if "restart" in w]
    assert "b.csv: the restart ends at t = 24.9" in warning and "truncated restart segment" in warning
    whole = harmonic_rows(segments[:1], "starccm", {"Fsz": "Fz Monitor"}, "lox", "pitch", Motion(2.09, 10.0))
    assert not [w for w in whole[0].estimate.warnings if "restart" in w or "level" in w]


@pytest.mark.parametrize("factor", [1e3, 1e-3, 9.81])
def test_a_quantity_that_switches_within_a_run_warns(tmp_path: Path, factor: float) -> None:
    """A STAR-CCM+ monitor re-pointed mid-run (×1000: kN → N; ×9.81: kgf → N) was accepted silently."""
    t, _, f = simulate_history(FSZ, 10.0, 2.09, 60.0, seed=4)
    f = np.where(t > 33.0, f * factor, f)
    run = _star_segment(tmp_path / "run.csv", t, f, "N")
    (row,) = harmonic_rows([run], "starccm", {"Fsz": "Fz Monitor"}, "lox", "pitch", Motion(2.09, 10.0))
    (warning,) = [w for w in row.estimate.warnings if "level steps" in w]
    assert "switches within the run" in warning
    assert abs(row.estimate.level_step_at_s - 33.0) < 2 * np.pi / 2.09
    assert row.estimate.level_step == pytest.approx(max(factor, 1 / factor), rel=0.05)


def test_a_later_restart_segment_of_another_quantity_warns(tmp_path: Path) -> None:
    """OpenFOAM: the restart folder's force.dat holds a moment (N·m ≈ 6.4 m × N): the join is a step."""
    source = TEST_DATA / "openfoam" / "postProcessing" / "forces"
    run = tmp_path / "forces"
    shutil.copytree(source, run)
    later = run / "12.5" / "force.dat"
    lines = later.read_text().splitlines()
    scaled = [line if line.startswith("#") else " ".join(
        [line.split()[0], *(f"{6.4 * float(x):.9g}" for x in line.split()[1:])]) for line in lines]  # fmt: skip
    later.write_text("\n".join(scaled) + "\n")
    motion = Motion(2.09, 10.0)  # the samples' ω and A: tests/data/make_cfd_samples.py
    (row,) = harmonic_rows([run], "openfoam", {"Fsz": "force.total_z"}, "lox", "pitch", motion,
                           {"Fsz": "N"})  # fmt: skip
    assert any("level steps" in w for w in row.estimate.warnings), row.estimate.warnings


# --- output: quoting, concurrent appends, temporary files --------------------------------------


def _history_csv(path: Path, omega: float = 2.09) -> Path:
    t, _, f = simulate_history(FSZ, 10.0, omega, 14 * 2 * np.pi / omega, seed=1)
    np.savetxt(path, np.column_stack([t, f]), delimiter=",", header="time,Fz", comments="")
    return path


def _ingest_args(history: Path, out: Path, tank: str = "lox", omega: float = 2.09) -> list[str]:
    return [
        "ingest", str(history), "--format", "csv", "--column", "Fz", "--tank", tank, "--channel", "Fsz",
        "--omega-rad-s", repr(omega), "--amplitude-deg", "10", "--unit", "N", "--out", str(out),
    ]  # fmt: skip


def test_names_with_commas_are_quoted_and_the_csv_still_loads(tmp_path: Path) -> None:
    history = _history_csv(tmp_path / "run 1, restart.csv")
    out = tmp_path / "h.csv"
    result = _ident(*_ingest_args(history, out, tank="lo,x"))
    assert result.returncode == 0, result.stderr
    rows = load_harmonic_csv(out)
    assert rows.tank[0] == "lo,x" and rows.source_table[0].startswith("run 1, restart.csv@")


def test_concurrent_ingests_into_one_file_lose_no_row(tmp_path: Path) -> None:
    """Eight processes append at once (distinct ω): all eight rows are there."""
    out = tmp_path / "h.csv"
    omegas = [1.0 + 0.25 * k for k in range(8)]
    histories = [_history_csv(tmp_path / f"run{k}.csv", omega) for k, omega in enumerate(omegas)]
    processes = [
        subprocess.Popen([sys.executable, "-m", "ident", *_ingest_args(h, out, omega=w)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for h, w in zip(histories, omegas, strict=True)
    ]  # fmt: skip
    assert [p.wait(timeout=300) for p in processes] == [0] * 8
    assert sorted(load_harmonic_csv(out).omega_rad_s) == omegas


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    orphan = tmp_path / f".index.html.{dead.pid}.abc123.tmp"  # what a SIGKILL mid-write leaves
    live = tmp_path / f".index.html.{os.getpid()}.def456.tmp"  # a writer still at work
    orphan.write_text("half")
    live.write_text("half")
    write_text_atomic(tmp_path / "index.html", "whole")
    assert not orphan.exists() and live.exists()
    assert (tmp_path / "index.html").read_text() == "whole"


def test_plot_onto_a_folder_or_under_a_file_is_one_error(tmp_path: Path) -> None:
    (tmp_path / "a_file").write_text("x")
    for target in (tmp_path, tmp_path / "a_file" / "msy.svg"):
        _one_error_line(_ident("plot", "--tank", "lox", "--channel", "Msy", "--out", str(target)))


def test_concurrent_plots_to_one_file_leave_one_good_file(tmp_path: Path) -> None:
    target = tmp_path / "msy.svg"
    args = [sys.executable, "-m", "ident", "plot", "--tank", "lox", "--channel", "Msy", "--out", str(target)]
    processes = [subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(4)]
    assert [p.wait(timeout=300) for p in processes] == [0] * 4
    assert target.read_text().rstrip().endswith("</svg>")
    assert [p.name for p in tmp_path.iterdir()] == ["msy.svg"]


# --- signals and usage errors -------------------------------------------------------------------


def _wait_for_workers(process: subprocess.Popen, timeout: float = 60.0) -> None:
    """Return once ``process`` has started a child process (its pool's first worker)."""
    children = Path(f"/proc/{process.pid}/task/{process.pid}/children")
    deadline = time.monotonic() + timeout
    while not children.read_text().split():
        assert process.poll() is None, "the command ended before it started a worker"
        assert time.monotonic() < deadline, "no worker started"
        time.sleep(0.01)


@pytest.mark.parametrize(("sent", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_fit_all_is_one_line_and_leaves_no_file(tmp_path: Path, sent: int, code: int) -> None:
    out = tmp_path / "models"
    process = subprocess.Popen(
        [sys.executable, "-m", "ident", "fit", "--all", "--out-dir", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    _wait_for_workers(process)  # the fits have started: the signal lands mid-run, not at start-up
    process.send_signal(sent)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == code, stderr
    assert "Traceback" not in stderr and stderr.strip().splitlines()[-1].startswith("error: ")
    assert not out.exists() or not any(p.name.endswith(".tmp") for p in out.iterdir())


@pytest.mark.parametrize(
    "args", [["frobnicate"], ["fit", "--bogus"], ["fit", "--jobs", "0"], ["schema", "--kind", "nonsense"]]
)
def test_a_usage_error_is_one_error_line(args: list[str]) -> None:
    _one_error_line(_ident(*args))


def test_importing_the_plots_leaves_the_users_matplotlib_backend_alone() -> None:
    code = "import matplotlib; matplotlib.use('svg'); import ident.report.plots; print(matplotlib.get_backend())"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "svg"


def test_progress_shows_on_a_terminal_and_never_in_a_pipe(tmp_path: Path) -> None:
    """One command through a terminal draws the bar; the same command into a pipe does not. The
    data are two quasi-static channels, which fit in milliseconds: the wiring is what is tested."""
    import pty

    rows = SHIPPED_DATA.read_text().splitlines()
    data = tmp_path / "quick.csv"
    data.write_text("\n".join([rows[0], *(r for r in rows[1:] if ",Fsz," in r or ",Msx," in r)]) + "\n")
    command = ["fit", "--all", "--poles", "independent", "--data", str(data)]
    controller, terminal = pty.openpty()
    process = subprocess.Popen(
        [sys.executable, "-m", "ident", *command, "--out-dir", str(tmp_path / "a")],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=terminal,
    )  # fmt: skip
    os.close(terminal)
    shown = b""
    while True:
        try:
            chunk = os.read(controller, 4096)
        except OSError:  # the terminal closed: the command ended
            break
        if not chunk:
            break
        shown += chunk
    process.wait(timeout=300)
    os.close(controller)
    assert process.returncode == 0 and b"fitting" in shown and b"\x1b[" in shown  # a drawn bar
    piped = _ident(*command, "--out-dir", str(tmp_path / "b"))
    assert piped.returncode == 0 and "fitting" in piped.stderr and "\x1b[" not in piped.stderr


def test_the_progress_bar_only_counts_when_stderr_is_not_a_terminal(monkeypatch) -> None:
    from ident.cli.progress import progress_bar

    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    with progress_bar("fitting", 3) as bar:
        for _ in range(3):
            bar.advance()
    assert bar.done == 3 and bar._progress is None


def test_a_failing_group_on_a_worker_is_one_error_line_and_no_worker_traceback(tmp_path: Path) -> None:
    """Two groups on two workers, one of them with too few frequencies: the parent stops the
    other worker, which must end quietly (it once printed the parent's SIGTERM handler's traceback)."""
    rows = SHIPPED_DATA.read_text().splitlines()
    few = [r for r in rows[1:] if r.startswith("lox,pitch") and (",1.57," in r or ",2.09," in r)]
    many = [r for r in rows[1:] if r.startswith("kerosene,pitch")]
    data = tmp_path / "data.csv"
    data.write_text("\n".join([rows[0], *many, *few]) + "\n")
    result = _ident("fit", "--all", "--jobs", "2", "--data", str(data), "--out-dir", str(tmp_path / "m"))
    _one_error_line(result)
    assert "lox/pitch has 2 frequencies (1.57, 2.09 rad/s)" in result.stderr and "needs at least 3" in result.stderr
    assert not (tmp_path / "m").exists()


def test_the_library_names_its_parameters_and_the_cli_its_flags() -> None:
    from ident.errors import ModelSpecError
    from ident.fit.delay import parse_delay
    from ident.fit.settings import FitSettings

    with pytest.raises(ModelSpecError) as caught:
        parse_delay("soon")
    assert str(caught.value).startswith("delay must be") and "--" not in str(caught.value)
    with pytest.raises(ModelSpecError) as caught:
        FitSettings(bootstrap=10, kind="shared")
    assert str(caught.value) == "bootstrap needs kind independent"
    result = _ident("fit", "--tank", "lox", "--channel", "Fsz", "--delay", "soon")
    _one_error_line(result)
    assert "error: --delay must be 'auto', 'none' or a number of seconds" in result.stderr


# --- plausibility, wording and one computation ----------------------------------------------


def test_a_record_sampled_coarser_than_the_period_is_an_error_not_a_singular_matrix() -> None:
    from ident.data.extraction import extract_harmonic

    t = np.arange(0.0, 200.0, 4.0)  # a period at 2.09 rad/s is 3.0 s
    with pytest.raises(DataError, match="at least 4 samples per period"):
        extract_harmonic(t, np.sin(2.09 * t), 2.09)


def test_phases_in_radians_are_warned_about(tmp_path: Path) -> None:
    """The rule on three tables (all radians, one amplitude in radians, none), then one command:
    the warning reaches the user's terminal."""
    from ident.data.harmonic import load_harmonic_csv, phase_unit_warnings

    table = load_harmonic_csv(SHIPPED_DATA).query("tank == 'lox' and motion == 'pitch' and channel == 'Fsx'")
    in_radians = table.assign(output_phase_deg=np.deg2rad(table["output_phase_deg"]))
    one = table.assign(output_phase_deg=table["output_phase_deg"].where(table["input_amplitude_deg"] != 10,
                                                                           in_radians["output_phase_deg"]))  # fmt: skip
    assert ["are they radians?" in w for w in phase_unit_warnings(in_radians)] == [True]
    assert ["radians among degrees?" in w for w in phase_unit_warnings(one)] == [True]
    assert phase_unit_warnings(table) == []

    path = tmp_path / "all.csv"
    rows = SHIPPED_DATA.read_text().splitlines()
    lines = [r.split(",") for r in rows[1:] if r.startswith("lox,pitch") and ",Fsx," in r]
    path.write_text(
        "\n".join([rows[0], *(",".join([*c[:6], f"{np.deg2rad(float(c[6])):.4f}", *c[7:]]) for c in lines)])
    )
    result = _ident("fit", "--tank", "lox", "--channel", "Fsx", "--poles", "independent", "--num-order", "2",
                    "--den-order", "2", "--data", str(path), "--out-dir", str(tmp_path / "m"))  # fmt: skip
    assert result.returncode == 0 and "are they radians?" in result.stderr, result.stderr


def test_two_models_of_one_channel_in_a_folder_are_refused_naming_both(tmp_path: Path) -> None:
    import shutil

    models = tmp_path / "models"
    shutil.copytree(ROOT / "fitted_models", models, ignore=shutil.ignore_patterns("paper"))
    shutil.copy(models / "lox_Msy.json", models / "lox_Msy (old copy).json")
    result = _ident("resultant", "--vehicle", "cfd_data/example_vehicle.yaml", "--models", str(models))
    _one_error_line(result)
    assert "lox_Msy (old copy).json" in result.stderr and "lox_Msy.json" in result.stderr


def test_a_vehicle_that_forgets_a_tank_with_models_is_refused(tmp_path: Path) -> None:
    text = (ROOT / "cfd_data" / "example_vehicle.yaml").read_text()
    start = text.index("  kerosene:")
    vehicle = tmp_path / "v.yaml"
    vehicle.write_text(text[:start])  # the tanks block ends the file: kerosene and what follows removed
    result = _ident("resultant", "--vehicle", str(vehicle))
    _one_error_line(result)
    assert "no position for tank(s) 'kerosene'" in result.stderr


def test_the_motion_column_gives_the_set_amplitude_not_its_round_off(tmp_path: Path) -> None:
    out = tmp_path / "h.csv"
    result = _ident("ingest", str(TEST_DATA / "generic.csv"), "--format", "csv", "--column", "Fz", "--tank", "lox",
                    "--channel", "Fsz", "--omega-rad-s", "2.09", "--motion-column", "theta_deg", "--unit", "N",
                    "--out", str(out))  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert load_harmonic_csv(out).input_amplitude_deg[0] == 10.0  # the fit of the sine gives 9.99999999…


def test_wording_of_gains_and_of_an_axis_without_adverse_damping(tmp_path: Path) -> None:
    gain = _ident("fit", "--tank", "lox", "--channel", "Msx", "--poles", "independent", "--out-dir", str(tmp_path))
    assert "R = undefined for a pure gain" in gain.stdout
    roll = _ident("resultant", "--vehicle", "cfd_data/example_vehicle.yaml", "--axis", "roll")
    assert roll.returncode == 0 and "none rad/s" not in roll.stdout and "no adverse damping peak" in roll.stdout


def test_the_report_and_resultant_find_the_same_destabilising_bands() -> None:
    from ident.analysis.commands import resultant_analysis, resultant_structure
    from ident.report.html import render_report
    from ident.source import load_source

    vehicle = ROOT / "cfd_data" / "example_vehicle.yaml"
    source = load_source(SHIPPED_DATA, name="cfd_data/appendix_b.csv")
    record = resultant_analysis(vehicle, ROOT / "fitted_models", "pitch", (0.8, 4.0), None,
                                resultant_structure(4, 4), source)  # fmt: skip
    page = render_report(source, ROOT / "fitted_models", vehicle)
    for low, high in record["destabilising_bands_in_data_rad_s"]:
        assert f"{low:.3g}" in page and f"{high:.3g}" in page


def test_the_uncertainty_flag_does_not_change_the_fit() -> None:
    from ident.fit import FitOptions, Structure, fit_rational
    from ident.source import load_source

    rows = load_source(SHIPPED_DATA).rows("lox", "Msy")
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    with_band = fit_rational(omega, g, Structure(2, 3, "auto"), FitOptions())
    without = fit_rational(omega, g, Structure(2, 3, "auto"), FitOptions(uncertainty=False))
    assert with_band.model == without.model and with_band.band is not None and without.band is None


@pytest.mark.parametrize(("stated", "factor"), [("N-m", 1.0), ("N.m", 1.0), ("N·m", 1.0), ("kN.m", 1e3), ("kN-m", 1e3)])
def test_the_ways_of_writing_newton_metres_are_read_and_converted(tmp_path: Path, stated: str, factor: float) -> None:
    t = np.linspace(0.0, 10.0, 101)
    path = tmp_path / "m.csv"
    write_starccm_csv(str(path), t, {f"My Monitor: Moment ({stated})": np.sin(t)})
    history = read_history([path], "starccm", "My Monitor")
    assert history.unit == "N*m"
    np.testing.assert_allclose(history.value, factor * np.sin(t), rtol=1e-8)


def test_resultant_refuses_to_check_models_against_data_they_were_not_fitted_on(tmp_path: Path) -> None:
    other = tmp_path / "other.csv"
    text = SHIPPED_DATA.read_text()
    assert "lox,pitch,5,1.05,Fsx,230," in text
    other.write_text(text.replace("lox,pitch,5,1.05,Fsx,230,", "lox,pitch,5,1.05,Fsx,231,", 1))
    result = _ident("resultant", "--vehicle", "cfd_data/example_vehicle.yaml", "--data", str(other))
    _one_error_line(result)
    assert (
        "was fitted on cfd_data/appendix_b.csv" in result.stderr and "--data the file it was fitted on" in result.stderr
    )
