"""Hostile and odd inputs of issue #24, each shown failing before its fix: duplicate keys, keys
that are not names, writes through a symlink, workers that outlive a killed ident, and a
worker killed from outside."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ident._files import write_text_atomic
from ident._parallel import map_in_processes
from ident.errors import WorkerLostError

from .conftest import ROOT


def _ident(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ident", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def _one_error_line(result: subprocess.CompletedProcess, *needles: str) -> None:
    assert result.returncode != 0 and "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and all(n in lines[0] for n in needles), result.stderr


def test_a_model_with_a_key_given_twice_is_refused_naming_it(tmp_path: Path) -> None:
    """`"delay_s": 0.0, "delay_s": 5.0`: the standard parser lets the last win, silently."""
    text = (ROOT / "fitted_models" / "lox_Fsz.json").read_text()
    assert text.count('"delay_s": 0.0,') >= 1
    tampered = tmp_path / "lox_Fsz.json"
    tampered.write_text(text.replace('"delay_s": 0.0,', '"delay_s": 0.0, "delay_s": 5.0,', 1))
    json.loads(tampered.read_text())  # valid JSON: only a strict reader sees the duplicate
    _one_error_line(_ident("export", str(tampered), "--format", "control"), str(tampered), "'delay_s' given twice")


def test_a_vehicle_key_that_is_not_a_name_is_refused(tmp_path: Path) -> None:
    vehicle = tmp_path / "vehicle.yaml"
    vehicle.write_text((ROOT / "cfd_data" / "example_vehicle.yaml").read_text() + "? [1, 2]\n: 3\n")
    _one_error_line(_ident("resultant", "--vehicle", str(vehicle)), str(vehicle), "not a plain name")


def test_a_write_through_a_symlink_updates_its_target(tmp_path: Path) -> None:
    target = tmp_path / "runs.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    write_text_atomic(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


def _sleep(seconds: float) -> None:
    time.sleep(seconds)


def _kill_self(_: int) -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def test_a_worker_killed_from_outside_is_one_clear_error() -> None:
    with pytest.raises(WorkerLostError, match=r"killed from outside .* --jobs 1, or with more memory"):
        map_in_processes(_kill_self, [1, 2], 2)


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_no_worker_outlives_a_killed_parent(tmp_path: Path) -> None:
    """kill -9 of a process running a pool: its workers are gone within 5 s."""
    script = (
        "from ident._parallel import map_in_processes\n"
        "from tests.test_untrusted import _sleep\n"
        "map_in_processes(_sleep, [60.0, 60.0], 2)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT)
    try:
        deadline = time.time() + 30
        while len(_children(parent.pid)) < 2 and time.time() < deadline:
            time.sleep(0.1)
        workers = _children(parent.pid)
        assert len(workers) >= 2
    finally:
        parent.kill()
        parent.wait()
    deadline = time.time() + 5
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.1)
    alive = [w for w in workers if Path(f"/proc/{w}").exists() and "Z" not in Path(f"/proc/{w}/stat").read_text()]
    assert not alive


def test_two_channels_that_would_share_a_file_are_refused_naming_both(tmp_path: Path) -> None:
    """`aft` + `lox_Fsx` and `aft_lox` + `Fsx` both make aft_lox_Fsx.json: one model was lost."""
    rows = (ROOT / "cfd_data" / "appendix_b.csv").read_text().splitlines()
    header, fsz = rows[0], [r for r in rows[1:] if r.startswith("lox,pitch,") and ",Fsz," in r]
    body = [r.replace("lox,", "aft,", 1).replace(",Fsz,", ",lox_Fsx,") for r in fsz]
    body += [r.replace("lox,", "aft_lox,", 1).replace(",Fsz,", ",Fsx,") for r in fsz]
    data = tmp_path / "runs.csv"
    data.write_text("\n".join([header, *body]) + "\n")
    result = _ident("fit", "--all", "--data", str(data), "--out-dir", str(tmp_path / "out"))
    _one_error_line(result, "aft/lox_Fsx and aft_lox/Fsx would both be written to aft_lox_Fsx.json")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda r: r.replace(",1.05,", ",5e-324,"), "omega_rad_s"),  # a subnormal: the fit failed in LinAlgError
        (lambda r: r.replace(",1.05,", ",1e300,"), "omega_rad_s"),
    ],
)
def test_a_frequency_outside_its_stated_range_is_refused(tmp_path: Path, edit, needle: str) -> None:
    lines = (ROOT / "cfd_data" / "appendix_b.csv").read_text().splitlines()
    data = tmp_path / "runs.csv"
    data.write_text("\n".join([lines[0], edit(lines[1]), *lines[2:]]) + "\n")
    _one_error_line(_ident("fit", "--all", "--data", str(data), "--out-dir", str(tmp_path / "out")), "line 2", needle)


def test_radians_over_a_full_turn_and_amplitudes_in_radians_are_warned_about() -> None:
    import pandas as pd

    from ident.data.harmonic import phase_unit_warnings

    table = pd.read_csv(ROOT / "cfd_data" / "appendix_b.csv")
    turn = table.copy()
    turn["output_phase_deg"] = np.radians(turn["output_phase_deg"] % 360.0)
    assert any("within 0…2π" in w for w in phase_unit_warnings(turn, "t.csv"))
    radians = table.copy()
    radians["input_amplitude_deg"] = np.radians(radians["input_amplitude_deg"])
    assert any("every input amplitude is below 1°" in w for w in phase_unit_warnings(radians, "r.csv"))
    assert phase_unit_warnings(table, "appendix_b.csv") == []


def test_a_bom_and_crlf_line_ends_are_the_same_manifest_and_weights(tmp_path: Path) -> None:
    """Excel's "CSV UTF-8" starts with a BOM and ends lines with CRLF: the same data."""
    from ident.campaign import read_manifest
    from ident.fit.weighting import load_user_weights

    manifest = ROOT / "cfd_data" / "sample_campaign" / "manifest.csv"
    variant = manifest.parent / "excel_manifest.csv"  # beside it: its runs' paths are relative to it
    try:
        variant.write_bytes(b"\xef\xbb\xbf" + manifest.read_text().replace("\n", "\r\n").encode())
        assert read_manifest(variant) == read_manifest(manifest)
    finally:
        variant.unlink(missing_ok=True)
    plain, excel = tmp_path / "w.csv", tmp_path / "w_excel.csv"
    plain.write_text("omega_rad_s,weight\n1.05,2\n2.09,1\n")
    excel.write_bytes(b"\xef\xbb\xbf" + plain.read_text().replace("\n", "\r\n").encode())
    assert load_user_weights(excel) == load_user_weights(plain)


