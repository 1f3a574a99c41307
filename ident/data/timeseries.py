"""Readers of CFD force and moment histories: STAR-CCM+ CSV, OpenFOAM ``forces``, generic CSV.

Each reader returns a :class:`History`: strictly increasing times (s) and one signal. Several
files of one run (restarts) are joined by :func:`join_segments`: the segments are ordered by
their first time, and where they overlap the later segment wins, because a restart re-computes
the times after its start.

Formats
-------
STAR-CCM+
    A plot or monitor export: a CSV whose quoted header names each column
    ``"<monitor>: <quantity> (<unit>)"``, such as ``"Physical Time: Physical Time (s)"`` and
    ``"Fz Monitor: Force (N)"``. The time column is the one named ``Physical Time``; the signal is
    the column given, by its full name or by a part of it that matches one column only.
OpenFOAM
    The ``forces`` function object. Current versions write
    ``postProcessing/<name>/<startTime>/force.dat`` and ``moment.dat``, whitespace-separated,
    with a comment header ``# Time total_x total_y total_z pressure_x …``; the signal is named
    ``force.total_z`` or ``moment.total_y`` (the prefix may be left out for a single file).
    Older versions write one ``forces.dat`` (recognised by its content) with parenthesised vectors
    ``t ((px py pz) (vx vy vz) (ox oy oz)) ((…moments…))`` (the porous triple is optional);
    ``total`` is their sum. A run folder ``postProcessing/<name>`` is read with all its
    ``<startTime>`` folders joined.
Generic CSV
    A header row, a time column (``--time-column``, default ``time``) and named columns.
"""

from __future__ import annotations

import io
import itertools
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ident._files import load_csv
from ident.errors import DataError

FORMATS = ("starccm", "openfoam", "csv")
_COMPONENTS = ("total", "pressure", "viscous", "porous")
_AXES = "xyz"
# A restart that begins more than this many time steps after the previous segment ends leaves a
# gap: the periods around it are not a continuous record, and extraction would fit across it.
_GAP_STEPS = 10


@dataclass(frozen=True)
class History:
    """A sampled signal: times in s (strictly increasing) and values."""

    time: NDArray[np.float64]
    value: NDArray[np.float64]
    source: str
    unit: str | None = None
    #: What the join of restart segments found suspect but could not refuse (a truncated segment).
    warnings: tuple[str, ...] = ()


def _check(time: NDArray, value: NDArray, source: str) -> History:
    if time.size < 2:
        raise DataError(f"{source}: fewer than two samples")
    bad = np.flatnonzero(~(np.isfinite(time) & np.isfinite(value)))
    if bad.size:
        raise DataError(f"{source}, sample {bad[0] + 1}: not a finite number")
    steps = np.diff(time)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise DataError(f"{source}, sample {k + 2}: time {time[k + 1]} does not increase (previous {time[k]})")
    return History(time=time, value=value, source=source)


def join_segments(segments: list[History]) -> History:
    """One history from restart segments: later segments replace the overlapping times.

    A gap between segments is refused. A restart that ends before the segment it replaces is
    kept, with a warning: it is what was computed last, but it may be a restart cut short.
    """
    if not segments:
        raise DataError("no history to join")
    ordered = sorted(segments, key=lambda h: h.time[0])
    units = {h.unit for h in ordered}
    if len(units) > 1:
        stated = ", ".join(f"{h.source}: {h.unit or 'no unit'}" for h in ordered)
        raise DataError(f"restart segments in different units, which ident cannot convert ({stated})")
    for earlier, later in itertools.pairwise(ordered):
        step = max(np.median(np.diff(earlier.time)), np.median(np.diff(later.time)))
        if later.time[0] - earlier.time[-1] > _GAP_STEPS * step:
            raise DataError(
                f"{later.source}: starts at t = {later.time[0]:g} s, {later.time[0] - earlier.time[-1]:g} s after "
                f"{earlier.source} ends; a gap in the history (restart from a later state?)"
            )
    warnings = []
    for k, later in enumerate(ordered[1:], 1):
        earlier = max(ordered[:k], key=lambda h: h.time[-1])
        step = np.median(np.diff(later.time))
        if earlier.time[-1] - later.time[-1] > _GAP_STEPS * step:
            short_by = earlier.time[-1] - later.time[-1]
            warnings.append(
                f"{later.source}: the restart ends at t = {later.time[-1]:g} s, {short_by:g} s "
                f"before {earlier.source}, which it replaces from t = {later.time[0]:g} s: a truncated restart "
                "segment? The later times of the earlier one are not used"
            )
    times, values = [], []
    for k, segment in enumerate(ordered):
        end = ordered[k + 1].time[0] if k + 1 < len(ordered) else np.inf
        keep = segment.time < end
        times.append(segment.time[keep])
        values.append(segment.value[keep])
    joined = _check(np.concatenate(times), np.concatenate(values), " + ".join(h.source for h in ordered))
    return History(joined.time, joined.value, joined.source, ordered[0].unit, tuple(warnings))


