"""Every CSV reader reads what users' tools write: a UTF-8 BOM (Excel's "CSV UTF-8"), CRLF line
ends and quoted cells are the same data as the plain file (issue #24, point 3)."""

from __future__ import annotations

import csv
import io
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ident.campaign import read_manifest
from ident.data.harmonic import load_harmonic_csv
from ident.data.timeseries import read_csv, read_openfoam, read_starccm
from ident.fit.weighting import load_user_weights

from .conftest import ROOT

#: (BOM, CRLF, csv quoting): every way of writing the same cells
VARIANTS = st.tuples(st.booleans(), st.booleans(), st.sampled_from([csv.QUOTE_MINIMAL, csv.QUOTE_ALL]))
NUMBERS = st.floats(min_value=0.01, max_value=1e4, allow_nan=False, allow_infinity=False)
NAMES = st.text(alphabet="abcxyz_ ,", min_size=1, max_size=6).filter(lambda name: name.strip(" ,") == name)
EXAMPLES = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _written(rows: list[list[str]], variant: tuple[bool, bool, int]) -> bytes:
    bom, crlf, quoting = variant
    text = io.StringIO()
    csv.writer(text, lineterminator="\r\n" if crlf else "\n", quoting=quoting).writerows(rows)
    return (b"\xef\xbb\xbf" if bom else b"") + text.getvalue().encode()


def _both(folder: Path, name: str, rows: list[list[str]], variant: tuple[bool, bool, int]) -> tuple[Path, Path]:
    plain, other = folder / f"plain_{name}", folder / f"variant_{name}"
    plain.write_bytes(_written(rows, (False, False, csv.QUOTE_MINIMAL)))
    other.write_bytes(_written(rows, variant))
    return plain, other


@EXAMPLES
@given(
    tank=NAMES,
    omegas=st.lists(NUMBERS, min_size=1, max_size=5, unique=True),
    amplitude=st.floats(min_value=0.5, max_value=60.0),
    gain=NUMBERS,
    phase=st.floats(min_value=-180.0, max_value=180.0),
    variant=VARIANTS,
)
def test_the_harmonic_csv(tmp_path: Path, tank, omegas, amplitude, gain, phase, variant) -> None:
    header = ["tank", "motion", "input_amplitude_deg", "omega_rad_s", "channel"]
    header += ["output_amplitude", "output_phase_deg", "output_unit", "source_table"]
    rows = [header] + [
        [tank, "pitch", repr(amplitude), repr(w), "Fsx", repr(gain * w), repr(phase), "N", "run 1, table A"]
        for w in omegas
    ]
    plain, other = _both(tmp_path, "h.csv", rows, variant)
    expected = load_harmonic_csv(plain)
    pd.testing.assert_frame_equal(load_harmonic_csv(other), expected)
    assert expected["omega_rad_s"].tolist() == omegas  # and the numbers are the ones written


@EXAMPLES
@given(amplitude=st.integers(min_value=1, max_value=30), variant=VARIANTS)
def test_the_campaign_manifest(tmp_path: Path, amplitude: int, variant) -> None:
    folder = tmp_path / "campaign"
    if not folder.exists():
        shutil.copytree(ROOT / "cfd_data" / "sample_campaign", folder)
    with open(folder / "manifest.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    column = rows[0].index("amplitude_deg")
    for row in rows[1:]:
        row[column] = str(amplitude)
    plain, other = _both(folder, "manifest.csv", rows, variant)
    expected = read_manifest(plain)
    assert read_manifest(other) == expected
    assert {run.amplitude_deg for run in expected} == {amplitude}


@EXAMPLES
@given(weights=st.dictionaries(NUMBERS, NUMBERS, min_size=1, max_size=5), variant=VARIANTS)
def test_the_user_weights(tmp_path: Path, weights: dict[float, float], variant) -> None:
    rows = [["omega_rad_s", "weight"]] + [[repr(w), repr(v)] for w, v in weights.items()]
    plain, other = _both(tmp_path, "w.csv", rows, variant)
    assert load_user_weights(other) == load_user_weights(plain) == weights


def _same_history(a, b) -> None:
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.value, b.value)
    assert a.unit == b.unit


@EXAMPLES
@given(values=st.lists(NUMBERS, min_size=3, max_size=8), variant=VARIANTS)
def test_the_history_csvs(tmp_path: Path, values: list[float], variant) -> None:
    times = [repr(0.1 * k) for k in range(len(values))]
    generic = [["time", "Fsx"]] + [[t, repr(v)] for t, v in zip(times, values, strict=True)]
    plain, other = _both(tmp_path, "generic.csv", generic, variant)
    _same_history(read_csv(other, "Fsx"), read_csv(plain, "Fsx"))
    assert read_csv(plain, "Fsx").value.tolist() == values
    starccm = [["Physical Time: Physical Time (s)", "X Fsx Monitor: Force (kN)"]]
    starccm += [[t, repr(v)] for t, v in zip(times, values, strict=True)]
    plain, other = _both(tmp_path, "starccm.csv", starccm, variant)
    column = "X Fsx Monitor: Force (kN)"
    _same_history(read_starccm(other, column), read_starccm(plain, column))


@EXAMPLES
@given(values=st.lists(NUMBERS, min_size=3, max_size=8), bom=st.booleans(), crlf=st.booleans())
def test_the_openfoam_force_file(tmp_path: Path, values: list[float], bom: bool, crlf: bool) -> None:
    """A whitespace table has no quoting; a BOM and CRLF line ends are the same data."""
    lines = ["# Force", "# Time\ttotal_x\ttotal_y"] + [f"{0.1 * k!r}\t{v!r}\t0" for k, v in enumerate(values)]
    plain, other = tmp_path / "plain.dat", tmp_path / "variant.dat"
    plain.write_text("\n".join(lines) + "\n")
    other.write_bytes((b"\xef\xbb\xbf" if bom else b"") + ("\r\n" if crlf else "\n").join(lines).encode() + b"\n")
    _same_history(read_openfoam(other, "total_x"), read_openfoam(plain, "total_x"))
    assert read_openfoam(plain, "total_x").value.tolist() == values
