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


@dataclass(frozen=True)
class History:
    """A sampled signal: times in s (strictly increasing) and values."""

    time: NDArray[np.float64]
    value: NDArray[np.float64]
    source: str
    unit: str | None = None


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
    """One history from restart segments: later segments replace the overlapping times."""
    if not segments:
        raise DataError("no history to join")
    ordered = sorted(segments, key=lambda h: h.time[0])
    times, values = [], []
    for k, segment in enumerate(ordered):
        end = ordered[k + 1].time[0] if k + 1 < len(ordered) else np.inf
        keep = segment.time < end
        times.append(segment.time[keep])
        values.append(segment.value[keep])
    joined = _check(np.concatenate(times), np.concatenate(values), " + ".join(h.source for h in ordered))
    return History(joined.time, joined.value, joined.source, ordered[0].unit)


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
            f"{source}, line {bad[0] + 2}, column {column!r}: {frame[column].iloc[bad[0]]!r} is not a number"
        )
    return values.to_numpy(float)


def read_starccm(path: str | os.PathLike[str], column: str) -> History:
    """A STAR-CCM+ monitor/plot CSV export (see the module docstring)."""
    path = Path(path)
    frame = load_csv(path, skipinitialspace=True)
    columns = [str(c) for c in frame.columns]
    time_column = _pick(columns, "Physical Time", str(path), "time")
    signal = _pick(columns, column, str(path), "signal")
    unit = re.search(r"\(([^()]*)\)\s*$", signal)
    history = _check(_numeric(frame, time_column, str(path)), _numeric(frame, signal, str(path)), str(path))
    unit_text = unit.group(1).replace("-", "*").replace(" ", "") if unit else None
    return History(history.time, history.value, history.source, {"N*m": "N*m", "Nm": "N*m"}.get(unit_text, unit_text))


def read_csv(path: str | os.PathLike[str], column: str, time_column: str = "time") -> History:
    """A generic CSV with a time column and named signal columns."""
    path = Path(path)
    frame = load_csv(path, skipinitialspace=True)
    columns = [str(c) for c in frame.columns]
    if time_column not in columns:
        raise DataError(f"{path}: no time column {time_column!r}; columns are {', '.join(map(repr, columns))}")
    if column not in columns:
        raise DataError(f"{path}: no column {column!r}; columns are {', '.join(map(repr, columns))}")
    return _check(_numeric(frame, time_column, str(path)), _numeric(frame, column, str(path)), str(path))


def _split_name(column: str) -> tuple[str | None, str]:
    kind, _, component = column.rpartition(".")
    return (kind or None), component


def _header_of(path: Path) -> list[str] | None:
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            text = line.strip()
            if text and not text.startswith("#"):
                return None
            fields = text.lstrip("#").split()
            if fields[:1] == ["Time"]:
                return fields
    return None


def _read_new_openfoam(path: Path, component: str) -> History:
    """Whitespace-separated columns under a ``# Time …`` header.

    Read with pandas' C parser; a file it cannot read cleanly is read again line by line, which
    names the line at fault.
    """
    header = _header_of(path)
    if header is not None and component in header[1:]:
        try:
            table = pd.read_csv(path, sep=r"\s+", comment="#", header=None, dtype=float, engine="c").to_numpy()
        except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
            table = None
        if table is not None and table.ndim == 2 and table.shape[1] == len(header):
            return _check(table[:, 0], table[:, header.index(component)], str(path))
    return _read_new_openfoam_by_line(path, component)


def _read_new_openfoam_by_line(path: Path, component: str) -> History:
    header: list[str] | None = None
    rows: list[list[float]] = []
    with open(path, encoding="utf-8") as handle:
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
    if component not in header[1:]:
        raise DataError(f"{path}: no column {component!r}; columns are {', '.join(header[1:])}")
    table = np.array(rows, dtype=float).reshape(-1, len(header))
    return _check(table[:, 0], table[:, header.index(component)], str(path))


_PARENTHESES_TO_SPACES = bytes.maketrans(b"()", b"  ")
_VECTOR = re.compile(r"\(\s*([^()\s]+)\s+([^()\s]+)\s+([^()\s]+)\s*\)")