def _pick(columns: list[str], wanted: str, source: str, what: str) -> str:
    if wanted in columns:
        return wanted
    matches = [c for c in columns if wanted.lower() in c.lower()]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise DataError(f"{source}: no {what} column {wanted!r}; columns are {', '.join(map(repr, columns))}")
    raise DataError(f"{source}: {what} column {wanted!r} matches {', '.join(map(repr, matches))}; give the full name")


def _numeric(frame: pd.DataFrame, column: str, source: str) -> NDArray:
    values = pd.to_numeric(frame[column], errors="coerce")
    bad = np.flatnonzero(values.isna().to_numpy())
    if bad.size:
        raise DataError(
            f"{source}, line {bad[0] + 2}, column {column!r}: {str(frame[column].iloc[bad[0]])!r} is not a number"
        )
    return values.to_numpy(float)


def refuse_truncated(path: Path) -> None:
    """Refuse a file whose last line has no line end: a run still writing, or a copy cut short.

    Its last number may be cut in the middle ("1.23" of "1.2345e+02") and still read as a
    number, so the missing line end is the only sure sign.
    """
    with open(path, "rb") as handle:
        handle.seek(0, os.SEEK_END)
        if handle.tell() == 0:
            return
        handle.seek(-1, os.SEEK_END)
        if handle.read(1) == b"\n":
            return
        handle.seek(0)
        lines = sum(block.count(b"\n") for block in iter(lambda: handle.read(1 << 20), b"")) + 1
    raise DataError(f"{path}, line {lines}: the last line is truncated (no line end); is the run still writing?")


# Units that a header may state, as (the unit ident stores, the factor to it).
_UNITS = {
    "N": ("N", 1.0),
    "kN": ("N", 1e3),
    "N*m": ("N*m", 1.0),
    "Nm": ("N*m", 1.0),
    "kN*m": ("N*m", 1e3),
    "kNm": ("N*m", 1e3),
}


def _stated_unit(header: str) -> str | None:
    """The unit in a STAR-CCM+ header's trailing parentheses, spelled as ident spells it."""
    found = re.search(r"\(([^()]*)\)\s*$", header)
    if not found:
        return None
    unit = found.group(1).replace(" ", "")
    for separator in "-.·":  # N-m, N.m, N·m all mean N*m
        unit = unit.replace(separator, "*")
    return unit


def _in_si(history: History, unit: str | None) -> History:
    """The history in N or N·m where its header states kN or kN·m; other units pass unchanged."""
    stored, factor = _UNITS.get(unit or "", (unit, 1.0))
    return History(history.time, history.value * factor, history.source, stored)


def _table_columns(path: Path, columns: list[str], time_column: str, starccm: bool) -> dict[str, History]:
    """Columns of one CSV (STAR-CCM+ export or generic), read once."""
    frame = load_csv(path, skipinitialspace=True)
    names = [str(c) for c in frame.columns]
    if starccm:
        time_name = _pick(names, "Physical Time", str(path), "time")
    elif time_column in names:
        time_name = time_column
    else:
        raise DataError(f"{path}: no time column {time_column!r}; columns are {', '.join(map(repr, names))}")
    time = _numeric(frame, time_name, str(path))
    histories = {}
    for column in columns:
        if starccm:
            signal = _pick(names, column, str(path), "signal")
        elif column in names:
            signal = column
        else:
            raise DataError(f"{path}: no column {column!r}; columns are {', '.join(map(repr, names))}")
        history = _check(time, _numeric(frame, signal, str(path)), str(path))
        histories[column] = _in_si(history, _stated_unit(signal)) if starccm else history
    return histories


def read_starccm(path: str | os.PathLike[str], column: str) -> History:
    """A STAR-CCM+ monitor/plot CSV export (see the module docstring); kN and kN·m become N, N·m."""
    return _table_columns(Path(path), [column], "time", starccm=True)[column]


def read_csv(path: str | os.PathLike[str], column: str, time_column: str = "time") -> History:
    """A generic CSV with a time column and named signal columns."""
    return _table_columns(Path(path), [column], time_column, starccm=False)[column]


def _split_name(column: str) -> tuple[str | None, str]:
    kind, _, component = column.rpartition(".")
    return (kind or None), component


def _header_of(path: Path) -> list[str] | None:
    with open(path, encoding="utf-8-sig") as handle:  # a BOM is not data
        for line in handle:
            text = line.strip()
            if text and not text.startswith("#"):
                return None
            fields = text.lstrip("#").split()
            if fields[:1] == ["Time"]:
                return fields
    return None


