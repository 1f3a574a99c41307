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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from ident._files import locked, update_digest, write_text_atomic
from ident.data.extraction import HarmonicEstimate, Thresholds, extract_harmonic, wrap_degrees
from ident.data.harmonic import KEY, harmonic_csv_text, load_harmonic_csv, validate_frame
from ident.data.schema import COLUMNS
from ident.data.timeseries import History, read_histories
from ident.errors import DataError


@dataclass(frozen=True)
class Motion:
    """The excitation: θ = A sin ω(t − t0), with A given, or read from a column of the files."""

    omega_rad_s: float
    amplitude_deg: float | None = None
    column: str | None = None
    column_unit: str = "deg"
    time_origin_s: float = 0.0

    def __post_init__(self) -> None:
        if self.column_unit not in ("deg", "rad"):
            raise DataError(f"the motion column's unit must be deg or rad, got {self.column_unit!r}")
        if not (np.isfinite(self.omega_rad_s) and self.omega_rad_s > 0):
            raise DataError(f"ω must be a finite number of rad/s > 0, got {self.omega_rad_s!r}")


def source_label(paths: list[Path]) -> str:
    """The ``source_table`` of a run: its file names and the SHA-256 of their bytes (12 hex digits)."""
    digest = hashlib.sha256()
    for path in paths:
        for item in [path] if path.is_file() else sorted(path.rglob("*.dat")):
            update_digest(digest, item)
    return "+".join(p.name for p in paths) + "@" + digest.hexdigest()[:12]


def extraction_label(files_label: str, motion: Motion, transient_s: float | None, harmonics: int = 1) -> str:
    """The ``source_table`` of a run: its files' :func:`source_label`, then every extraction setting
    that changes the numbers and is not the default (t0, the transient, the harmonics fitted).

    Two extractions of the same files with other settings must not pass for one: a campaign keeps
    a run whose rows carry this label, and treats another ingest of the same label as no conflict.
    """
    settings = [files_label]
    if motion.time_origin_s != 0.0:
        settings.append(f"t0={motion.time_origin_s:.12g}s")
    if transient_s is not None:
        settings.append(f"transient={transient_s:.12g}s")
    if harmonics != 1:
        settings.append(f"harmonics={harmonics}")
    return ";".join(settings)


def _input_amplitude(motion: Motion, histories: dict[str, History], force: HarmonicEstimate) -> tuple[float, float]:
    """Input amplitude in degrees and the phase of the motion (deg) to subtract."""
    if motion.column is None:
        if motion.amplitude_deg is None or not (0 < motion.amplitude_deg <= 90):
            raise DataError(
                "give the input amplitude ({a}, 0 < A ≤ 90) or a motion column ({c})",
                a="amplitude_deg",
                c="motion_column",
            )
        return motion.amplitude_deg, 0.0
    history = histories[motion.column]
    window = (history.time >= force.window_s[0]) & (history.time <= force.window_s[1])
    estimate = extract_harmonic(
        history.time[window], history.value[window], motion.omega_rad_s, motion.time_origin_s, transient_s=0.0
    )
    scale = 1.0 if motion.column_unit == "deg" else 180.0 / np.pi
    # to 6 significant figures: the fit of a sampled sine returns 9.999999998 for a 10° motion,
    # and rows group by amplitude, so that must still be 10 (the CFD set-point is never finer)
    return float(f"{estimate.amplitude * scale:.6g}"), estimate.phase_deg


def _output_unit(history: History, given: str | None) -> str:
    """The row's unit: the one the file states (kN already converted), else the one given."""
    if history.unit is not None and given is not None and history.unit != given:
        raise DataError(f"{history.source}: the file states {history.unit}, but {given} was given for it")
    unit = history.unit or given
    if unit is None:
        raise DataError(f"{history.source}: the file states no unit; give it (N or N*m)")
    if unit not in ("N", "N*m"):
        raise DataError(f"{history.source}: unit {unit!r} is not N or N*m (kN and kN*m are converted)")
    return unit


@dataclass(frozen=True)
class Extracted:
    """One channel of one run: its harmonic row, the estimate (with quality warnings), the history."""

    row: dict[str, object]
    estimate: HarmonicEstimate
    history: History


