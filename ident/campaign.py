"""A CFD campaign, from the history files of every run to the rows of one harmonic CSV.

The campaign is described by a manifest, a CSV with one row per CFD run (the format is in
``cfd_data/README.md``; :func:`manifest_schema` gives it as JSON Schema). Each run's files are
read once for all of its channels (:func:`ident.ingest.harmonic_rows`), on local worker
processes or on a ``dask.distributed`` cluster. Only the extracted rows and their quality
figures come back from the workers.

Rows are identified as in ``ident ingest``: tank, channel, input amplitude and ω, with the run's
file hash in ``source_table``. A rerun keeps a row whose run's files hash the same instead of
recomputing it, so adding runs to a manifest costs only the new runs. The output is written
once, atomically, sorted by tank, motion, channel, amplitude and ω: the same manifest gives the
same bytes whatever the workers and the scheduler.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ident._files import locked, read_text, write_text_atomic
from ident._parallel import Executor
from ident._validation import first_error
from ident.data.harmonic import KEY, harmonic_csv_text, load_harmonic_csv, validate_frame
from ident.data.schema import COLUMNS, OMEGA_RANGE
from ident.errors import DataError, IdentError
from ident.ingest import Motion, extraction_label, harmonic_rows, source_label

#: Manifest columns that are not channels.
RUN_COLUMNS = ("run", "format", "tank", "motion", "amplitude_deg", "omega_rad_s")
OPTIONAL_COLUMNS = ("force_unit", "moment_unit", "time_origin_s", "transient_s")
#: Times in a manifest (t0, the transient), s: a billion seconds is 32 years of simulated time,
#: so anything beyond is a unit or typing error, and would overflow the phase ω·t0.
TIME_LIMIT_S = 1e9
NUMBER_COLUMNS = ("amplitude_deg", "omega_rad_s", "time_origin_s", "transient_s")
QUALITY_COLUMNS = (
    "run", "tank", "motion", "channel", "input_amplitude_deg", "omega_rad_s", "output_amplitude", "output_unit",
    "output_phase_deg", "periods", "amplitude_drift_pct", "phase_drift_deg", "thd_pct", "residual_rms_pct",
    "samples_per_period", "warnings",
)  # fmt: skip


class ManifestRow(BaseModel):
    """One CFD run of a campaign manifest. Every column not named here is a channel."""

    model_config = ConfigDict(extra="allow", title="ident campaign manifest row")

    run: str = Field(
        min_length=1,
        description="A history file, or an OpenFOAM postProcessing/<name> folder whose <startTime> restarts "
        "are joined. Relative paths are read against the manifest's folder.",
    )
    format: Literal["starccm", "openfoam", "csv"]
    tank: str = Field(min_length=1)
    motion: Literal["pitch", "roll", "yaw"]
    amplitude_deg: float = Field(
        gt=0, le=90, allow_inf_nan=False, description="Input amplitude A of θ = A sin ωt, degrees."
    )
    omega_rad_s: float = Field(
        ge=OMEGA_RANGE[0], le=OMEGA_RANGE[1], allow_inf_nan=False,
        description="Excitation frequency ω, rad/s: 10⁻⁶ to 10⁶, as in the harmonic CSV.",
    )  # fmt: skip
    force_unit: Literal["N", ""] = Field("", description="Unit of the force columns where the file states none.")
    moment_unit: Literal["N*m", ""] = Field("", description="Unit of the moment columns where the file states none.")
    time_origin_s: float = Field(
        0.0, ge=-TIME_LIMIT_S, le=TIME_LIMIT_S, allow_inf_nan=False,
        description="t0 of the motion θ = A sin ω(t − t0), s: within ±10⁹ s.",
    )  # fmt: skip
    transient_s: float | None = Field(
        None, ge=0, le=TIME_LIMIT_S, allow_inf_nan=False,
        description="Start-up transient to discard, s (empty: detected, as in ident ingest).",
    )  # fmt: skip


def manifest_schema() -> dict[str, object]:
    """The JSON Schema of a manifest row; channel columns (``Fsx``, ``Msy``, …) are extra columns."""
    schema = ManifestRow.model_json_schema()
    schema["additionalProperties"] = {
        "type": "string",
        "description": "A channel: its source column in the run, as ident ingest --column takes it "
        "(force.total_x, moment.total_y, or a STAR-CCM+ header or a unique part of it). "
        "Empty: the run lacks that channel.",
    }
    return schema


@dataclass(frozen=True)
class Run:
    """One run of a manifest, ready to send to a worker."""

    line: int
    path: Path
    file_format: str
    tank: str
    motion: str
    amplitude_deg: float
    omega_rad_s: float
    columns: dict[str, str]
    units: dict[str, str | None]
    time_origin_s: float = 0.0
    transient_s: float | None = None

    def keys(self) -> list[tuple[str, str, float, float]]:
        """The row keys (tank, channel, amplitude, ω) that this run produces."""
        return [(self.tank, channel, self.amplitude_deg, self.omega_rad_s) for channel in self.columns]


@dataclass(frozen=True)
class RunResult:
    """What a worker sends back: the rows and their quality records, or the run's error."""

    run: Run
    rows: list[dict[str, object]] = field(default_factory=list)
    quality: list[dict[str, object]] = field(default_factory=list)
    error: str | None = None