def _read_new_openfoam(path: Path, components: list[str]) -> dict[str, History]:
    """Whitespace-separated columns under a ``# Time …`` header, read once for all ``components``.

    Read with pandas' C parser; a file it cannot read cleanly is read again line by line, which
    names the line at fault.
    """
    header = _header_of(path)
    table = None
    if header is not None and all(c in header[1:] for c in components):
        try:
            table = pd.read_csv(path, sep=r"\s+", comment="#", header=None, dtype=float, engine="c").to_numpy()
        except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
            table = None
        if table is not None and (table.ndim != 2 or table.shape[1] != len(header)):
            table = None
    if table is None:
        header, table = _read_new_openfoam_by_line(path, components)
    return {c: _check(table[:, 0], table[:, header.index(c)], str(path)) for c in components}


def _read_new_openfoam_by_line(path: Path, components: list[str]) -> tuple[list[str], NDArray]:
    header: list[str] | None = None
    rows: list[list[float]] = []
    with open(path, encoding="utf-8-sig") as handle:  # a BOM is not data
        for number, line in enumerate(handle, start=1):
            text = line.strip()
            if not text:
                continue
            if text.startswith("#"):
                fields = text.lstrip("#").split()
                if fields[:1] == ["Time"]:
                    header = fields
                continue
            if header is None:
                raise DataError(f"{path}, line {number}: data before the '# Time …' header")
            try:
                values = [float(v) for v in text.split()]
            except ValueError:
                raise DataError(f"{path}, line {number}: cannot read {text[:40]!r} as numbers") from None
            if len(values) != len(header):
                raise DataError(f"{path}, line {number}: {len(values)} fields, the header names {len(header)}")
            rows.append(values)
    if header is None:
        raise DataError(f"{path}: no '# Time …' header line")
    for component in components:
        if component not in header[1:]:
            raise DataError(f"{path}: no column {component!r}; columns are {', '.join(header[1:])}")
    return header, np.array(rows, dtype=float).reshape(-1, len(header))


_PARENTHESES_TO_SPACES = bytes.maketrans(b"()", b"  ")
_VECTOR = re.compile(r"\(\s*([^()\s]+)\s+([^()\s]+)\s+([^()\s]+)\s*\)")


def _old_component(path: Path, column: str) -> tuple[str, str, str]:
    """(kind, name, axis) of an old-format column such as ``moment.viscous_y``."""
    kind, component = _split_name(column)
    name, _, axis = component.rpartition("_")
    if name not in _COMPONENTS or axis not in _AXES:
        raise DataError(
            f"{path}: component must be one of {', '.join(_COMPONENTS)} with _x, _y or _z; got {component!r}"
        )
    return kind or "force", name, axis


def _old_vectors(table: NDArray, per: int, kind: str, name: str, axis: str) -> NDArray:
    """The signal of (kind, name, axis) from rows ``t, p, v[, o]`` (forces) then moments, 3 each."""
    offset = 1 + (0 if kind == "force" else 3 * per) + _AXES.index(axis)
    if name == "total":
        return table[:, [offset + 3 * j for j in range(per)]].sum(axis=1)
    j = ("pressure", "viscous", "porous").index(name)
    return table[:, offset + 3 * j] if j < per else np.zeros(table.shape[0])


def _old_openfoam_table(path: Path) -> tuple[NDArray, int]:
    """All numbers of an old ``forces.dat`` as rows, and the vectors per load (2 or 3)."""
    width = len(_first_data_line(path).replace("(", " ").replace(")", " ").split())
    if width in (13, 19):
        # bytes, not text: a long history is hundreds of MB, and decoding it into a StringIO would copy it
        plain = Path(path).read_bytes().translate(_PARENTHESES_TO_SPACES)
        try:
            table = pd.read_csv(io.BytesIO(plain), sep=r"\s+", comment="#", header=None, dtype=float).to_numpy()
        except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
            table = None
        if table is not None and table.ndim == 2 and table.shape[1] == width:
            return table, (width - 1) // 6
    return _old_openfoam_by_line(path)


