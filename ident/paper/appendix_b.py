"""Parse Tables A2–A5 (Appendix B) of the paper from its extracted text.

The paper (Liao et al., *Aerospace* 2026, 13(2), 148, doi:10.3390/aerospace13020148) prints the
CFD harmonic results as tables. In the text extracted from its web page every row has lost its
cell boundaries: ``51.052301351401801800−56.25`` is the row
A=5°, ω=1.05 rad/s, Fsx=230 N at 135°, Fsz=140 N at 180°, Msy=1800 N·m at −56.25°.
The verbatim text is shipped in ``appendix_b.txt`` beside this module.

Parsing rule
------------
A row is the input amplitude (first row of each amplitude group only), ω with two decimals,
then three (output amplitude, output phase) pairs. A token is accepted only if

* an output amplitude is an integer without a leading zero and with at most 4 significant
  figures (the tables print every amplitude that way);
* a phase has at most two decimals, lies in [−180°, 180°] and is a whole multiple of 5.625°
  (1/64 period, as printed to two decimals: 39.38 for 39.375) or of 36° (1/10 period, the
  one value 108° in Table A3). Every phase in the tables is such a value.

Where the rule still admits several readings of a row, the rows of the three amplitude groups at
the same ω are read together: the chosen triple minimises the spread across amplitudes,

.. math:: S = \\sum_{a<b}\\sum_{c} (\\ln g_{a,c} - \\ln g_{b,c})^2
          + \\left(\\frac{\\angle(e^{j(\\varphi_{a,c}-\\varphi_{b,c})})}{\\pi/2}\\right)^2,

with :math:`g = A_{out}/A_{in}` (input in rad), i.e. the gain per amplitude must stay roughly
constant and the phase must stay put. A zero phase cell may have vanished from the text
altogether: each row may also be read with one vanished zero, at a cost of
:data:`VANISHED_PENALTY` added to S, so a vanished zero is assumed only where it makes the three
amplitude groups agree clearly better. The shipped text has no vanished cell; the tests drop
each of its 80 zero phases in turn and recover the table every time.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from importlib import resources

import numpy as np
import pandas as pd

from ident.data.harmonic import harmonic_csv_text
from ident.data.schema import COLUMNS
from ident.errors import DataError

RAW_TEXT_RESOURCE = "appendix_b.txt"

_AMPLITUDE = re.compile(r"[1-9]\d*")
_PHASE = re.compile(r"−?(0|[1-9]\d{0,2})(\.\d{1,2})?")
_OMEGA = re.compile(r"\d\.\d\d")
_VANISHED = ""
#: Cost of reading one cell as a vanished zero, in units of the spread S (one unit is, e.g., a
#: 90° phase disagreement between two amplitude groups on one channel).
VANISHED_PENALTY = 1.0


@dataclass(frozen=True)
class TableSpec:
    """Where one Appendix-B table comes from and what its columns are."""

    table: str
    tank: str
    motion: str
    input_amplitudes_deg: tuple[int, ...]
    channels: tuple[str, str, str]
    units: tuple[str, str, str]


TABLES: tuple[TableSpec, ...] = (
    TableSpec("A2", "lox", "pitch", (5, 10, 20), ("Fsx", "Fsz", "Msy"), ("N", "N", "N*m")),
    TableSpec("A3", "kerosene", "pitch", (5, 10, 20), ("Fsx", "Fsz", "Msy"), ("N", "N", "N*m")),
    TableSpec("A4", "lox", "roll", (10, 20, 30), ("Fsy", "Msx", "Msz"), ("N", "N*m", "N*m")),
    TableSpec("A5", "kerosene", "roll", (10, 20, 30), ("Fsy", "Msx", "Msz"), ("N", "N*m", "N*m")),
)


def _is_amplitude(token: str) -> bool:
    return bool(_AMPLITUDE.fullmatch(token)) and len(token.rstrip("0")) <= 4


def _is_phase(token: str) -> bool:
    if not _PHASE.fullmatch(token):
        return False
    value = abs(_number(token))
    if value > 180.0:
        return False
    on_64th = abs(value - 5.625 * round(value / 5.625)) <= 0.005 + 1e-9
    on_10th = abs(value - 36.0 * round(value / 36.0)) <= 1e-9
    return on_64th or on_10th


def _number(token: str) -> float:
    return 0.0 if token == _VANISHED else float(token.replace("−", "-"))


def _splits(text: str, kinds: str, vanished_left: int) -> list[tuple[str, ...]]:
    """All readings of ``text`` as tokens of ``kinds`` ('a' amplitude, 'p' phase)."""
    if not kinds:
        return [()] if text == "" else []
    kind, rest = kinds[0], kinds[1:]
    readings = []
    if kind == "p" and vanished_left > 0:
        readings += [(_VANISHED, *tail) for tail in _splits(text, rest, vanished_left - 1)]
    for end in range(1, len(text) + 1):
        token = text[:end]
        accept = _is_amplitude(token) if kind == "a" else _is_phase(token)
        if accept:
            readings += [(token, *tail) for tail in _splits(text[end:], rest, vanished_left)]
    return readings


def row_readings(body: str, max_vanished: int = 1) -> list[tuple[str, ...]]:
    """Readings of a row's six output cells with at most ``max_vanished`` vanished zero phases.

    ``body`` is the row text after the amplitude and ω. A vanished cell reads as ``""``.
    """
    return _splits(body, "apapap", max_vanished)


def _features(readings: list[tuple[str, ...]], amplitude_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Log gain and phase (rad) per channel, and the vanished-cell count, of each reading."""
    values = np.array([[_number(t) for t in r] for r in readings])
    with np.errstate(divide="ignore"):
        log_gain = np.log(values[:, 0::2] / np.deg2rad(amplitude_deg))
    vanished = np.array([r.count(_VANISHED) for r in readings], dtype=float)
    return log_gain, np.deg2rad(values[:, 1::2]), vanished