def _with_den(tmp_path: Path, den: list[float], name: str) -> Path:
    document = json.loads((ROOT / "fitted_models" / "lox_Msx.json").read_text())  # a constant: 503.2
    document["num"], document["den"] = [503.2 * d for d in den], den
    document.pop("parallel_form", None)
    path = tmp_path / name
    path.write_text(json.dumps(document))
    return path


def test_an_undamped_pole_is_refused_and_an_unstable_one_named(tmp_path: Path) -> None:
    """An undamped pole at a data frequency made resultant print +nan with a raw numpy warning;
    a mode mirrored into the right half-plane went unmentioned."""
    undamped = _with_den(tmp_path, [1.0, 0.0, 2.09**2], "undamped.json")
    _one_error_line(_ident("export", str(undamped), "--format", "control"), "imaginary axis", "ω = 2.09 rad/s")
    unstable = _with_den(tmp_path, [1.0, -0.5, 4.0], "unstable.json")
    result = _ident("export", str(unstable), "--format", "control")
    assert result.returncode == 0, result.stderr
    named = [line for line in result.stderr.splitlines() if "right half-plane" in line]
    assert len(named) == 1 and named[0].startswith("warning: ") and "Warning" not in named[0], result.stderr


def test_table_refuses_a_model_edited_after_its_fit(tmp_path: Path) -> None:
    """A numerator ×10 printed with its old rel_err (0.2210 for an error of 8.78 on the data)."""
    import shutil

    models = tmp_path / "models"
    shutil.copytree(ROOT / "fitted_models", models)
    path = models / "lox_Msy.json"
    document = json.loads(path.read_text())
    document["num"] = [10 * c for c in document["num"]]
    document.pop("parallel_form", None)
    path.write_text(json.dumps(document))
    _one_error_line(_ident("table", "--models", str(models)), str(path), "the file was edited after its fit")