def _unit_for(channel: str, column: str, row: ManifestRow) -> str | None:
    """The manifest's unit for a channel: by the column's kind (force./moment.), else its name's F/M."""
    kind = column.partition(".")[0] if "." in column else {"F": "force", "M": "moment"}.get(channel[:1])
    unit = {"force": row.force_unit, "moment": row.moment_unit}.get(kind or "", "")
    return unit or None


def _number(text: str) -> str | float:
    """A manifest cell as a float where it reads as one (pydantic then checks the range)."""
    try:
        value = float(text)
    except ValueError:
        return text
    return value if math.isfinite(value) else text


def _validated_row(values: dict[str, str], channels: list[str], where: str) -> ManifestRow:
    """A manifest line through :class:`ManifestRow`; empty optional cells take their defaults."""
    fields = {name: value for name, value in values.items() if name not in channels}
    fields = {name: value for name, value in fields.items() if value or name in RUN_COLUMNS}
    numbers = {name: _number(fields[name]) for name in NUMBER_COLUMNS if name in fields}
    try:
        return ManifestRow.model_validate({**fields, **numbers})
    except ValidationError as exc:
        name, message = first_error(exc, "(row)")
        raise DataError(f"{where}, field {name!r}: {message} (got {values.get(name, '')!r})") from None


def read_manifest(path: str | os.PathLike[str]) -> list[Run]:
    """The runs of a manifest CSV.

    Raises
    ------
    DataError
        naming the file, line and field, for an unreadable file, a missing column, a bad value,
        a run without channels, or two runs that give the same row.
    """
    path = Path(path)
    reader = csv.reader(io.StringIO(read_text(path).removeprefix("\ufeff")))  # Excel's "CSV UTF-8" starts so
    header = [name.strip() for name in next(reader, [])]
    missing = [name for name in RUN_COLUMNS if name not in header]
    if missing:
        raise DataError(f"{path}, line 1: missing column(s) {', '.join(missing)}; see cfd_data/README.md")
    if len(set(header)) != len(header):
        raise DataError(f"{path}, line 1: a column appears twice")
    channels = [name for name in header if name not in RUN_COLUMNS + OPTIONAL_COLUMNS]
    runs: list[Run] = []
    seen: dict[tuple[str, str, float, float], int] = {}
    for cells in reader:
        line = reader.line_num
        if not any(cell.strip() for cell in cells):
            continue
        if len(cells) != len(header):
            raise DataError(f"{path}, line {line}: {len(cells)} fields, the header has {len(header)}")
        values = {name: cell.strip() for name, cell in zip(header, cells, strict=True)}
        row = _validated_row(values, channels, f"{path}, line {line}")
        columns = {channel: values[channel] for channel in channels if values[channel]}
        if not columns:
            raise DataError(f"{path}, line {line}: no channel column names a source column")
        # absolute: a Dask worker runs in another folder, and the paths must resolve where it is
        run_path = Path(row.run) if Path(row.run).is_absolute() else (path.parent / row.run).absolute()
        run = Run(
            line, run_path, row.format, row.tank, row.motion, row.amplitude_deg, row.omega_rad_s, columns,
            {channel: _unit_for(channel, column, row) for channel, column in columns.items()},
            row.time_origin_s, row.transient_s,
        )  # fmt: skip
        for key in run.keys():
            if key in seen:
                raise DataError(
                    f"{path}, line {line}: gives the same row as line {seen[key]} ({key[0]}/{key[1]} at "
                    f"A = {key[2]:g}°, ω = {key[3]:g} rad/s)"
                )
            seen[key] = line
        runs.append(run)
    if not runs:
        raise DataError(f"{path}: no runs")
    return runs


def run_label(run: Run) -> str | None:
    """The ``source_table`` label of a run's files (names and content hash), computed where they
    are; None where they cannot be read (the extraction then says why)."""
    try:
        return source_label([run.path])
    except OSError:
        return None


def extract_run(task: tuple[Run, str | None]) -> RunResult:
    """Every channel of one run, its files read once; ``task`` is the run and its label if known.
    A failure is returned, not raised."""
    run, label = task
    motion = Motion(run.omega_rad_s, run.amplitude_deg, time_origin_s=run.time_origin_s)
    try:
        extracted = harmonic_rows(
            [run.path], run.file_format, run.columns, run.tank, run.motion, motion, run.units,
            transient_s=run.transient_s, source_table=label,
        )  # fmt: skip
    except IdentError as exc:
        return RunResult(run, error=str(exc))
    except (OSError, ValueError, np.linalg.LinAlgError, MemoryError) as exc:
        return RunResult(run, error=f"{run.path}: {type(exc).__name__}: {exc}")
    quality = []
    for item in extracted:
        estimate = item.estimate
        quality.append({
            "run": str(run.path), **{k: item.row[k] for k in ("tank", "motion", "channel", "input_amplitude_deg",
            "omega_rad_s", "output_amplitude", "output_unit", "output_phase_deg")}, "periods": estimate.periods,
            "amplitude_drift_pct": estimate.amplitude_drift_pct, "phase_drift_deg": estimate.phase_drift_deg,
            "thd_pct": estimate.thd_pct, "residual_rms_pct": estimate.residual_rms_pct,
            "samples_per_period": estimate.samples_per_period, "warnings": "; ".join(estimate.warnings),
        })  # fmt: skip
    return RunResult(run, [item.row for item in extracted], quality)


