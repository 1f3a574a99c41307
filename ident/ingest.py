"""From CFD history files to rows of a harmonic CSV (the Appendix-B format).

:func:`ingest` reads the files of one run, extracts the amplitude and phase at ω
(:mod:`ident.data.extraction`) and appends one row to a harmonic CSV. Existing rows are never
lost: a row with the same tank, channel, input amplitude and ω is refused unless
``replace=True``, a file that does not validate is not touched, and the new file is written
to a temporary file and renamed over the old one.
"""

from __future__ import annotations

import hashlib
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ident._files import write_text_atomic
from ident.data.extraction import HarmonicEstimate, Thresholds, extract_harmonic, wrap_degrees
from ident.data.harmonic import KEY, harmonic_csv_text, load_harmonic_csv, validate_frame
from ident.data.schema import COLUMNS
from ident.data.timeseries import History, read_history
from ident.errors import DataError


@dataclass(frozen=True)
class Motion:
    """The excitation: θ = A sin ω(t − t0), with A given, or read from a column of the files."""

    omega_rad_s: float
    amplitude_deg: float | None = None
    column: str | None = None
    column_unit: str = "deg"
    time_origin_s: float = 0.0


def _source_label(paths: list[Path]) -> str:
    digest = hashlib.sha256()
    for path in paths:
        if path.is_file():
            digest.update(path.read_bytes())
        else:
            for item in sorted(path.rglob("*.dat")):
                digest.update(item.read_bytes())
    return "+".join(p.name for p in paths) + "@" + digest.hexdigest()[:12]


def _input_amplitude(
    paths: list[Path], file_format: str, motion: Motion, time_column: str, force: HarmonicEstimate
) -> tuple[float, float]:
    """Input amplitude in degrees and the phase of the motion (deg) to subtract."""
    if motion.column is None:
        if motion.amplitude_deg is None or not (0 < motion.amplitude_deg <= 90):
            raise DataError("give the input amplitude (--amplitude-deg, 0 < A ≤ 90) or a motion column")
        return motion.amplitude_deg, 0.0
    history = read_history(list(paths), file_format, motion.column, time_column)
    window = (history.time >= force.window_s[0]) & (history.time <= force.window_s[1])
    estimate = extract_harmonic(
        history.time[window], history.value[window], motion.omega_rad_s, motion.time_origin_s, transient_s=0.0
    )
    scale = 1.0 if motion.column_unit == "deg" else 180.0 / np.pi
    return estimate.amplitude * scale, estimate.phase_deg


def harmonic_row(
    paths: list[str | os.PathLike[str]],
    file_format: str,
    column: str,
    tank: str,
    channel: str,
    motion_name: str,
    motion: Motion,
    unit: str | None = None,
    time_column: str = "time",
    transient_s: float | None = None,
    harmonics: int = 1,
    thresholds: Thresholds | None = None,
) -> tuple[dict[str, object], HarmonicEstimate, History]:
    """The harmonic row of one run, its estimate (with quality warnings) and the history read."""
    files = [Path(p) for p in paths]
    with ThreadPoolExecutor(max_workers=1) as pool:
        label = pool.submit(_source_label, files)  # hashlib lets go of the GIL: it hashes while we parse
        history = read_history(list(files), file_format, column, time_column)
        source_table = label.result()
    estimate = extract_harmonic(
        history.time, history.value, motion.omega_rad_s, motion.time_origin_s, transient_s, harmonics, thresholds
    )
    amplitude_deg, motion_phase = _input_amplitude(files, file_format, motion, time_column, estimate)
    output_unit = unit or history.unit
    if output_unit not in ("N", "N*m"):
        raise DataError(f"the output unit must be N or N*m (give --unit); the file says {history.unit!r}")
    row = {
        "tank": tank,
        "motion": motion_name,
        "input_amplitude_deg": float(amplitude_deg),
        "omega_rad_s": float(motion.omega_rad_s),
        "channel": channel,
        "output_amplitude": float(estimate.amplitude),
        "output_phase_deg": float(wrap_degrees(estimate.phase_deg - motion_phase)),
        "output_unit": output_unit,
        "source_table": source_table,
    }
    return row, estimate, history


def append_row(out: str | os.PathLike[str], row: dict[str, object], replace: bool = False) -> Path:
    """Add ``row`` to the harmonic CSV ``out`` (created if absent), atomically; see the module doc."""
    out = Path(out)
    existing = load_harmonic_csv(out) if out.exists() else pd.DataFrame(columns=list(COLUMNS))
    same = np.logical_and.reduce([(existing[field] == row[field]).to_numpy(bool) for field in KEY])
    if same.any():
        if not replace:
            line = int(np.flatnonzero(same)[0]) + 2
            raise DataError(
                f"{out}, line {line}: already has a row for {row['tank']}/{row['channel']} at "
                f"A = {row['input_amplitude_deg']}° and ω = {row['omega_rad_s']} rad/s; give --replace to replace it"
            )
        existing = existing[~same]
    table = pd.concat([existing, pd.DataFrame([row], columns=list(COLUMNS))], ignore_index=True)
    validate_frame(table.astype(str), str(out))
    return write_text_atomic(out, harmonic_csv_text(table))
