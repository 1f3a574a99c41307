"""The harmonic CSV loader: validation, complex responses, per-frequency means, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ident.data import COLUMNS, complex_response, frequency_means, load_harmonic_csv, select_channel
from ident.errors import DataError, ModelSpecError

from .conftest import SHIPPED_DATA

HEADER = ",".join(COLUMNS)
GOOD = "lox,pitch,5,1.05,Fsz,140,180,N,A2"


def _csv(tmp_path: Path, *lines: str, header: str = HEADER) -> Path:
    path = tmp_path / "data.csv"
    path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
    return path


def test_shipped_data_loads_and_validates() -> None:
    data = load_harmonic_csv(SHIPPED_DATA)
    assert len(data) == 198
    assert list(data.columns) == list(COLUMNS)
    assert data.omega_rad_s.dtype == float


def test_complex_response_of_one_row() -> None:
    rows = select_channel(load_harmonic_csv(SHIPPED_DATA), "lox", "Fsz")
    first = rows.iloc[:1]  # A = 5°, ω = 1.05 rad/s, 140 N at 180°
    g = complex_response(first)[0]
    assert abs(g) == pytest.approx(140 / np.deg2rad(5))
    assert np.angle(g) == pytest.approx(np.pi)


def test_complex_and_polar_means_differ_where_phase_moves_with_amplitude() -> None:
    rows = select_channel(load_harmonic_csv(SHIPPED_DATA), "kerosene", "Fsx")
    complex_mean = frequency_means(rows, "complex").set_index("omega_rad_s").G
    polar_mean = frequency_means(rows, "polar").set_index("omega_rad_s").G
    # at 2.09 rad/s the phase is 45°, 67.5° and 78.75° at 5°, 10° and 20°
    assert abs(complex_mean[2.09]) < abs(polar_mean[2.09])
    # at 3.14 rad/s the phase is 22.5° at every amplitude: both means agree
    assert complex_mean[3.14] == pytest.approx(polar_mean[3.14])
    assert frequency_means(rows).n.tolist() == [3] * 6


@pytest.mark.parametrize(
    ("lines", "header", "message"),
    [
        (
            [GOOD.replace("1.05", "-1.05")],
            HEADER,
            r"line 2, field omega_rad_s: Input should be greater than or equal to 0.000001",
        ),
        ([GOOD.replace("140", "nan")], HEADER, r"line 2, field output_amplitude: 'nan' is not a finite number"),
        ([GOOD, GOOD.replace(",140,", ",,")], HEADER, r"line 3, field output_amplitude: empty cell"),
        ([GOOD.replace("1.05", "fast")], HEADER, r"line 2, field omega_rad_s: Input should be a valid number"),
        ([GOOD.replace(",N,", ",kN,")], HEADER, r"line 2, field output_unit"),
        ([GOOD.replace("pitch", "heave")], HEADER, r"line 2, field motion"),
        ([GOOD, GOOD], HEADER, r"line 3: duplicate row"),
        ([GOOD], HEADER.replace(",source_table", ""), r"missing column\(s\) source_table"),
        ([GOOD + ",extra"], HEADER + ",comment", r"unknown column\(s\) comment"),
        ([], HEADER, r"no data rows"),
        ([GOOD, 'lox,pitch,5,"1.26,Fsz,140,180,N,A2'], HEADER, r"not a readable CSV"),
        (
            [GOOD, GOOD.replace(",N,", ",N*m,").replace("1.05", "2.09")],
            HEADER,
            r"line 3, field output_unit: lox/Fsz mixes",
        ),
    ],
)
def test_bad_input_names_file_line_and_field(tmp_path: Path, lines, header, message) -> None:
    path = _csv(tmp_path, *lines, header=header)
    with pytest.raises(DataError, match=message) as info:
        load_harmonic_csv(path)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_malformed_field_count_is_a_clear_error(tmp_path: Path) -> None:
    path = _csv(tmp_path, GOOD, GOOD + ",1,2")
    with pytest.raises(DataError, match=r"not a readable CSV .*line 3"):
        load_harmonic_csv(path)


def test_missing_file_and_empty_file(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="no such file"):
        load_harmonic_csv(tmp_path / "absent.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(DataError, match="not a readable CSV"):
        load_harmonic_csv(empty)


def test_unknown_channel_lists_what_the_file_holds() -> None:
    data = load_harmonic_csv(SHIPPED_DATA)
    with pytest.raises(DataError, match=r"no rows for tank 'lox', channel 'Fzz'; the file holds lox/Fsx, lox/Fsz"):
        select_channel(data, "lox", "Fzz")


def test_the_groupings_on_integer_codes_are_those_on_names(shipped_source) -> None:
    """Issue #24: the reader's codes stand in for the names (no 4·10⁶-row hashing again): the
    same pairs in file order, the same channels' rows, the same warnings."""
    from ident.data.harmonic import name_codes, phase_unit_warnings, rows_by_code

    table = shipped_source.table.copy()
    table.loc[table["channel"] == "Msy", "output_phase_deg"] /= 57.3  # radians among degrees: warned
    assert shipped_source.channels() == list(dict.fromkeys(zip(table["tank"], table["channel"], strict=True)))
    by_names = phase_unit_warnings(table, "t.csv", codes={})  # empty: worked out from the names
    assert by_names and by_names == phase_unit_warnings(table, "t.csv", name_codes(table))
    groups = rows_by_code(np.array([2, 0, 2, 1, 0]))
    assert [g.tolist() for g in groups] == [[0, 2], [1, 4], [3]]


def test_a_sources_rows_and_groups_found_on_codes_are_those_found_on_names(shipped_source) -> None:
    """Issue #24: DataSource finds a channel's rows and a group's channels on integer codes and
    sorts; they are what the names and pandas give, in any file order (shuffled rows, ties in
    input amplitude). The warnings on codes: the test above."""
    from ident.source import DataSource

    table = shipped_source.table.sample(frac=1.0, random_state=3).reset_index(drop=True)
    source = DataSource("shuffled.csv", "0" * 64, table)
    for tank, channel in source.channels():
        rows = source.rows(tank, channel)
        pd.testing.assert_frame_equal(rows, select_channel(table, tank, channel), check_exact=True)
        chosen = table[(table["tank"] == tank) & (table["channel"] == channel)]
        by_pandas = chosen.sort_values(["input_amplitude_deg", "omega_rad_s"], kind="stable").reset_index(drop=True)
        pd.testing.assert_frame_equal(rows, by_pandas, check_exact=True)
        rows["output_amplitude"] = 0.0  # a caller's change does not reach the next caller
        assert source.rows(tank, channel)["output_amplitude"].to_numpy().all()
    for tank, motion in source.groups():
        chosen = table[(table["tank"] == tank) & (table["motion"] == motion)]
        assert source.group_channels(tank, motion) == list(pd.unique(chosen["channel"]))
    with pytest.raises(DataError, match="no rows for tank 'lox', channel 'Fzz'"):
        source.rows("lox", "Fzz")
    with pytest.raises(ModelSpecError, match="no rows for tank 'lox' under motion 'yaw'"):
        source.group_channels("lox", "yaw")
