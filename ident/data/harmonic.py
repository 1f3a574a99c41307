"""Load harmonic data and turn it into complex frequency responses.

The complex response of one row is

.. math:: G = \\frac{A_F}{A\\,\\pi/180}\\, e^{j\\varphi},

the load per radian of attitude, with the phase convention of :mod:`ident.data.schema`.

Per-frequency mean
------------------
Where several input amplitudes were run at one ω, :func:`frequency_means` averages them. The
default is the *complex* mean :math:`\\bar G(\\omega) = \\frac1n\\sum_i G_i`. It is the point an
unweighted least-squares fit actually targets, because
:math:`\\sum_i |G_i - \\hat G|^2 = n|\\bar G - \\hat G|^2 + \\sum_i |G_i - \\bar G|^2`, so fitting all
rows and fitting the complex means give the same model. The *polar* mean (mean magnitude, mean
phase) keeps the magnitude where the phase drifts with amplitude, whereas the complex mean
shrinks it by the phase scatter; it is kept for r̄σ-style magnitude statistics and comparison.
"""

from __future__ import annotations

import os
from typing import Literal, get_args, get_origin

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from pydantic import ValidationError

from ident._files import load_csv
from ident._validation import first_error
from ident.data.schema import AMPLITUDE_RANGE, COLUMNS, HarmonicRow
from ident.errors import DataError

KEY = ("tank", "channel", "input_amplitude_deg", "omega_rad_s")


NUMERIC = tuple(name for name, info in HarmonicRow.model_fields.items() if info.annotation is float)
_PLAIN_NUMBER = r"^[0-9eE+\-.]+$"  # what float() and pydantic read alike; anything else goes to pydantic


def _validate_row(raw: dict[str, object], line: int, source: str) -> None:
    """One row through :class:`HarmonicRow`, raising the row's first error as a :class:`DataError`."""
    for field, value in raw.items():
        if value is None or (isinstance(value, float) and np.isnan(value)) or str(value).strip() == "":
            raise DataError(f"{source}, line {line}, field {field}: empty cell")
        if field in NUMERIC and isinstance(value, str) and value.strip().lower() in {"nan", "inf", "-inf", "+inf"}:
            raise DataError(f"{source}, line {line}, field {field}: {value.strip()!r} is not a finite number")
    try:
        HarmonicRow.model_validate(raw)
    except ValidationError as exc:
        field, message = first_error(exc, "(row)")
        raise DataError(f"{source}, line {line}, field {field}: {message} (got {raw.get(field, '')!r})") from None


def _inside_bounds(field: str, values: NDArray) -> NDArray[np.bool_]:
    """Where ``values`` meet the ``gt``/``ge``/``le``/``lt`` bounds that :class:`HarmonicRow` declares,
    and, for ``output_amplitude``, its own validator: 0, or within :data:`AMPLITUDE_RANGE`."""
    inside = np.isfinite(values)
    for bound in HarmonicRow.model_fields[field].metadata:
        for name, compare in (("gt", np.greater), ("ge", np.greater_equal), ("lt", np.less), ("le", np.less_equal)):
            if getattr(bound, name, None) is not None:
                inside &= compare(values, getattr(bound, name))
    if field == "output_amplitude":
        inside &= (values == 0) | ((values >= AMPLITUDE_RANGE[0]) & (values <= AMPLITUDE_RANGE[1]))
    return inside


def _read_names(field: str, names: pd.Index) -> tuple[NDArray[np.bool_], pd.Index]:
    """Which of a name column's distinct ``names`` :class:`HarmonicRow` accepts, and each as it
    reads it: a fixed set's names (motion) must be one of the set, as they are; a free name
    (tank, channel, unit, table) is stripped, and must not be empty."""
    annotation = HarmonicRow.model_fields[field].annotation
    if get_origin(annotation) is Literal:
        return np.asarray(names.isin(get_args(annotation)), dtype=bool), names
    stripped = names.str.strip()
    return np.asarray(stripped != "", dtype=bool), stripped


_NOT_PLAIN = str.maketrans("", "", "0123456789eE+-.")


def _plain(column: pd.Series) -> NDArray[np.bool_]:
    """Where a cell's text is a plain number (:data:`_PLAIN_NUMBER`): in one pass over the joined
    column when every cell is (the common case: C speed, 4·10⁶ cells in 0.1 s), else cell by cell.
    An empty cell is not plain, and is flagged by its missing value."""
    if not "".join(column.tolist()).translate(_NOT_PLAIN):  # a list: iterating a Series is slow
        return np.ones(len(column), dtype=bool)
    return column.str.match(_PLAIN_NUMBER).to_numpy(bool)


