"""The quality report of a campaign: every extracted row's figures as CSV and as one HTML page."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

import jinja2
import numpy as np
from markupsafe import Markup

from ident._files import write_text_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def quality_csv_text(records: list[dict[str, object]]) -> str:
    """The quality records as CSV, in the columns of :data:`ident.campaign.QUALITY_COLUMNS`."""
    from ident.campaign import QUALITY_COLUMNS

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=QUALITY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(records)
    return buffer.getvalue()


def unwrapped_phase_deg(phase_deg: np.ndarray) -> np.ndarray:
    """Phases along ω without false jumps: unwrapped (a step of more than 180° between neighbours
    is a turn), then shifted by whole turns so that their median lies in (−180°, 180°].

    >>> unwrapped_phase_deg(np.array([179.98, -179.96, -170.0])).round(2).tolist()
    [-180.02, -179.96, -170.0]
    """
    unwrapped = np.degrees(np.unwrap(np.radians(phase_deg)))
    turns = np.ceil((np.median(unwrapped) - 180.0) / 360.0) if unwrapped.size else 0.0
    return unwrapped - 360.0 * turns


def overview_figure(records: list[dict[str, object]], tank: str, channel: str) -> Figure:
    """Gain per radian of input and phase (unwrapped) against ω, one marker per input amplitude."""
    from matplotlib.figure import Figure

    from ident.report.plots import plain_text

    # drawn at the size it is shown (two figures a row at 1400 px), so that 9 pt is 9 pt
    figure = Figure(figsize=(6.4, 4.4))
    gain_axis, phase_axis = figure.subplots(2, 1, sharex=True)
    mine = [r for r in records if (r["tank"], r["channel"]) == (tank, channel)]
    for amplitude in sorted({float(r["input_amplitude_deg"]) for r in mine}):
        points = sorted((r for r in mine if r["input_amplitude_deg"] == amplitude), key=lambda r: r["omega_rad_s"])
        omega = np.array([r["omega_rad_s"] for r in points], dtype=float)
        gain = np.array([r["output_amplitude"] for r in points], dtype=float) / np.deg2rad(amplitude)
        phase = unwrapped_phase_deg(np.array([r["output_phase_deg"] for r in points], dtype=float))
        gain_axis.plot(omega, gain, "o-", markersize=4, linewidth=0.8, label=f"A = {amplitude:g}°")
        phase_axis.plot(omega, phase, "o-", markersize=4, linewidth=0.8)
        warned = [k for k, r in enumerate(points) if r["warnings"]]
        gain_axis.plot(omega[warned], gain[warned], "x", color="#d35400", markersize=9)
    units = sorted({str(r.get("output_unit") or "") for r in mine} - {""})
    unit = (units[0] if len(units) == 1 else "output unit").replace("*", "·")
    gain_axis.set_title(plain_text(f"{tank}/{channel}"), fontsize=11)
    gain_axis.set_ylabel(f"|F|/A ({plain_text(unit)}/rad)", fontsize=10)
    phase_axis.set_ylabel("phase (°, unwrapped)", fontsize=10)
    phase_axis.set_xlabel("ω (rad/s)", fontsize=10)
    gain_axis.legend(fontsize=9)
    for axis in (gain_axis, phase_axis):
        axis.grid(True, linewidth=0.4, alpha=0.5)
        axis.tick_params(labelsize=9)
        axis.ticklabel_format(axis="y", useOffset=False)  # "−1.8e2" above the axis reads as a value
    # at least 20° of phase on the axis: a 0.06° spread (round-off about 180°) is not a trend
    low, high = phase_axis.get_ylim()
    if high - low < 20.0:
        middle = (low + high) / 2
        phase_axis.set_ylim(middle - 10.0, middle + 10.0)
    figure.tight_layout()
    return figure


def _overview(records: list[dict[str, object]], tank: str, channel: str) -> str:
    from ident.report.plots import svg_text

    return svg_text(overview_figure(records, tank, channel), f"quality-{tank}-{channel}")


def write_quality_report(folder: str | os.PathLike[str], records: list[dict[str, object]]) -> Path:
    """Write ``quality.csv`` and ``index.html`` into ``folder``, each atomically; returns the page."""
    folder = Path(folder)
    ordered = sorted(records, key=lambda r: (r["tank"], r["channel"], r["input_amplitude_deg"], r["omega_rad_s"]))
    write_text_atomic(folder / "quality.csv", quality_csv_text(ordered))
    pairs = sorted({(str(r["tank"]), str(r["channel"])) for r in ordered})
    environment = jinja2.Environment(loader=jinja2.PackageLoader("ident.report", "templates"), autoescape=True)
    page = environment.get_template("quality.html.j2").render(
        records=ordered,
        warned=sum(1 for r in ordered if r["warnings"]),
        figures=[Markup(_overview(ordered, tank, channel)) for tank, channel in pairs],
    )
    return write_text_atomic(folder / "index.html", page)
