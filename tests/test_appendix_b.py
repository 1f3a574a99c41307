"""Tables A2–A5: the parser against a reading by hand, row counts and consistency."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ident.data import complex_response, load_harmonic_csv
from ident.data.schema import COLUMNS
from ident.paper.appendix_b import TABLES, parse_appendix_b, parse_table, raw_text, row_readings
from ident.rebuild import appendix_b_csv_text

from .conftest import SHIPPED_DATA, TEST_DATA


def _by_hand() -> list[tuple[str, float, float, list[float]]]:
    rows = []
    for line in (TEST_DATA / "appendix_b_read_by_hand.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            table, amplitude, omega, *values = line.split()
            rows.append((table, float(amplitude), float(omega), [float(v) for v in values]))
    return rows


@pytest.fixture(scope="module")
def parsed() -> pd.DataFrame:
    return parse_appendix_b()


def test_every_cell_matches_the_reading_by_hand(parsed: pd.DataFrame) -> None:
    by_hand = _by_hand()
    assert len(by_hand) == 66
    for table, amplitude, omega, values in by_hand:
        spec = next(s for s in TABLES if s.table == table)
        for c, channel in enumerate(spec.channels):
            row = parsed[
                (parsed.source_table == table)
                & (parsed.channel == channel)
                & (parsed.input_amplitude_deg == amplitude)
                & (parsed.omega_rad_s == omega)
            ]
            assert len(row) == 1, (table, amplitude, omega, channel)
            got = (row.output_amplitude.item(), row.output_phase_deg.item())
            assert got == (values[2 * c], values[2 * c + 1]), (table, amplitude, omega, channel)


def test_spot_checks_against_the_paper_text(parsed: pd.DataFrame) -> None:
    text = raw_text()
    # the example from DEVELOPERS.md: "101.5770088090180" is A=10, ω=1.57, 70, 0, 88, 0, 90, 180
    assert "101.5770088090180" in text.splitlines()
    row = parsed[(parsed.source_table == "A4") & (parsed.input_amplitude_deg == 10) & (parsed.omega_rad_s == 1.57)]
    assert row.set_index("channel")[["output_amplitude", "output_phase_deg"]].to_dict("index") == {
        "Fsy": {"output_amplitude": 70.0, "output_phase_deg": 0.0},
        "Msx": {"output_amplitude": 88.0, "output_phase_deg": 0.0},
        "Msz": {"output_amplitude": 90.0, "output_phase_deg": 180.0},
    }
    # "51.052301351401801800−56.25": A=5, ω=1.05, Fsx 230 at 135°, Fsz 140 at 180°, Msy 1800 at −56.25°
    first = parsed[(parsed.source_table == "A2") & (parsed.input_amplitude_deg == 5) & (parsed.omega_rad_s == 1.05)]
    assert first.output_amplitude.tolist() == [230.0, 140.0, 1800.0]
    assert first.output_phase_deg.tolist() == [135.0, 180.0, -56.25]


def test_row_counts(parsed: pd.DataFrame) -> None:
    assert len(parsed) == 198
    assert list(parsed.columns) == list(COLUMNS)
    counts = parsed.groupby(["tank", "channel"]).size().to_dict()
    for tank in ("lox", "kerosene"):
        for channel in ("Fsx", "Fsz", "Msy"):
            assert counts[tank, channel] == 18  # 6 frequencies × 3 amplitudes
        for channel in ("Fsy", "Msx", "Msz"):
            assert counts[tank, channel] == 15  # 5 frequencies × 3 amplitudes
    assert sorted(parsed.omega_rad_s[parsed.motion == "pitch"].unique()) == [1.05, 1.26, 1.57, 2.09, 2.51, 3.14]
    assert sorted(parsed.omega_rad_s[parsed.motion == "roll"].unique()) == [1.57, 2.09, 3.14, 3.70, 6.28]
    assert set(parsed.output_unit[parsed.channel.str.startswith("M")]) == {"N*m"}
    assert set(parsed.output_unit[parsed.channel.str.startswith("F")]) == {"N"}


def test_gain_per_amplitude_stays_in_a_plausible_band(parsed: pd.DataFrame) -> None:
    """A misread digit moves a value about 10×; the paper's nonlinearity moves gains at most ~2×."""
    gain = np.abs(complex_response(parsed))
    for _, group in parsed.assign(gain=gain).groupby(["tank", "channel", "omega_rad_s"]):
        assert len(group) == 3
        assert group.gain.min() > 0
        assert group.gain.max() / group.gain.min() < 2.5


def test_phases_are_plausible(parsed: pd.DataFrame) -> None:
    """In range, and steady across amplitudes except at the roll resonance near 3.7 rad/s."""
    assert parsed.output_phase_deg.between(-180, 180).all()
    for (_, _, omega), group in parsed.groupby(["tank", "channel", "omega_rad_s"]):
        phase = np.deg2rad(group.output_phase_deg.to_numpy())
        spread = np.degrees(np.abs(np.angle(np.exp(1j * (phase[:, None] - phase[None, :])))).max())
        assert spread <= (135.0 if omega == 3.70 else 45.0)


def test_shipped_csv_is_the_parse_of_the_paper_text() -> None:
    assert SHIPPED_DATA.read_text(encoding="utf-8") == appendix_b_csv_text()
    shipped = load_harmonic_csv(SHIPPED_DATA)
    assert shipped.omega_rad_s.map(repr).isin(["1.05", "1.26", "1.57", "2.09", "2.51", "3.14", "3.7", "6.28"]).all()
    assert "2.09" in SHIPPED_DATA.read_text()  # printed value, not 2π/3


def test_every_zero_phase_can_vanish_from_the_text_and_is_restored(parsed: pd.DataFrame) -> None:
    """Drop each of the 80 zero phases in turn from the text: the parse still gives the table."""
    lines = raw_text().splitlines()
    first_of_group: set[tuple[str, float]] = set()
    dropped = 0
    for table, amplitude, omega, values in _by_hand():
        cells = [np.format_float_positional(v, trim="-").replace("-", "−") for v in values]
        prefix = "" if (table, amplitude) in first_of_group else f"{amplitude:g}"
        first_of_group.add((table, amplitude))
        line = prefix + f"{omega:.2f}" + "".join(cells)
        index = lines.index(line)
        spec = next(s for s in TABLES if s.table == table)
        expected = parsed[parsed.source_table == table].reset_index(drop=True)
        for c in range(3):
            if values[2 * c + 1] != 0:
                continue
            damaged = cells.copy()
            damaged[2 * c + 1] = ""
            text = lines.copy()
            text[index] = prefix + f"{omega:.2f}" + "".join(damaged)
            got = parse_table("\n".join(text), spec)
            pd.testing.assert_frame_equal(
                got, expected, check_like=False, obj=f"{table} {line} without cell {2 * c + 1}"
            )
            dropped += 1
    assert dropped == 80


def test_a_vanished_cell_reads_as_empty() -> None:
    readings = row_readings("65300500−39.38", max_vanished=1)
    assert ("65", "", "30", "0", "500", "−39.38") in readings
    assert all(r.count("") <= 1 for r in readings)
    assert ("65", "", "30", "0", "500", "−39.38") not in row_readings("65300500−39.38", max_vanished=0)