def _read_numbers(path: str | os.PathLike[str]) -> pd.DataFrame | None:
    """The file with its number columns parsed by pandas' C reader (10× faster than text, then
    :func:`pandas.to_numeric`), or None where a number cell is not a number or the columns are
    not :data:`COLUMNS`: the text path then finds the fault and words it."""
    try:
        frame = load_csv(
            path,
            dtype={c: (float if c in NUMERIC else "category") for c in COLUMNS},  # a name: codes, once
            keep_default_na=False,
            skipinitialspace=True,
        )
    except (ValueError, TypeError):  # a number cell that is not a number
        return None
    return frame if list(frame.columns) == list(COLUMNS) else None


def _checked_numbers(frame: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, NDArray]] | None:
    """``frame`` (from :func:`_read_numbers`) typed as :func:`_typed_columns` types it, or None
    where any row would be flagged: such a file takes the text path, for its messages. With it,
    each name column as integer codes (for :func:`_checked_table`)."""
    typed, name_codes = {}, {}
    for field in COLUMNS:
        column = frame[field]
        if field in NUMERIC:
            values = column.to_numpy(float)
            if not _inside_bounds(field, values).all():
                return None
            typed[field] = values
        else:
            codes = column.cat.codes.to_numpy()
            names = column.cat.categories
            # pandas reads categories that all look like numbers as numbers ("00" as 0): text path
            if not all(isinstance(name, str) for name in names) or (codes.size and codes.min() < 0):
                return None  # or a missing cell
            accepted, names = _read_names(field, names)
            if not accepted[np.bincount(codes, minlength=len(names)) > 0].all():  # of the names that rows hold
                return None
            unique, index = np.unique(np.asarray(names, dtype=object), return_inverse=True)  # names stripped alike
            name_codes[field] = index[codes]
            typed[field] = unique[name_codes[field]]
    return pd.DataFrame(typed, columns=list(COLUMNS)), name_codes


def _typed_columns(cells: pd.DataFrame) -> tuple[pd.DataFrame, NDArray[np.bool_]]:
    """The table typed column by column, and the rows that a column check cannot vouch for.

    A row that is not flagged passes :class:`HarmonicRow` (the checks here are its constraints,
    or stricter) and gets the same values: floats by ``float()``, names stripped. A flagged row
    is checked by :func:`_validate_row`, so errors read exactly as the row model words them.
    This is O(N) in vectorised pandas, where a pydantic object per row took 6–10 s on 3·10⁵ rows.
    """
    missing = cells.isna().to_numpy()
    text = cells.astype(str)
    suspect = missing.any(axis=1)
    typed = {}
    for field in COLUMNS:
        column = text[field]
        if field in NUMERIC:
            # pandas parses decimal text correctly rounded, as float() does; anything else is NaN
            # here and, not being a plain number, goes to the per-row check
            values = pd.to_numeric(column, errors="coerce").to_numpy(float)
            suspect |= ~(_inside_bounds(field, values) & _plain(column))
            typed[field] = values
        else:
            codes, names = pd.factorize(column)  # a name column holds a few names: check each once
            accepted, read = _read_names(field, pd.Index(names))
            suspect |= ~accepted[codes]
            typed[field] = np.asarray(read, dtype=object)[codes]
    return pd.DataFrame(typed, columns=list(COLUMNS)), suspect


def validate_frame(frame: pd.DataFrame, source: str = "<data>") -> pd.DataFrame:
    """Validate a table of raw cells against :class:`HarmonicRow` and return typed data.

    Raises
    ------
    DataError
        naming ``source``, the line (the header is line 1) and the field at fault.
    """
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise DataError(f"{source}: missing column(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}")
    extra = [c for c in frame.columns if c not in COLUMNS]
    if extra:
        raise DataError(f"{source}: unknown column(s) {', '.join(map(str, extra))}; expected {', '.join(COLUMNS)}")
    if frame.empty:
        raise DataError(f"{source}: no data rows")
    cells = frame[list(COLUMNS)].reset_index(drop=True)
    data, suspect = _typed_columns(cells)
    for index in np.flatnonzero(suspect):  # the per-row check, with its messages, where a column check doubts
        _validate_row(cells.iloc[index].to_dict(), index + 2, source)
    return _checked_table(data, source)