@dataclass(frozen=True)
class CampaignResult:
    """What a campaign did: runs extracted and kept (files unchanged), the failures, the quality records."""

    computed: int
    kept: int
    failures: list[tuple[Run, DataError]]
    quality: list[dict[str, object]]
    written: Path | None


def _existing(out: Path) -> list[dict[str, object]]:
    if not out.exists():
        return []
    return load_harmonic_csv(out).to_dict("records")


def _key(row: dict[str, object]) -> tuple[str, str, float, float]:
    return tuple(row[name] for name in KEY)  # type: ignore[return-value]


def run_campaign(
    manifest: str | os.PathLike[str],
    out: str | os.PathLike[str],
    execute: Executor,
    replace: bool = False,
    on_done: Callable[[], None] | None = None,
    on_start: Callable[[int], None] | None = None,
) -> CampaignResult:
    """Extract every run of ``manifest`` into the harmonic CSV ``out``; see the module doc.

    A run whose rows are already in ``out`` with the same file hash is kept unless ``replace``.
    A failed run does not stop the others: its error is in ``failures`` and the good rows are
    written. A row of ``out`` with the same key from other files or settings is an error for that run
    unless ``replace``.
    """
    runs = read_manifest(manifest)
    out = Path(out)
    with locked(out):
        existing = {_key(row): row for row in _existing(out)}
        if replace:
            fresh: list[tuple[Run, str | None]] = [(run, None) for run in runs]
        else:  # each run's files are hashed once: here, and the label goes with the run to its extraction
            labelled = zip(runs, execute(run_label, runs, lambda: None), strict=True)
            fresh = [(run, label) for run, label in labelled if not _unchanged(run, label, existing)]
        if on_start:
            on_start(len(fresh))
        results = execute(extract_run, fresh, on_done or (lambda: None))
        rows = dict(existing)
        failures, computed = [], 0
        for result in results:
            clash = None if replace else next((_key(r) for r in result.rows if _conflicts(r, existing)), None)
            if result.error is not None:
                failures.append((result.run, DataError(result.error)))
            elif clash is not None:
                source = existing[clash]["source_table"]
                message = (f"{out} already has {clash[0]}/{clash[1]} at A = {clash[2]:g}°, ω = {clash[3]:g} "
                           f"rad/s from other files or settings ({source}); give {{r}} to replace")  # fmt: skip
                failures.append((result.run, DataError(message, r="replace")))
            else:
                rows.update({_key(row): row for row in result.rows})
                computed += 1
        written = _write_rows(out, list(rows.values())) if computed else None
    quality = [record for result in results for record in result.quality]
    return CampaignResult(computed, len(runs) - len(fresh), failures, quality, written)


def _conflicts(row: dict[str, object], existing: dict[tuple[str, str, float, float], dict[str, object]]) -> bool:
    """Whether ``out`` holds another row under ``row``'s key: one that this run would not write
    identically (its own earlier extraction, or ``ident ingest`` of the same files, is none)."""
    old = existing.get(_key(row))
    if old is None:
        return False
    for name in COLUMNS:
        a, b = old[name], row[name]
        if isinstance(a, str) or isinstance(b, str):
            if str(a) != str(b):
                return True
        elif not np.isclose(float(a), float(b), rtol=1e-12, atol=0.0):
            return True
    return False


def _unchanged(run: Run, label: str | None, existing: dict[tuple[str, str, float, float], dict[str, object]]) -> bool:
    """Whether every row of ``run`` is in the output already, from files that hash as they do now,
    extracted with the same settings (t0, transient) and motion."""
    if label is None:
        return False
    settings = Motion(run.omega_rad_s, run.amplitude_deg, time_origin_s=run.time_origin_s)
    source_table = extraction_label(label, settings, run.transient_s)
    return all(
        key in existing and existing[key]["source_table"] == source_table and existing[key]["motion"] == run.motion
        for key in run.keys()
    )


def _write_rows(out: Path, rows: list[dict[str, object]]) -> Path:
    import pandas as pd

    table = pd.DataFrame(rows, columns=list(COLUMNS))
    table = table.sort_values(["tank", "motion", "channel", "input_amplitude_deg", "omega_rad_s"], kind="stable")
    validate_frame(table.astype(str), str(out))
    return write_text_atomic(out, harmonic_csv_text(table))
