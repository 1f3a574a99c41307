"""The quality report of a campaign: every extracted row's figures as CSV and as one HTML page."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import jinja2
import numpy as np
from markupsafe import Markup

from ident._files import write_text_atomic


def quality_csv_text(records: list[dict[str, object]]) -> str:
    """The quality records as CSV, in the columns of :data:`ident.campaign.QUALITY_COLUMNS`."""
    from ident.campaign import QUALITY_COLUMNS

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=QUALITY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(records)
    return buffer.getvalue()


def _overview(records: list[dict[str, object]], tank: str, channel: str) -> str:
    """Gain per radian of input and phase against ω, one marker per input amplitude."""
    from matplotlib.figure import Figure

    from ident.report.plots import plain_text, svg_text

    figure = Figure(figsize=(5.2, 3.4))
    gain_axis, phase_axis = figure.subplots(2, 1, sharex=True)
    mine = [r for r in records if (r["tank"], r["channel"]) == (tank, channel)]
    for amplitude in sorted({float(r["input_amplitude_deg"]) for r in mine}):
        points = sorted((r for r in mine if r["input_amplitude_deg"] == amplitude), key=lambda r: r["omega_rad_s"])
        omega = np.array([r["omega_rad_s"] for r in points], dtype=float)
        gain = np.array([r["output_amplitude"] for r in points], dtype=float) / np.deg2rad(amplitude)
        gain_axis.plot(omega, gain, "o-", markersize=4, linewidth=0.8, label=f"A = {amplitude:g}°")
        phase_axis.plot(omega, [r["output_phase_deg"] for r in points], "o-", markersize=4, linewidth=0.8)
        warned = [k for k, r in enumerate(points) if r["warnings"]]
        gain_axis.plot(omega[warned], gain[warned], "x", color="#d35400", markersize=9)
    gain_axis.set_title(plain_text(f"{tank}/{channel}"), fontsize=9)
    gain_axis.set_ylabel("|F|/A per rad", fontsize=8)
    phase_axis.set_ylabel("phase (°)", fontsize=8)
    phase_axis.set_xlabel("ω (rad/s)", fontsize=8)
    gain_axis.legend(fontsize=7)
    for axis in (gain_axis, phase_axis):
        axis.grid(True, linewidth=0.4, alpha=0.5)
        axis.tick_params(labelsize=7)
    figure.tight_layout()
    return svg_text(figure, f"quality-{tank}-{channel}")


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