def _pair_spread(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> np.ndarray:
    """S contribution of every pair of readings of two groups, shape (len a, len b)."""
    dlog = a[0][:, None, :] - b[0][None, :, :]
    dphase = np.angle(np.exp(1j * (a[1][:, None, :] - b[1][None, :, :]))) / (np.pi / 2)
    return np.sum(dlog**2 + dphase**2, axis=-1)


def _choose(options: list[list[tuple[str, ...]]], amplitudes_deg: tuple[int, ...]) -> list[tuple[str, ...]]:
    """The combination of one reading per amplitude group with the least S plus penalties."""
    features = [_features(r, a) for r, a in zip(options, amplitudes_deg, strict=True)]
    shape = tuple(len(r) for r in options)
    total = np.zeros(shape)
    for g, f in enumerate(features):
        total += VANISHED_PENALTY * f[2].reshape([-1 if k == g else 1 for k in range(len(shape))])
    for a, b in itertools.combinations(range(len(shape)), 2):
        pair = _pair_spread(features[a], features[b])
        total += pair.reshape([shape[k] if k in (a, b) else 1 for k in range(len(shape))])
    best = np.unravel_index(int(np.argmin(total)), shape)
    return [options[g][i] for g, i in enumerate(best)]


def _table_rows(text: str, spec: TableSpec) -> list[str]:
    title = f"Table {spec.table}. "
    lines = text.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(title)]
    if not starts:
        raise DataError(f"{RAW_TEXT_RESOURCE}: no title line for Table {spec.table}")
    rows = []
    for line in lines[starts[-1] + 1 :]:
        if line.startswith("Table "):
            break
        if line[:1].isdigit():
            rows.append(line.strip())
    return rows


def parse_table(text: str, spec: TableSpec) -> pd.DataFrame:
    """Parse one Appendix-B table from the extracted text into tidy rows (see module doc).

    Rows are ordered by channel (the table's column order), input amplitude and ω.
    """
    rows = _table_rows(text, spec)
    n_groups = len(spec.input_amplitudes_deg)
    if len(rows) % n_groups:
        raise DataError(f"Table {spec.table}: {len(rows)} rows do not split into {n_groups} groups")
    n_freq = len(rows) // n_groups
    cells: dict[tuple[int, int], tuple[str, list[tuple[str, ...]]]] = {}
    for g, amplitude in enumerate(spec.input_amplitudes_deg):
        for k in range(n_freq):
            line = rows[g * n_freq + k]
            prefix = str(amplitude) if k == 0 else ""
            omega = line[len(prefix) : len(prefix) + 4]
            if not line.startswith(prefix) or not _OMEGA.fullmatch(omega):
                raise DataError(f"Table {spec.table}, row {line!r}: expected A={prefix or '(none)'} then ω")
            readings = row_readings(line[len(prefix) + 4 :])
            if not readings:
                raise DataError(f"Table {spec.table}, row {line!r}: no reading satisfies the rule")
            cells[g, k] = (omega, readings)

    records = []
    for k in range(n_freq):
        omegas = {cells[g, k][0] for g in range(n_groups)}
        if len(omegas) != 1:
            raise DataError(f"Table {spec.table}: frequency {k + 1} differs between groups: {omegas}")
        options = [cells[g, k][1] for g in range(n_groups)]
        chosen = _choose(options, spec.input_amplitudes_deg)
        for g, reading in enumerate(chosen):
            for c, channel in enumerate(spec.channels):
                records.append(
                    {
                        "tank": spec.tank,
                        "motion": spec.motion,
                        "input_amplitude_deg": spec.input_amplitudes_deg[g],
                        "omega_rad_s": float(cells[g, k][0]),
                        "channel": channel,
                        "output_amplitude": _number(reading[2 * c]),
                        "output_phase_deg": _number(reading[2 * c + 1]),
                        "output_unit": spec.units[c],
                        "source_table": spec.table,
                    }
                )
    table = pd.DataFrame.from_records(records, columns=list(COLUMNS))
    table["_channel"] = table["channel"].map({name: i for i, name in enumerate(spec.channels)})
    table = table.sort_values(["_channel", "input_amplitude_deg", "omega_rad_s"], kind="stable")
    return table.drop(columns="_channel").reset_index(drop=True)


def raw_text() -> str:
    """The verbatim Appendix-B text as extracted from the paper's web page."""
    return resources.files("ident.paper").joinpath(RAW_TEXT_RESOURCE).read_text(encoding="utf-8")


def parse_appendix_b(text: str | None = None) -> pd.DataFrame:
    """All of Tables A2–A5 as one tidy table (198 rows), table by table (see :func:`parse_table`)."""
    text = raw_text() if text is None else text
    return pd.concat([parse_table(text, spec) for spec in TABLES], ignore_index=True)


def appendix_b_csv_text() -> str:
    """Tables A2–A5 as CSV text in the harmonic format, numbers as the paper prints them
    (2.09, 230, −56.25): what ``cfd_data/appendix_b.csv`` holds."""
    return harmonic_csv_text(parse_appendix_b())
