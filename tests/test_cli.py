"""The command line: outputs, messages, exit codes, and no partial files on bad input."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ident._files import write_text_atomic
from ident.cli.main import app
from ident.data import COLUMNS, complex_response, load_harmonic_csv
from ident.models.document import load_model

from .conftest import ROOT, SHIPPED_DATA

runner = CliRunner()


def _run(*args: str):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _assert_clean_failure(result, *fragments: str) -> None:
    assert result.exit_code == 1, result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.stderr
    assert result.stderr.rstrip().splitlines()[-1] == errors[0]
    for fragment in fragments:
        assert fragment in errors[0]
    assert "Traceback" not in result.output


def test_fit_one_channel_writes_json_and_prints_the_model(tmp_path: Path) -> None:
    result = _run("fit", "--tank", "lox", "--channel", "Fsz", "--data", SHIPPED_DATA, "--out-dir", tmp_path)
    assert result.exit_code == 0, result.output
    # the oracle: G(jω) = c0 − c2 ω² (the s term is odd, so 0 on data with phases 0/180), by
    # least squares on the rows' real parts, independent of ident's fitter
    rows = load_harmonic_csv(SHIPPED_DATA).query("tank == 'lox' and channel == 'Fsz'")
    omega, g = rows.omega_rad_s.to_numpy(), complex_response(rows)
    (c2, c0), *_ = np.linalg.lstsq(np.column_stack([-(omega**2), np.ones_like(omega)]), g.real, rcond=None)
    assert f"G(s) = {c2:.4g} s^2" in result.stdout and f"{abs(c0):.4g}" in result.stdout
    assert c2 == pytest.approx(1183, rel=0.01)  # the paper's 1183 s² − 722.3
    assert "poles: none" in result.stdout
    # against the paper's printed R 94.1 % and r̄σ 0.89 % (Table A6), to the tolerances test_metrics states
    printed = re.search(r"R = ([0-9.]+) %\s+r̄σ = ([0-9.]+) %", result.stdout)
    assert printed and abs(float(printed[1]) - 94.1) <= 1.5 and abs(float(printed[2]) - 0.89) <= 0.05
    written = json.loads((tmp_path / "lox_Fsz.json").read_text())
    assert written["fit"]["num_order"] == 2 and written["den"] == [1.0]
    assert [p.name for p in tmp_path.iterdir()] == ["lox_Fsz.json"]


def test_fit_prints_poles_with_frequency_and_damping(tmp_path: Path) -> None:
    """LOX Fsx alone, in the paper's structure: its pole pair printed as ωn and ζ, which must be
    those of Table 2's denominator s² + 0.9815 s + 3.43 (ωn = √3.43 = 1.852 rad/s, ζ = 0.265), to
    what refitting the same data may move them (2 %, and 0.02 in ζ)."""
    args = ["fit", "--tank", "lox", "--channel", "Fsx", "--poles", "independent"]
    result = _run(*args, "--data", SHIPPED_DATA, "--out-dir", tmp_path)
    assert result.exit_code == 0, result.output
    printed = re.search(r"ωn ([0-9.]+) rad/s, ζ ([0-9.]+)", result.stdout)
    assert printed and "± " in result.stdout, result.stdout
    paper_omega, paper_zeta = np.sqrt(3.43), 0.9815 / (2 * np.sqrt(3.43))
    assert float(printed[1]) == pytest.approx(paper_omega, rel=0.02)
    assert float(printed[2]) == pytest.approx(paper_zeta, abs=0.02)


def test_user_channels_are_free_text_and_need_orders_only_when_fitted_alone(tmp_path: Path) -> None:
    data = tmp_path / "mine.csv"
    lines = [",".join(COLUMNS)]
    for amplitude in (4, 8):
        for omega, amp, phase in ((1.0, 10, -10), (2.0, 18, -25), (3.0, 22, -45), (4.0, 21, -70)):
            lines.append(f"aft tank,pitch,{amplitude},{omega},Fz body,{amp * amplitude / 4},{phase},N,run-{amplitude}")
    data.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    args = ["fit", "--tank", "aft tank", "--channel", "Fz body", "--data", data, "--out-dir", out]
    result = _run(*args, "--poles", "independent")
    _assert_clean_failure(result, "not one of the paper's 12 channels", "--num-order and --den-order")
    assert not out.exists()
    result = _run(*args)  # shared poles, the default: the structure is chosen by cross-validation
    assert result.exit_code == 0, result.output
    group = json.loads((out / "aft_tank_Fz_body.json").read_text())["group"]
    assert group["channels"] == ["Fz body"] and group["selection"]["candidates"]
    # 4 frequencies: a fold has 3, 6 real numbers, and determines at most 5 parameters, so one mode
    # with its residues (4 or 5) is the most it can place; two modes or a mode and a real pole, never
    assert {(c["modes"], c["real_poles"]) for c in group["selection"]["candidates"]} == {(0, 0), (1, 0)}
    result = _run(
        "fit", "--tank", "aft tank", "--channel", "Fz body", "--data", data, "--out-dir", out,
        "--num-order", "0", "--den-order", "1",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (out / "aft_tank_Fz_body.json").is_file()


def test_single_amplitude_data_gives_valid_json_without_r_sigma(tmp_path: Path) -> None:
    data = tmp_path / "one_amplitude.csv"
    rows = [",".join(COLUMNS)] + [f"t,roll,10,{w},C,{50 + 10 * w},0,N*m,x" for w in (1.0, 2.0, 3.0)]
    data.write_text("\n".join(rows) + "\n")
    result = _run("fit", "--tank", "t", "--channel", "C", "--num-order", "0", "--den-order", "0", "--data", data,
                  "--out-dir", tmp_path)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "r̄σ = n/a" in result.stdout

    def no_nan(token: str) -> None:
        raise AssertionError(f"invalid JSON constant {token}")

    document = json.loads((tmp_path / "t_C.json").read_text(), parse_constant=no_nan)
    assert document["metrics"]["r_sigma_pct"] is None


def test_table_side_by_side_and_json() -> None:
    result = _run("table", "--data", SHIPPED_DATA, "--models", ROOT / "fitted_models")
    assert result.exit_code == 0, result.output
    assert "lox/Msy" in result.stdout and "paper: e^(−1 s)" in result.stdout
    table = result.stdout[: result.stdout.index("\n\n")].splitlines()
    assert max(len(line) for line in table) <= 105  # issue #23: it was 152 columns wide
    # the paper's models scored on its own data, beside the R it prints (Table A6): reproduced for
    # LOX Fsz (94.1 %), not for LOX Fsy (93.8 % printed), as the footer says of pitch and roll
    rows = {line.split()[0]: line.split()[1:] for line in table[3:]}
    printed, paper = (float(v) for v in rows["lox/Fsz"][:2])
    assert printed == 94.1 and abs(paper - 94.1) <= 1.5
    printed, paper = (float(v) for v in rows["lox/Fsy"][:2])
    assert printed == 93.8 and paper < 93.8 - 10
    # the shipped model's held-out error is the honest one its JSON carries, unmarked
    assert rows["lox/Fsy"][-2] == f"{load_model(ROOT / 'fitted_models' / 'lox_Fsy.json').metrics.held_out['loo']:.3f}"
    records = json.loads(_run("table", "--json", "--data", SHIPPED_DATA, "--models", ROOT / "fitted_models").stdout)
    assert len(records) == 12
    assert records[2]["paper"]["printed_R_pct"] == 78.9
    assert set(records[0]["ours"]["metrics"]) >= {"R_pct", "r_sigma_pct", "rel_err"}


def _bad_csv(tmp_path: Path, kind: str) -> Path:
    lines = SHIPPED_DATA.read_text().splitlines()
    fields = lines[5].split(",")
    if kind == "malformed":
        fields.append('"unclosed')
    elif kind == "nan":
        fields[COLUMNS.index("output_amplitude")] = "NaN"
    elif kind == "negative frequency":
        fields[COLUMNS.index("omega_rad_s")] = "-2.51"
    lines[5] = ",".join(fields)
    path = tmp_path / f"{kind.replace(' ', '_')}.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("kind", "fragments"),
    [
        ("malformed", ["malformed.csv", "not a readable CSV"]),
        ("nan", ["nan.csv", "line 6", "field output_amplitude", "not a finite number"]),
        (
            "negative frequency",
            ["negative_frequency.csv", "line 6", "field omega_rad_s", "greater than or equal to 0.000001"],
        ),
    ],
)
def test_bad_data_fails_cleanly_and_leaves_good_files_alone(tmp_path: Path, kind: str, fragments) -> None:
    out = tmp_path / "out"
    out.mkdir()
    good = out / "lox_Fsx.json"
    good.write_text((ROOT / "fitted_models" / "lox_Fsx.json").read_text())
    before = good.read_bytes()
    result = _run("fit", "--all", "--data", _bad_csv(tmp_path, kind), "--out-dir", out)
    _assert_clean_failure(result, *fragments)
    assert good.read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == ["lox_Fsx.json"]


def test_unknown_channel(tmp_path: Path) -> None:
    result = _run("fit", "--tank", "lox", "--channel", "Fzz", "--data", SHIPPED_DATA, "--out-dir", tmp_path / "o")
    _assert_clean_failure(result, "appendix_b.csv", "no channel 'Fzz' of tank 'lox'", "did you mean 'Fsz'?", "Msy")
    assert not (tmp_path / "o").exists()


def test_too_few_points_for_the_model_order(tmp_path: Path) -> None:
    result = _run(
        "fit", "--tank", "lox", "--channel", "Msy", "--data", SHIPPED_DATA, "--out-dir", tmp_path / "o",
        "--num-order", "6", "--den-order", "6",
    )  # fmt: skip
    _assert_clean_failure(result, "too few points for the model order", "6 frequencies determine at most 12")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--all", "--tank", "lox"], "either --all, or both --tank and --channel"),
        (["--tank", "lox"], "both --tank and --channel"),
        (["--tank", "lox", "--channel", "Fsz", "--delay", "soon"], "--delay must be 'auto', 'none' or a number"),
        (["--tank", "lox", "--channel", "Fsz", "--delay", "-1"], "number of seconds from 0 to 100"),
        (["--tank", "lox", "--channel", "Fsz", "--num-order", "-1"], "num_order must be a whole number >= 0"),
    ],
)
def test_bad_options(tmp_path: Path, args, fragment) -> None:
    result = _run("fit", *args, "--data", SHIPPED_DATA, "--out-dir", tmp_path / "o")
    _assert_clean_failure(result, fragment)
    assert not (tmp_path / "o").exists()


def test_corrupt_model_json(tmp_path: Path) -> None:
    models = tmp_path / "models"
    models.mkdir()
    for path in (ROOT / "fitted_models").glob("*.json"):
        (models / path.name).write_text(path.read_text())
    (models / "lox_Msy.json").write_text('{"schema": "ident.transfer_function", "num": [1,')
    result = _run("table", "--data", SHIPPED_DATA, "--models", models)
    _assert_clean_failure(result, "lox_Msy.json, line 1", "not valid JSON")


def test_model_fitted_on_other_data_is_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.csv"
    other.write_text(SHIPPED_DATA.read_text().replace("lox,pitch,5,1.05,Fsx,230,", "lox,pitch,5,1.05,Fsx,231,"))
    result = _run("table", "--data", other, "--models", ROOT / "fitted_models")
    _assert_clean_failure(result, "lox_Fsx.json: lox/Fsx was fitted on", "refit")


def test_atomic_write_leaves_the_old_file_when_the_rename_fails(tmp_path: Path, monkeypatch) -> None:
    target = tmp_path / "model.json"
    target.write_text("good")

    def fail(*_args, **_kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_text_atomic(target, "bad")
    assert target.read_text() == "good"
    assert [p.name for p in tmp_path.iterdir()] == ["model.json"]


def test_version() -> None:
    result = _run("--version")
    assert result.exit_code == 0 and result.stdout.startswith("ident ")


def test_an_unwritable_output_is_a_one_line_error(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    fit = _run("fit", "--tank", "lox", "--channel", "Fsz", "--data", SHIPPED_DATA, "--out-dir", blocker / "models")
    _assert_clean_failure(fit, "lox_Fsz.json: cannot write")
    export = _run("export", ROOT / "fitted_models" / "lox_Fsz.json", "--format", "matlab", "--out", blocker / "g.m")
    _assert_clean_failure(export, "g.m: cannot write")
    assert blocker.read_text() == "not a folder"


def test_flags_show_no_value_in_any_help() -> None:
    """typer printed every flag as `--all <bool>`, as if it took a value (issue #23)."""
    from ident.cli.main import app as main_app

    commands = [c.name or c.callback.__name__ for c in main_app.registered_commands]
    assert len(commands) >= 13
    for command in commands:
        result = runner.invoke(main_app, [command, "--help"], terminal_width=200)
        assert result.exit_code == 0 and "--help" in result.output, command
        assert "<bool>" not in result.output, command
        # a value shows what it is (TANK), not its type; a choice shows its choices
        assert not re.search(r"<(str|path|float|int|int range|float range)>", result.output), command
    fit_help = runner.invoke(main_app, ["fit", "--help"], terminal_width=200).output
    assert re.search(r"--tank\s+TANK\b", fit_help) and "<levy|sk|vf>" in fit_help


def test_export_scipy_holds_the_improper_default_models() -> None:
    """`export --format scipy` of lox_Msy refused "cannot hold an improper model", while
    to_scipy() holds it (issue #23): the exported code now builds the same response."""
    from ident.models import load_model

    path = ROOT / "fitted_models" / "lox_Msy.json"
    result = runner.invoke(app, ["export", str(path), "--format", "scipy"])
    assert result.exit_code == 0, result.output
    namespace: dict[str, object] = {}
    exec(result.stdout, namespace)
    omega = np.array([1.05, 2.09, 3.14])
    _, response = namespace["G"].freqresp(omega)
    expected = load_model(path).freqresp(omega)
    assert np.allclose(response, expected, rtol=1e-5)


def test_a_name_in_another_case_is_read_and_a_near_miss_gets_a_suggestion(tmp_path: Path) -> None:
    """Issue #23: `--tank LOX --channel fsz` fits lox/Fsz, saying so; `--tank lx` suggests lox;
    names that differ only in case (a user's own tanks may) are never guessed between."""
    import pandas as pd

    from ident.errors import DataError
    from ident.source import DataSource

    result = _run("fit", "--tank", "LOX", "--channel", "fsz", "--out-dir", str(tmp_path))
    assert result.exit_code == 0, result.output
    assert "note: reading LOX/fsz as lox/Fsz" in result.output
    assert json.loads((tmp_path / "lox_Fsz.json").read_text())["channel"] == "Fsz"
    _assert_clean_failure(_run("fit", "--tank", "lx", "--channel", "Fsz", "--out-dir", str(tmp_path)),
                          "no tank 'lx'", "did you mean 'lox'?")  # fmt: skip
    table = pd.DataFrame({"tank": ["Lox", "lox"], "channel": ["Fsz", "Fsz"], "motion": ["pitch", "pitch"]})
    source = DataSource("t.csv", "0" * 64, table)
    assert source.resolve("tank", "Lox") == "Lox"
    with pytest.raises(DataError, match="'LOX' could be 'Lox' or 'lox': give it exactly"):
        source.resolve("tank", "LOX")


def test_a_bootstrap_shows_each_replicate_and_quiet_silences_every_bar(tmp_path: Path, monkeypatch) -> None:
    """Issue #23: `fit --bootstrap N` advances a bar once per replicate; `ident -q` (or
    IDENT_QUIET=1) shows no bar, even on a terminal."""
    import sys

    from ident import FitSettings, fit
    from ident._progress import reporting
    from ident.cli import progress

    steps: list[int] = []
    with reporting(lambda: steps.append(1)):
        fit(SHIPPED_DATA, "lox", "Msy", FitSettings(kind="independent", bootstrap=4))
    assert len(steps) == 4
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    monkeypatch.setitem(progress.QUIET, "on", False)
    with progress.progress_bar("shown", 3) as bar:
        assert bar._progress is not None
    result = _run("-q", "fit", "--tank", "lox", "--channel", "Fsz", "--model", "independent", "--out-dir",
                  tmp_path)  # fmt: skip
    assert result.exit_code == 0 and progress.QUIET["on"]
    with progress.progress_bar("hidden", 3) as bar:
        assert bar._progress is None
    monkeypatch.setitem(progress.QUIET, "on", False)
    monkeypatch.setenv("IDENT_QUIET", "1")
    with progress.progress_bar("hidden", 3) as bar:
        assert bar._progress is None


def test_a_command_says_which_models_it_reads_and_names_a_mix(tmp_path: Path) -> None:
    """Issue #23: table, report, resultant, fsc and plot name the folder, its kinds and data; a
    model of another kind among them (another command's output) is named."""
    import shutil

    for model in (ROOT / "fitted_models").glob("*.json"):
        shutil.copy(model, tmp_path / model.name)
    shipped = _run("table", "--models", tmp_path)
    assert "models: " + tmp_path.as_posix() + " (12 shared; fitted on cfd_data/appendix_b.csv)" in shipped.stderr
    assert "mixes" not in shipped.stderr
    shutil.copy(ROOT / "fitted_models" / "independent" / "lox_Fsx.json", tmp_path / "lox_Fsx.json")
    mixed = _run("table", "--models", tmp_path)
    assert mixed.exit_code == 0
    assert f"note: {tmp_path.as_posix()} mixes kinds: lox/Fsx (independent) beside 11 shared" in mixed.stderr