def joined_codes(left: NDArray, right: NDArray) -> NDArray[np.int64]:
    """One integer code per distinct (left, right) pair of integer codes; renumbered where the
    product could overflow."""
    span = int(right.max(initial=0)) + 1
    if (int(left.max(initial=0)) + 1) * span < 2**62:
        return left.astype(np.int64) * span + right
    return pd.MultiIndex.from_arrays([left, right]).factorize()[0]


def name_codes(table: pd.DataFrame, fields: tuple[str, ...] = ("tank", "motion", "channel")) -> dict[str, NDArray]:
    """Each name column of ``table`` as integer codes (:func:`pandas.factorize`): what the reader
    hands over where it has them, and what the checks and groupings run on."""
    return {f: pd.factorize(table[f])[0] for f in fields}


def rows_by_code(codes: NDArray) -> list[NDArray[np.intp]]:
    """The row indices of each distinct code, groups in the order of their first row, rows in
    file order: a groupby on integers, without hashing names again."""
    order = np.argsort(codes, kind="stable")
    bounds = np.append(np.flatnonzero(np.diff(codes[order], prepend=-1)), order.size)
    groups = [order[bounds[g] : bounds[g + 1]] for g in range(bounds.size - 1)]
    return sorted(groups, key=lambda rows: rows[0])


def _checked_table(data: pd.DataFrame, source: str, name_codes: dict[str, NDArray] | None = None) -> pd.DataFrame:
    """``data`` (typed, every row valid) checked as a table: no duplicate rows, one unit and
    motion per channel, a channel with a response.

    ``name_codes``: the tank and channel columns as integer codes, where the reader has them
    (:func:`_checked_numbers`); hashing 4·10⁶ names again takes 0.3 s a column. The checks run
    on integer codes, which is what ``DataFrame.duplicated`` and ``groupby`` do inside.
    """
    codes = dict(name_codes or {})
    for field in KEY:
        if field not in codes:
            values = data[field].to_numpy()
            # valid amplitudes and frequencies are finite and > 0: equal values, equal bits, and
            # integers hash faster than floats (4·10⁶ amplitudes: 0.5 s → 0.35 s)
            codes[field] = pd.factorize(values.view(np.int64) if values.dtype == np.float64 else values)[0]

    pair = joined_codes(codes["tank"], codes["channel"])
    key = joined_codes(joined_codes(pair, codes["input_amplitude_deg"]), codes["omega_rad_s"])
    duplicated = pd.Series(key).duplicated(keep="first").to_numpy()
    if duplicated.any():
        line = int(np.flatnonzero(duplicated)[0]) + 2
        raise DataError(
            f"{source}, line {line}: duplicate row for the same tank, channel, input_amplitude_deg and omega_rad_s"
        )
    for rows in rows_by_code(pair):  # channels in file order
        tank, channel = data["tank"].iat[rows[0]], data["channel"].iat[rows[0]]
        for field in ("output_unit", "motion"):
            # on the reader's codes where it has them: comparing 4·10⁶ names takes 0.2 s a column
            values = (codes[field] if field in codes else data[field].to_numpy())[rows]
            differ = values != values[0]
            if differ.any():
                line = int(rows[np.argmax(differ)]) + 2
                mixed = sorted(set(data[field].to_numpy()[rows]))
                raise DataError(f"{source}, line {line}, field {field}: {tank}/{channel} mixes {mixed}")
        if not data["output_amplitude"].to_numpy()[rows].any():
            raise DataError(
                f"{source}, line {int(rows[0]) + 2}, field output_amplitude: every row of {tank}/{channel} "
                "is 0: a channel without a response has nothing to identify (leave it out)"
            )
    return data