def _old_openfoam_by_line(path: Path) -> tuple[NDArray, int]:
    """Line by line, to name the line at fault; the porous vector is zero where it is absent."""
    rows = []
    with open(path, encoding="utf-8-sig") as handle:  # a BOM is not data
        for number, line in enumerate(handle, start=1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            head, _, rest = text.partition("(")
            vectors = _VECTOR.findall("(" + rest)
            if len(vectors) not in (4, 6):
                raise DataError(f"{path}, line {number}: expected ((p)(v)[(o)]) ((p)(v)[(o)]) vectors")
            try:
                time = float(head)
                triples = np.array(vectors, dtype=float)
            except ValueError:
                raise DataError(f"{path}, line {number}: cannot read {text[:40]!r} as numbers") from None
            per = len(vectors) // 2
            zero = np.zeros((3 - per, 3))
            rows.append(np.concatenate([[time], *np.vstack([triples[:per], zero]), *np.vstack([triples[per:], zero])]))
    if not rows:
        return np.zeros((0, 19)), 3
    return np.array(rows), 3


def _read_old_openfoam(path: Path, columns: list[str]) -> dict[str, History]:
    """Parenthesised vectors, read once for all ``columns``."""
    wanted = {column: _old_component(path, column) for column in columns}
    table, per = _old_openfoam_table(path)
    return {
        column: _check(table[:, 0], _old_vectors(table, per, *parts), str(path)) for column, parts in wanted.items()
    }


def _first_data_line(path: Path) -> str:
    """The first line that is neither blank nor a ``#`` comment, stripped ("" if none)."""
    with open(path, encoding="utf-8-sig") as handle:  # a BOM is not data
        return next((text for text in map(str.strip, handle) if text and not text.startswith("#")), "")


def _is_parenthesised(path: Path) -> bool:
    """Whether a ``.dat`` file is the old format, with vectors in parentheses."""
    return "(" in _first_data_line(path)


def _openfoam_file(path: Path, columns: list[str]) -> dict[str, History]:
    """The columns of one OpenFOAM ``.dat`` file, read once."""
    refuse_truncated(path)
    if _is_parenthesised(path):
        return _read_old_openfoam(path, columns)
    file_kind = "moment" if path.name.startswith("moment") else "force"
    components = {}
    for column in columns:
        kind, component = _split_name(column)
        if kind is not None and kind != file_kind:
            raise DataError(f"{path}: this is a {file_kind} file, but the column asks for {kind}")
        components[column] = component
    histories = _read_new_openfoam(path, sorted(set(components.values())))
    return {column: histories[component] for column, component in components.items()}


def _openfoam_columns(path: Path, columns: list[str]) -> dict[str, History]:
    """The columns of an OpenFOAM ``.dat`` file or run folder; each file is read once."""
    for column in columns:
        if _split_name(column)[0] not in (None, "force", "moment"):
            raise DataError(f"{path}: an OpenFOAM column is force.<component> or moment.<component>, got {column!r}")
    if not path.is_dir():
        if not path.is_file():
            raise DataError(f"{path}: no such file")
        return _openfoam_file(path, columns)
    starts = [d for d in path.iterdir() if d.is_dir() and re.fullmatch(r"[-+0-9.eE]+", d.name)]
    if not starts:
        raise DataError(f"{path}: no <startTime> folders in this forces output")
    segments: dict[str, list[History]] = {column: [] for column in columns}
    for folder in sorted(starts, key=lambda d: float(d.name)):
        by_file: dict[Path, list[str]] = {}
        for column in columns:
            kind = _split_name(column)[0] or "force"
            candidates = [folder / f"{kind}.dat", folder / "forces.dat"]
            found = next((c for c in candidates if c.is_file()), None)
            if found is None:
                raise DataError(f"{folder}: no {kind}.dat or forces.dat")
            by_file.setdefault(found, []).append(column)
        for file, wanted in by_file.items():
            for column, history in _openfoam_file(file, wanted).items():
                segments[column].append(history)
    return {column: join_segments(parts) for column, parts in segments.items()}


def read_openfoam(path: str | os.PathLike[str], column: str) -> History:
    """An OpenFOAM ``forces`` output: a ``.dat`` file or a run folder (see the module docstring)."""
    return _openfoam_columns(Path(path), [column])[column]


def read_histories(
    paths: list[str | os.PathLike[str]], file_format: str, columns: list[str], time_column: str = "time"
) -> dict[str, History]:
    """Read and join the files of one run in the given format, each file once for all ``columns``.

    Returns
    -------
    dict
        ``{column: History}``, each the restart segments of ``paths`` joined
        (:func:`join_segments`).
    """
    if file_format not in FORMATS:
        raise DataError(f"{{f}} must be one of {', '.join(FORMATS)}, got {file_format!r}", f="file_format")
    columns = list(dict.fromkeys(columns))
    segments: dict[str, list[History]] = {column: [] for column in columns}
    for path in map(Path, paths):
        if file_format == "openfoam":
            histories = _openfoam_columns(path, columns)
        elif not path.is_file():
            raise DataError(f"{path}: no such file")
        else:
            refuse_truncated(path)
            histories = _table_columns(path, columns, time_column, starccm=file_format == "starccm")
        for column, history in histories.items():
            segments[column].append(history)
    return {column: join_segments(parts) for column, parts in segments.items()}


def read_history(
    paths: list[str | os.PathLike[str]], file_format: str, column: str, time_column: str = "time"
) -> History:
    """Read and join the files of one run in the given format (one column of :func:`read_histories`)."""
    return read_histories(paths, file_format, [column], time_column)[column]