def harmonic_rows(
    paths: list[str | os.PathLike[str]],
    file_format: str,
    columns: dict[str, str],
    tank: str,
    motion_name: str,
    motion: Motion,
    units: dict[str, str | None] | None = None,
    time_column: str = "time",
    transient_s: float | None = None,
    harmonics: int = 1,
    thresholds: Thresholds | None = None,
    source_table: str | None = None,
) -> list[Extracted]:
    """The harmonic rows of one run, one per channel, with each file read once.

    Parameters
    ----------
    columns
        ``{channel: source column}``, e.g. ``{"Fsz": "force.total_z"}``.
    units
        ``{channel: unit}`` used where the file states no unit (OpenFOAM); a stated unit that
        differs is an error.
    source_table
        The files' :func:`source_label`, when the caller has it already (a campaign hashes
        every run first to find the unchanged ones); else it is computed here. The rows carry
        it with the settings, as :func:`extraction_label` writes it.
    """
    files = [Path(p) for p in paths]
    units = units or {}
    wanted = [*columns.values(), *([motion.column] if motion.column else [])]
    if source_table is not None:
        histories = read_histories(list(files), file_format, wanted, time_column)
    else:
        with ThreadPoolExecutor(max_workers=1) as pool:
            label = pool.submit(source_label, files)  # hashlib lets go of the GIL: it hashes while we parse
            histories = read_histories(list(files), file_format, wanted, time_column)
            source_table = label.result()
    source_table = extraction_label(source_table, motion, transient_s, harmonics)
    extracted = []
    for channel, column in columns.items():
        history = histories[column]
        estimate = extract_harmonic(
            history.time, history.value, motion.omega_rad_s, motion.time_origin_s, transient_s, harmonics, thresholds
        )
        estimate = replace(estimate, warnings=history.warnings + estimate.warnings)
        amplitude_deg, motion_phase = _input_amplitude(motion, histories, estimate)
        row = {
            "tank": tank,
            "motion": motion_name,
            "input_amplitude_deg": float(amplitude_deg),
            "omega_rad_s": float(motion.omega_rad_s),
            "channel": channel,
            "output_amplitude": float(estimate.amplitude),
            "output_phase_deg": float(wrap_degrees(estimate.phase_deg - motion_phase)),
            "output_unit": _output_unit(history, units.get(channel)),
            "source_table": source_table,
        }
        extracted.append(Extracted(row, estimate, history))
    return extracted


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
    """The harmonic row of one run and channel, its estimate and the history read."""
    (one,) = harmonic_rows(
        paths, file_format, {channel: column}, tank, motion_name, motion, {channel: unit}, time_column,
        transient_s, harmonics, thresholds,
    )  # fmt: skip
    return one.row, one.estimate, one.history


def append_row(out: str | os.PathLike[str], row: dict[str, object], replace: bool = False) -> Path:
    """Add ``row`` to the harmonic CSV ``out`` (created if absent), atomically; see the module doc."""
    out = Path(out)
    with locked(out):  # read, append and rename as one step: concurrent ingests must not lose rows
        return _append_row(out, row, replace)


def _append_row(out: Path, row: dict[str, object], replace: bool) -> Path:
    existing = load_harmonic_csv(out) if out.exists() else pd.DataFrame(columns=list(COLUMNS))
    same = np.logical_and.reduce([(existing[field] == row[field]).to_numpy(bool) for field in KEY])
    if same.any():
        if not replace:
            line = int(np.flatnonzero(same)[0]) + 2
            raise DataError(
                f"{out}, line {line}: already has a row for {row['tank']}/{row['channel']} at "
                f"A = {row['input_amplitude_deg']}° and ω = {row['omega_rad_s']} rad/s; give {{r}} to replace it",
                r="replace",
            )
        existing = existing[~same]
    table = pd.concat([existing, pd.DataFrame([row], columns=list(COLUMNS))], ignore_index=True)
    validate_frame(table.astype(str), str(out))
    return write_text_atomic(out, harmonic_csv_text(table))