def load_harmonic_csv(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Load and validate a harmonic CSV in the Appendix-B format.

    Parameters
    ----------
    path
        CSV file with exactly the columns of :data:`ident.data.schema.COLUMNS`.

    Returns
    -------
    pandas.DataFrame
        One validated row per (tank, channel, input amplitude, ω), in file order.
    """
    return load_harmonic_table(path)[0]


def load_harmonic_table(path: str | os.PathLike[str]) -> tuple[pd.DataFrame, dict[str, NDArray]]:
    """:func:`load_harmonic_csv`, with the tank, motion and channel columns as integer codes
    (:func:`name_codes`): the fast reader has them, so a 4·10⁶-row table is not hashed again."""
    source = str(path)
    numbers = _read_numbers(path)
    typed = None if numbers is None or numbers.empty else _checked_numbers(numbers)
    if typed is not None:  # every cell as HarmonicRow reads it: the table checks remain
        table, codes = typed
        return _checked_table(table, source, codes), {f: codes[f] for f in ("tank", "motion", "channel")}
    raw = load_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    table = validate_frame(raw, source)
    return table, name_codes(table)


def select_channel(data: pd.DataFrame, tank: str, channel: str, source: str = "<data>") -> pd.DataFrame:
    """The rows of one tank and channel, sorted by input amplitude then ω."""
    index = np.flatnonzero(((data["tank"] == tank) & (data["channel"] == channel)).to_numpy(bool))
    if index.size == 0:
        pairs = [(str(t), str(c)) for t, c in data[["tank", "channel"]].drop_duplicates().itertuples(index=False)]
        available = ", ".join(f"{t}/{c}" for t, c in pairs)
        # names are exact here; DataSource.resolve reads another case and suggests near misses
        raise DataError(f"{source}: no rows for tank {tank!r}, channel {channel!r}; the file holds {available}")
    return channel_frame(data, index)


def channel_frame(data: pd.DataFrame, index: NDArray[np.intp]) -> pd.DataFrame:
    """The rows ``index`` (in file order) of one channel, sorted by input amplitude then ω; ties
    keep their file order (:func:`numpy.lexsort` is stable)."""
    amplitude = data["input_amplitude_deg"].to_numpy(float)[index]
    omega = data["omega_rad_s"].to_numpy(float)[index]
    return data.take(index[np.lexsort((omega, amplitude))]).reset_index(drop=True)


def unit_phasor(phase_deg: ArrayLike) -> NDArray[np.complex128]:
    """:math:`e^{j\\varphi}` for phases in degrees, exact at whole multiples of 90°.

    ``np.exp(1j * np.deg2rad(180))`` has an imaginary part of 1.2·10⁻¹⁶: a load measured in
    phase (0°) or in antiphase (180°), as Fsz and Msx are, would carry a quadrature part that
    the fits then model. Here the phase is split into whole quarter turns, applied exactly, and
    a rest within ±45°.

    Examples
    --------
    >>> unit_phasor([180.0, -90.0, 45.0]).round(12).tolist()
    [(-1+0j), -1j, (0.707106781187+0.707106781187j)]
    """
    degrees = np.asarray(phase_deg, dtype=float)
    quarters = np.round(degrees / 90.0)
    rest = np.deg2rad(degrees - 90.0 * quarters)
    turns = np.array([1.0, 1j, -1.0, -1j])[(quarters % 4).astype(int)]
    return turns * (np.cos(rest) + 1j * np.sin(rest))


def complex_response(rows: pd.DataFrame) -> NDArray[np.complex128]:
    """Complex response G (output unit per rad) of each row, see the module docstring."""
    gain = rows["output_amplitude"].to_numpy(float) / np.deg2rad(rows["input_amplitude_deg"].to_numpy(float))
    return gain * unit_phasor(rows["output_phase_deg"].to_numpy(float))


class FrequencyGroups:
    """The rows of each distinct frequency, found by one sort: per-frequency sums and means then
    cost O(N log N) with :func:`numpy.bincount`, not a pass over the rows per frequency."""

    def __init__(self, omega: ArrayLike) -> None:
        found = np.unique(np.asarray(omega, dtype=float), return_inverse=True, return_counts=True)
        # the distinct frequencies (ascending), each row's index into them, and each one's rows
        self.omega, self.index, counts = found
        self.counts = counts.astype(float)

    def sum(self, values: ArrayLike) -> NDArray:
        """The sum of ``values`` (real or complex, one per row) at each frequency, ascending."""
        values = np.asarray(values)
        total = np.bincount(self.index, weights=values.real)
        return total + 1j * np.bincount(self.index, weights=values.imag) if np.iscomplexobj(values) else total

    def mean(self, values: ArrayLike) -> NDArray:
        """The mean of ``values`` at each frequency, ascending."""
        return self.sum(values) / self.counts


def frequency_means(rows: pd.DataFrame, kind: Literal["complex", "polar"] = "complex") -> pd.DataFrame:
    """Mean response over input amplitudes at each ω of one channel.

    Returns a frame with columns ``omega_rad_s``, ``G`` (complex, output unit per rad) and
    ``n`` (amplitudes averaged), sorted by ω.
    """
    if kind not in ("complex", "polar"):
        raise ValueError(f"kind must be 'complex' or 'polar', got {kind!r}")
    omega = rows["omega_rad_s"].to_numpy(float)
    g = complex_response(rows)
    groups = FrequencyGroups(omega)
    if kind == "complex":
        mean = groups.mean(g)
    else:
        mean = groups.mean(np.abs(g)) * np.exp(1j * np.angle(groups.mean(np.exp(1j * np.angle(g)))))
    return pd.DataFrame({"omega_rad_s": groups.omega, "G": mean.astype(complex), "n": groups.counts.astype(int)})


def _cell(value: object) -> str:
    if isinstance(value, float):
        return np.format_float_positional(value, trim="-")
    return str(value)


def harmonic_csv_text(table: pd.DataFrame) -> str:
    """A harmonic table as CSV text: the schema's columns, numbers in their shortest form, quoted where needed."""
    lines = [",".join(COLUMNS)]
    lines += [",".join(_quoted(_cell(v)) for v in row) for row in table[list(COLUMNS)].itertuples(index=False)]
    return "\n".join(lines) + "\n"


def _quoted(cell: str) -> str:
    """RFC 4180 quoting where a reader would split the cell: a comma, a quote, or a line break.

    The csv module's minimal quoting looks at its own line terminator only, and leaves a lone
    ``\\r`` bare, which readers take for the end of the row.
    """
    if any(character in cell for character in ',"\r\n'):
        return '"' + cell.replace('"', '""') + '"'
    return cell


#: A group whose phases all lie within ±π "degrees" but not all near zero looks like radians.
_RADIAN_LIMIT_DEG = np.pi
_NOT_ZERO_DEG = 0.1
#: Input amplitudes all below this (degrees) read as radians: 10° is 0.1745 rad.
_SMALL_AMPLITUDE_DEG = 1.0


def phase_unit_warnings(
    table: pd.DataFrame, source: str = "<data>", codes: dict[str, NDArray] | None = None
) -> list[str]:
    """Warnings for phases, or input amplitudes, that look as if they were written in radians.

    The CSV's ``output_phase_deg`` is in degrees. A (tank, channel, amplitude) group whose
    phases all lie within ±π, some of them clearly non-zero, reads naturally as radians; the
    warning is stronger when the other amplitudes of the same channel do not (one group
    converted and the rest not). So does a channel whose phases all lie within 0…2π (radians
    written from 0 to a full turn), and a file whose input amplitudes are all below
    :data:`_SMALL_AMPLITUDE_DEG`. Real data with all phases within ±3.14° exist (a nearly
    static load), so this warns and does not refuse.
    """
    warnings = []
    codes = codes or name_codes(table, ("tank", "channel"))
    all_phases = table["output_phase_deg"].to_numpy(float)
    all_amplitudes = table["input_amplitude_deg"].to_numpy(float)
    for index in rows_by_code(joined_codes(codes["tank"], codes["channel"])):  # channels in file order
        tank, channel = table["tank"].iat[index[0]], table["channel"].iat[index[0]]
        signed = all_phases[index]
        # the largest |phase| of each amplitude, by a sort, not a groupby (hashing 4·10⁶ floats
        # takes 1 s): a dense sweep has 10⁵ amplitudes
        amplitudes, of_row = np.unique(all_amplitudes[index], return_inverse=True)
        peak = np.zeros(amplitudes.size)
        np.maximum.at(peak, of_row, np.abs(signed))
        small = (peak <= _RADIAN_LIMIT_DEG) & (peak >= _NOT_ZERO_DEG)
        if not small.any() and signed.min() >= 0 and _RADIAN_LIMIT_DEG < signed.max() <= 2 * np.pi:
            warnings.append(
                f"{source}, line {int(index[0]) + 2}: every phase of {tank}/{channel} lies within 0…2π (at most "
                f"{signed.max():.3g}°): are they radians? output_phase_deg is in degrees"
            )
        if not small.any():
            continue
        first_line = int(index[np.argmax(small[of_row])]) + 2
        if not small.all() and bool((peak[~small] > 10.0).any()):
            listed = ", ".join(f"{a:g}°" for a in amplitudes[small])
            warnings.append(
                f"{source}, line {first_line}: {tank}/{channel} at A = {listed} has every phase within ±π "
                "while its other amplitudes reach past 10°: radians among degrees? output_phase_deg is in degrees"
            )
        elif small.all():
            warnings.append(
                f"{source}, line {first_line}: every phase of {tank}/{channel} lies within ±π (at most "
                f"{peak.max():.3g}°): are they radians? output_phase_deg is in degrees"
            )
    amplitudes = table["input_amplitude_deg"].to_numpy(float)
    if amplitudes.size and amplitudes.max() < _SMALL_AMPLITUDE_DEG:
        warnings.append(
            f"{source}, line 2: every input amplitude is below {_SMALL_AMPLITUDE_DEG:g}° (at most "
            f"{amplitudes.max():.4g}°): are they radians? input_amplitude_deg is in degrees"
        )
    return warnings