@pytest.mark.parametrize("tank", [r"$\frac{a$", "a$^$b"])
def test_a_name_is_drawn_as_text_never_as_mathtext(tmp_path: Path, tank: str) -> None:
    """matplotlib reads `$…$` as math: such a tank name was an internal error in plot."""
    lines = (ROOT / "cfd_data" / "appendix_b.csv").read_text().splitlines()
    rows = [r.replace("lox,", f'"{tank}",', 1) for r in lines[1:] if r.startswith("lox,pitch,")]
    data = tmp_path / "runs.csv"
    data.write_text("\n".join([lines[0], *rows]) + "\n")
    fitted = _ident("fit", "--all", "--data", str(data), "--out-dir", str(tmp_path / "models"))
    assert fitted.returncode == 0, fitted.stderr
    figure = tmp_path / "figure.svg"
    result = _ident("plot", "--tank", tank, "--channel", "Fsz", "--data", str(data), "--models",
                    str(tmp_path / "models"), "--out", str(figure))  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert figure.read_text().count("<svg") == 1


@pytest.mark.parametrize("value", [".inf", ".nan", "1e12"])
def test_a_vehicle_mass_that_is_not_a_plausible_number_is_refused(tmp_path: Path, value: str) -> None:
    """`propellant_mass_kg: .inf` was an internal error (ZeroDivisionError) in resultant."""
    text = (ROOT / "cfd_data" / "example_vehicle.yaml").read_text()
    assert "propellant_mass_kg: 500" in text
    vehicle = tmp_path / "vehicle.yaml"
    vehicle.write_text(text.replace("propellant_mass_kg: 500", f"propellant_mass_kg: {value}", 1))
    _one_error_line(_ident("resultant", "--vehicle", str(vehicle)), str(vehicle), "propellant_mass_kg")


def test_brackets_in_a_note_or_a_comment_are_text_not_nesting(tmp_path: Path) -> None:
    """A quoted note of 100 `[` was refused as "nested 101 levels deep"; so was a comment. Real
    nesting past the limit is still refused; a model's string of brackets is read, too."""
    text = (ROOT / "cfd_data" / "example_vehicle.yaml").read_text()
    note = 'note: "x from the Fsz inertia term (1186 / 500 kg); y and z offsets assumed 0"'
    assert note in text
    vehicle = tmp_path / "vehicle.yaml"
    vehicle.write_text(text.replace(note, "note: '" + "[" * 100 + "{'", 1) + "# " + "[" * 100 + "\n")
    result = _ident("resultant", "--vehicle", str(vehicle))
    assert result.returncode == 0, result.stderr
    vehicle.write_text(text + "extra: " + "[" * 70 + "]" * 70 + "\n")
    _one_error_line(_ident("resultant", "--vehicle", str(vehicle)), str(vehicle), "nested 70 levels deep")
    model = json.loads((ROOT / "fitted_models" / "lox_Fsz.json").read_text())
    path = tmp_path / "m.json"
    path.write_text(json.dumps({**model, "fit": {**model["fit"], "message": "[" * 100}}))
    assert _ident("export", str(path), "--format", "scipy").returncode == 0


def test_an_unstable_model_is_named_once_by_a_command_that_reads_it_twice(tmp_path: Path) -> None:
    """resultant reads its models for the data check and again for the computation: the
    right-half-plane pole of one was named twice."""
    import shutil

    models = tmp_path / "models"
    shutil.copytree(ROOT / "fitted_models", models)
    document = json.loads((models / "lox_Msy.json").read_text())
    poles = np.roots(document["den"])
    mirrored = np.where(poles.imag != 0, -poles.real + 1j * poles.imag, poles)  # the modes into the RHP
    document["den"] = [float(c) for c in np.real(np.poly(mirrored))]
    document.pop("parallel_form", None)
    (models / "lox_Msy.json").write_text(json.dumps(document))
    result = _ident("resultant", "--models", str(models), "--vehicle", str(ROOT / "cfd_data" / "example_vehicle.yaml"))
    assert result.returncode == 0, result.stderr
    named = [line for line in result.stderr.splitlines() if "right half-plane" in line]
    assert len(named) == 1 and "lox_Msy.json" in named[0], result.stderr
