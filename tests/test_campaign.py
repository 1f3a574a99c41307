"""``ident campaign``: a generated campaign of known systems, locally and on a Dask cluster."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ident.campaign import read_manifest
from ident.cli.main import app
from ident.data import load_harmonic_csv
from ident.data.synthetic import write_campaign
from ident.errors import DataError
from ident.models.transfer_function import TransferFunction

runner = CliRunner()
MODELS = {
    "Fsx": TransferFunction([50.0, 300.0], [1.0, 0.8, 4.0]),
    "Fsz": TransferFunction([1183.0, 0.0, -722.3]),  # the paper's LOX Fsz: improper
    "Msy": TransferFunction([7571.0, 1664.0, 5.256e4], [1.0, 3.062, 10.79, 13.71], 0.2),
}
OMEGAS, AMPLITUDES = [1.26, 2.09, 3.14], [10.0, 20.0]
TANKS = {"lox": "openfoam", "kerosene": "starccm"}  # OpenFOAM runs with a restart, STAR-CCM+ CSVs


@pytest.fixture(scope="module")
def campaign_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("campaign")
    write_campaign(folder, MODELS, OMEGAS, AMPLITUDES, TANKS)
    return folder


@pytest.fixture()
def campaign(campaign_folder: Path, tmp_path: Path) -> Path:
    """A private copy, so that a test may spoil a run."""
    shutil.copytree(campaign_folder, tmp_path / "c")
    return tmp_path / "c" / "manifest.csv"


def _campaign(manifest: Path, out: Path, *extra: str):
    return runner.invoke(app, ["campaign", str(manifest), "--out", str(out), *extra])


def test_every_row_of_a_generated_campaign_is_recovered(campaign: Path, tmp_path: Path) -> None:
    """12 runs × 3 channels, from known systems: each row within 0.5 % and 0.5°."""
    out = tmp_path / "harmonic.csv"
    result = _campaign(campaign, out, "--workers", "2")
    assert result.exit_code == 0, result.output
    rows = load_harmonic_csv(out)
    assert len(rows) == len(TANKS) * len(OMEGAS) * len(AMPLITUDES) * len(MODELS) == 36
    for row in rows.itertuples():
        g = MODELS[row.channel].freqresp([row.omega_rad_s])[0]
        assert row.output_amplitude == pytest.approx(np.deg2rad(row.input_amplitude_deg) * abs(g), rel=0.005)
        assert abs((row.output_phase_deg - np.degrees(np.angle(g)) + 180) % 360 - 180) < 0.5
        assert row.output_unit == ("N" if row.channel[0] == "F" else "N*m")
    keys = list(zip(rows.tank, rows.motion, rows.channel, rows.input_amplitude_deg, rows.omega_rad_s, strict=True))
    assert keys == sorted(keys)


def test_the_bytes_do_not_depend_on_the_workers(campaign: Path, tmp_path: Path) -> None:
    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    assert _campaign(campaign, one, "--workers", "1").exit_code == 0
    assert _campaign(campaign, two, "--workers", "2").exit_code == 0
    assert one.read_bytes() == two.read_bytes()


def test_a_dask_cluster_gives_the_same_rows(campaign: Path, tmp_path: Path) -> None:
    """A real dask.distributed cluster (two worker processes) started here, through --scheduler."""
    import distributed  # the test extra installs ident[dask]: missing, this test fails rather than skips

    local = tmp_path / "local.csv"
    assert _campaign(campaign, local, "--workers", "2").exit_code == 0
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        on_dask = tmp_path / "dask.csv"
        result = _campaign(campaign, on_dask, "--scheduler", cluster.scheduler_address)
        assert result.exit_code == 0, result.output
    finally:
        cluster.close()
    assert on_dask.read_bytes() == local.read_bytes()


def test_a_truncated_run_is_named_and_the_other_rows_are_written(campaign: Path, tmp_path: Path) -> None:
    spoiled = campaign.parent / "kerosene_run009.csv"
    text = spoiled.read_text()
    spoiled.write_text(text[: len(text) // 2 + 7])  # cut inside a line, as a run still writing leaves it
    out = tmp_path / "harmonic.csv"
    result = _campaign(campaign, out)
    assert result.exit_code == 1
    assert "kerosene_run009.csv" in result.stderr and "truncated" in result.stderr
    assert "Traceback" not in result.output
    assert len(load_harmonic_csv(out)) == 33  # 11 good runs × 3 channels


def test_a_rerun_of_an_unchanged_manifest_computes_nothing(campaign: Path, tmp_path: Path) -> None:
    out = tmp_path / "harmonic.csv"
    assert _campaign(campaign, out).exit_code == 0
    before = out.read_bytes()
    again = _campaign(campaign, out)
    assert again.exit_code == 0
    assert "0 run(s) extracted, 12 kept" in again.stdout
    assert out.read_bytes() == before
    # a run whose files changed is recomputed, and its rows are only replaced on --replace
    run = campaign.parent / "kerosene_run007.csv"
    run.write_text(run.read_text() + "\n")  # a trailing blank line: the same rows, other bytes
    changed = _campaign(campaign, out)
    assert changed.exit_code == 1 and "--replace" in changed.stderr and "kerosene_run007.csv" in changed.stderr
    assert out.read_bytes() == before
    replaced = _campaign(campaign, out, "--replace")
    assert replaced.exit_code == 0 and "12 run(s) extracted" in replaced.stdout


def test_adding_runs_computes_only_the_new_ones(campaign: Path, tmp_path: Path) -> None:
    lines = campaign.read_text().splitlines()
    campaign.write_text("\n".join(lines[:-2]) + "\n")
    out = tmp_path / "harmonic.csv"
    assert _campaign(campaign, out).exit_code == 0
    campaign.write_text("\n".join(lines) + "\n")
    result = _campaign(campaign, out)
    assert result.exit_code == 0 and "2 run(s) extracted, 10 kept" in result.stdout
    full = tmp_path / "full.csv"
    assert _campaign(campaign, full).exit_code == 0
    assert out.read_bytes() == full.read_bytes()


def test_an_openfoam_run_without_a_unit_is_an_error_naming_the_run(campaign: Path, tmp_path: Path) -> None:
    text = campaign.read_text().replace("openfoam,lox,pitch,10,1.26,N,N*m", "openfoam,lox,pitch,10,1.26,,N*m")
    campaign.write_text(text)
    result = _campaign(campaign, tmp_path / "h.csv")
    assert result.exit_code == 1
    assert "line 2" in result.stderr and "lox_run001" in result.stderr and "no unit" in result.stderr


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("run,format", "path,format"), "missing column(s) run"),
        (lambda t: t.replace("openfoam,lox,pitch,10,1.26", "openfoam,lox,pitch,10,-1.26", 1), "'omega_rad_s'"),
        (lambda t: t.replace("openfoam,lox,pitch,10,1.26", "openfoam,lox,pitch,nan,1.26", 1), "'amplitude_deg'"),
        (lambda t: t.replace("openfoam,lox", "fluent,lox", 1), "'format'"),
        (lambda t: t + t.splitlines()[1] + "\n", "gives the same row as line 2"),
        (lambda t: t.replace("openfoam,lox,pitch,10,1.26", "openfoam,lox,yawn,10,1.26", 1), "line 2, field 'motion'"),
        (lambda t: t.replace("openfoam,lox,pitch,10,1.26", "openfoam,lox,pitch,10,2e308", 1), "'omega_rad_s'"),
        (lambda t: t.replace("openfoam,lox,pitch,10,1.26", "openfoam,lox,pitch,10,1e7", 1), "'omega_rad_s'"),
        (lambda t: _with_column(t, "time_origin_s", "nan"), "line 2, field 'time_origin_s'"),
        (lambda t: _with_column(t, "time_origin_s", "1e308"), "line 2, field 'time_origin_s'"),
        (lambda t: _with_column(t, "transient_s", "inf"), "line 2, field 'transient_s'"),
    ],
)
def test_a_bad_manifest_is_one_error_naming_line_and_field(campaign: Path, edit, message: str) -> None:
    campaign.write_text(edit(campaign.read_text()))
    with pytest.raises(DataError, match=r"manifest\.csv") as caught:
        read_manifest(campaign)
    assert message in str(caught.value)


def _with_column(text: str, name: str, first_value: str) -> str:
    """The manifest with one more column, set on its first run only."""
    header, *rows = text.splitlines()
    cells = [f"{header},{name}", f"{rows[0]},{first_value}", *(f"{row}," for row in rows[1:])]
    return "\n".join(cells) + "\n"


def test_a_run_extracted_with_other_settings_is_not_kept(campaign: Path, tmp_path: Path) -> None:
    """The file hash alone would keep a run whose t0 changed: its rows would be silently stale."""
    out = tmp_path / "harmonic.csv"
    assert _campaign(campaign, out).exit_code == 0
    before = out.read_bytes()
    campaign.write_text(_with_column(campaign.read_text(), "time_origin_s", "0.25"))
    changed = _campaign(campaign, out)
    assert changed.exit_code == 1 and "from other files or settings" in changed.stderr
    assert "11 kept" in changed.stdout and out.read_bytes() == before
    replaced = _campaign(campaign, out, "--replace")
    assert replaced.exit_code == 0
    rows = load_harmonic_csv(out)
    shifted = rows[rows.source_table.str.endswith(";t0=0.25s")]
    assert len(shifted) == 3  # the first run's three channels, labelled with the setting
    again = _campaign(campaign, out)
    assert again.exit_code == 0 and "12 kept" in again.stdout


def test_quality_report_lists_every_row(campaign: Path, tmp_path: Path) -> None:
    result = _campaign(campaign, tmp_path / "h.csv", "--report", str(tmp_path / "quality"))
    assert result.exit_code == 0, result.output
    lines = (tmp_path / "quality" / "quality.csv").read_text().splitlines()
    assert lines[0].startswith("run,tank,motion,channel") and len(lines) == 37
    page = (tmp_path / "quality" / "index.html").read_text()
    assert page.count("<svg") == 6  # one overview per tank and channel
    assert page.count("<tr") == 37


def test_scheduler_without_dask_names_the_extra(campaign: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # what an install without the extra sees
    result = _campaign(campaign, tmp_path / "h.csv", "--scheduler", "tcp://127.0.0.1:1")
    assert result.exit_code == 1
    assert "pip install 'ident[dask]'" in result.stderr and "Traceback" not in result.output


def test_the_manifest_schema_is_published() -> None:
    result = runner.invoke(app, ["schema", "--kind", "manifest"])
    assert result.exit_code == 0
    schema = json.loads(result.stdout)
    assert set(schema["required"]) == {"run", "format", "tank", "motion", "amplitude_deg", "omega_rad_s"}
    assert schema["properties"]["format"]["enum"] == ["starccm", "openfoam", "csv"]


def test_the_shipped_sample_campaign_is_current_and_recovers_its_systems(tmp_path: Path) -> None:
    """cfd_data/sample_campaign is what its script writes, and campaign gets its systems back."""
    from cfd_data.sample_campaign.make_sample_campaign import HERE, SYSTEMS, main

    main(tmp_path)
    shipped = sorted(p.relative_to(HERE) for p in HERE.rglob("*") if p.is_file() and p.suffix in (".csv", ".dat"))
    fresh = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert shipped == fresh
    for name in shipped:
        assert (HERE / name).read_bytes() == (tmp_path / name).read_bytes(), f"{name} is stale: rerun the script"
    out = tmp_path / "rows.csv"
    assert _campaign(HERE / "manifest.csv", out).exit_code == 0
    for row in load_harmonic_csv(out).itertuples():
        g = SYSTEMS[row.channel].freqresp([row.omega_rad_s])[0]
        assert row.output_amplitude == pytest.approx(np.deg2rad(row.input_amplitude_deg) * abs(g), rel=0.005)
        assert abs((row.output_phase_deg - np.degrees(np.angle(g)) + 180) % 360 - 180) < 0.5


def test_the_quality_overview_draws_phases_across_180_degrees_without_a_jump() -> None:
    """Issue #23: +179.98° and −179.96° are 0.06° apart, not a 360° drop; and the gain axis names
    the output unit."""
    from ident.report.quality import overview_figure

    records = [
        {"run": f"r{k}", "tank": "lox", "motion": "pitch", "channel": "Fsz", "input_amplitude_deg": 10.0,
         "omega_rad_s": omega, "output_amplitude": 1000.0, "output_unit": "N", "output_phase_deg": phase,
         "warnings": ""}
        for k, (omega, phase) in enumerate(((1.57, 179.98), (2.09, -179.96), (2.51, 179.99)))
    ]  # fmt: skip
    gain_axis, phase_axis = overview_figure(records, "lox", "Fsz").axes
    (phase_line,) = phase_axis.get_lines()
    phases = np.asarray(phase_line.get_ydata(), dtype=float)
    assert np.ptp(phases) < 0.1 and -180.0 < np.median(phases) <= 180.0
    low, high = phase_axis.get_ylim()
    assert high - low >= 20.0  # a 0.06° spread is not drawn as a trend
    assert gain_axis.get_ylabel() == "|F|/A (N/rad)"