def _old_openfoam_fast(path: Path, kind: str, name: str, axis: str) -> History | None:
    """Read only the needed columns of a regular old ``forces.dat`` with pandas, else None."""
    width = len(_first_data_line(path).replace("(", " ").replace(")", " ").split())
    if width not in (13, 19):
        return None
    per = (width - 1) // 6  # vectors per load: pressure, viscous[, porous]
    if name == "porous" and per < 3:
        return None
    offset = 1 + (0 if kind == "force" else 3 * per) + _AXES.index(axis)
    vectors = range(per) if name == "total" else [("pressure", "viscous", "porous").index(name)]
    columns = [offset + 3 * j for j in vectors]
    # bytes, not text: a 10⁶-sample file is 270 MB, and decoding it into a StringIO cost 2.5 s
    plain = Path(path).read_bytes().translate(_PARENTHESES_TO_SPACES)
    try:
        table = pd.read_csv(
            io.BytesIO(plain), sep=r"\s+", comment="#", header=None, usecols=[0, *columns], dtype=float
        ).to_numpy()
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    return _check(table[:, 0], table[:, 1:].sum(axis=1), str(path))


def _read_old_openfoam(path: Path, kind: str, component: str) -> History:
    """Parenthesised vectors; read by pandas, else line by line to name a bad line."""
    name, _, axis = component.rpartition("_")
    if name not in _COMPONENTS or axis not in _AXES:
        raise DataError(
            f"{path}: component must be one of {', '.join(_COMPONENTS)} with _x, _y or _z; got {component!r}"
        )
    fast = _old_openfoam_fast(path, kind, name, axis)
    if fast is not None:
        return fast
    times, values = [], []
    with open(path, encoding="utf-8") as handle:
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
            block = triples[:per] if kind == "force" else triples[per:]
            padded = np.vstack([block, np.zeros((3 - per, 3))])  # pressure, viscous, porous
            vector = padded.sum(axis=0) if name == "total" else padded[("pressure", "viscous", "porous").index(name)]
            times.append(time)
            values.append(vector[_AXES.index(axis)])
    return _check(np.array(times), np.array(values), str(path))


def _first_data_line(path: Path) -> str:
    """The first line that is neither blank nor a ``#`` comment, stripped ("" if none)."""
    with open(path, encoding="utf-8") as handle:
        return next((text for text in map(str.strip, handle) if text and not text.startswith("#")), "")


def _is_parenthesised(path: Path) -> bool:
    """Whether a ``.dat`` file is the old format, with vectors in parentheses."""
    return "(" in _first_data_line(path)


def read_openfoam(path: str | os.PathLike[str], column: str) -> History:
    """An OpenFOAM ``forces`` output: a ``.dat`` file or a run folder (see the module docstring)."""
    path = Path(path)
    kind, component = _split_name(column)
    if kind not in (None, "force", "moment"):
        raise DataError(f"{path}: an OpenFOAM column is force.<component> or moment.<component>, got {column!r}")
    if path.is_dir():
        starts = [d for d in path.iterdir() if d.is_dir() and re.fullmatch(r"[-+0-9.eE]+", d.name)]
        if not starts:
            raise DataError(f"{path}: no <startTime> folders in this forces output")
        files = []
        for folder in sorted(starts, key=lambda d: float(d.name)):
            candidates = [folder / f"{kind or 'force'}.dat", folder / "forces.dat"]
            found = next((c for c in candidates if c.is_file()), None)
            if found is None:
                raise DataError(f"{folder}: no {kind or 'force'}.dat or forces.dat")
            files.append(found)
        return join_segments([read_openfoam(f, column) for f in files])
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    if _is_parenthesised(path):
        return _read_old_openfoam(path, kind or "force", component)
    file_kind = "moment" if path.name.startswith("moment") else "force"
    if kind is not None and kind != file_kind:
        raise DataError(f"{path}: this is a {file_kind} file, but the column asks for {kind}")
    return _read_new_openfoam(path, component)


def read_history(
    paths: list[str | os.PathLike[str]], file_format: str, column: str, time_column: str = "time"
) -> History:
    """Read and join the files of one run in the given format."""
    if file_format not in FORMATS:
        raise DataError(f"--format must be one of {', '.join(FORMATS)}, got {file_format!r}")
    segments = []
    for path in paths:
        if file_format != "openfoam" and not Path(path).is_file():
            raise DataError(f"{path}: no such file")
        if file_format == "starccm":
            segments.append(read_starccm(path, column))
        elif file_format == "openfoam":
            segments.append(read_openfoam(path, column))
        else:
            segments.append(read_csv(path, column, time_column))
    return join_segments(segments)
