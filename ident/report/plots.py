"""Figures of a fit: Bode plot and Nyquist plot, with the CFD points at each input amplitude.

Every function takes the axes to draw on (``ax=``) and returns the figure, so figures compose
into a user's own layouts. Magnitude is in dB of the gain per rad,
:math:`20\\log_{10}|G|`; phase is in degrees on a logarithmic ω axis (rad/s).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
from matplotlib.transforms import Bbox

from ident._files import write_bytes_atomic
from ident.data.harmonic import complex_response, frequency_means
from ident.fit.band import band_grid
from ident.models.document import ModelDocument

if TYPE_CHECKING:
    from ident.source import DataSource

#: Figure margins in inches: room for tick labels such as −12000 and the axis labels, and for
#: the title that ``ident plot`` adds.
MARGINS_IN = {"left": 0.95, "right": 0.2, "bottom": 0.55, "top": 0.4}
MARKERS = ("o", "s", "^", "D", "v", "P", "X")
OURS = {"color": "#1f5fa8", "linewidth": 2.0, "label": "ident fit"}
PAPER = {"color": "#c0392b", "linewidth": 1.5, "linestyle": "--", "label": "paper (Table 2)"}
EMM = {"color": "#2e8b57", "linewidth": 1.5, "linestyle": "-.", "label": "mechanical model (emm)"}
#: (number of stacked axes, figure size in inches) of each figure kind
LAYOUTS = {"bode": (2, (7.0, 5.4)), "nyquist": (1, (5.0, 4.6))}
_canvases: dict[str, tuple[Figure, list[Axes]]] = {}


def plain_text(text: str) -> str:
    """Free text (a tank or channel name) as matplotlib shows it literally: a ``$`` would start
    mathtext, where ``$\\frac{a$`` is a parse error, not a name.

    >>> print(plain_text("a$^$b"))
    a\\$^\\$b
    """
    return text.replace("$", "\\$")


def _near(phase_deg: np.ndarray, reference_deg: np.ndarray) -> np.ndarray:
    """Shift each phase by whole turns to lie nearest its reference (for readable plots)."""
    return phase_deg - 360.0 * np.round((phase_deg - reference_deg) / 360.0)


def _new_axes(
    ax: Sequence[Axes] | np.ndarray | Axes | None, rows: int, size: tuple[float, float]
) -> tuple[Figure, list[Axes]]:
    if ax is None:
        # a Figure, not pyplot: no backend is chosen or changed, and nothing is left open. Fixed
        # margins, not constrained layout, which measures every text at every save; legends sit
        # inside the axes, so nothing is clipped.
        figure = Figure(figsize=size)
        width, height = size
        figure.subplots_adjust(left=MARGINS_IN["left"] / width, right=1 - MARGINS_IN["right"] / width,
                               bottom=MARGINS_IN["bottom"] / height, top=1 - MARGINS_IN["top"] / height,
                               hspace=0.12)  # fmt: skip
        return figure, list(figure.subplots(rows, 1, sharex=rows > 1, squeeze=False)[:, 0])
    axes = list(np.atleast_1d(np.asarray(ax, dtype=object)))
    return axes[0].figure, axes


def blank_axes(kind: str) -> list[Axes]:
    """The axes of a ``"bode"`` or ``"nyquist"`` figure, made once per process, wiped for each use.

    Why: making the axes and their ticks (matplotlib builds every tick as lines, markers and
    texts) is over a third of rendering one of these figures, and the report renders 24. The
    wipe removes everything :func:`bode` and :func:`nyquist` add and empties the data limits; the
    ticks stay and are moved at the next draw. Only for those two functions, which set every
    other property they use (scales, labels, formatters, y-limits, aspect): a test checks that
    a figure drawn on reused axes is byte-identical to one drawn on new axes.
    """
    if kind not in _canvases:
        _canvases[kind] = _new_axes(None, *LAYOUTS[kind])
        return _canvases[kind][1]
    _, axes = _canvases[kind]
    for axis in axes:
        for artist in [*axis.lines, *axis.collections, *axis.patches, *axis.texts]:
            artist.remove()
        if axis.get_legend() is not None:
            axis.get_legend().remove()
        axis.dataLim.set_points(Bbox.null().get_points())  # the next lines alone set the limits
    return axes


def _limit_to_curves(axis: Axes, margin: float) -> None:
    """Fit the y-range to the lines and points, so a wide confidence band cannot swamp them."""
    values = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in axis.get_lines()])
    values = values[np.isfinite(values)]
    if values.size:
        axis.set_ylim(values.min() - margin, values.max() + margin)


def _shade_band(
    axis: Axes,
    omega: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    data_band: tuple[float, float],
    legend: bool = False,
) -> None:
    """The 95 % band: shaded within the data's frequencies, hatched and labelled "extrapolated"
    beyond them, where only the model's form, not a CFD run, sets it."""
    inside = (omega >= data_band[0]) & (omega <= data_band[1])
    beyond = ~inside

    def reaching(mask: np.ndarray) -> np.ndarray:
        """``mask`` and each sample next to it: the two parts meet without a gap."""
        return np.convolve(mask, [1, 1, 1], mode="same").astype(bool)

    axis.fill_between(omega, low, high, where=reaching(inside), color=OURS["color"], alpha=0.15, linewidth=0,
                      label="95 % band" if legend else None)  # fmt: skip
    if beyond.any():
        axis.fill_between(omega, low, high, where=reaching(beyond), facecolor="none", edgecolor=OURS["color"],
                          alpha=0.35, hatch="////", linewidth=0,
                          label="95 % band, extrapolated" if legend else None)  # fmt: skip


def bode(
    rows: pd.DataFrame,
    ours: ModelDocument | None = None,
    paper: ModelDocument | None = None,
    ax: Sequence[Axes] | None = None,
    emm: ModelDocument | None = None,
) -> Figure:
    """Bode plot of one channel: CFD points per amplitude, their complex mean, both models, and
    the channel's mechanical model where ``emm`` is given.

    ``ax`` is a pair (magnitude axes, phase axes); new ones are made if omitted. Our model's
    95 % confidence band is shaded where its JSON carries one.
    """
    figure, (ax_mag, ax_phase) = _new_axes(ax, *LAYOUTS["bode"])
    omega_rows = rows["omega_rad_s"].to_numpy(float)
    grid = band_grid(omega_rows, 200)
    reference = next((m for m in (ours, paper) if m is not None), None)
    reference_phase = np.degrees(np.unwrap(np.angle(reference.freqresp(grid)))) if reference else None

    def phase_of(omega: np.ndarray, g: np.ndarray) -> np.ndarray:
        phase = np.degrees(np.angle(g))
        if reference_phase is None:
            return phase
        return _near(phase, np.interp(np.log(omega), np.log(grid), reference_phase))

    def draw(omega: np.ndarray, g: np.ndarray, label: str | None = None, **style: object) -> None:
        """One series on both axes: |G| in dB (with the label, for the legend) and its phase."""
        ax_mag.plot(omega, 20 * np.log10(np.abs(g)), label=label, **style)
        ax_phase.plot(omega, phase_of(omega, g), **style)

    # once, not per series as semilogx does: each call makes a new scale with its locators
    for axis in (ax_mag, ax_phase):
        axis.set_xscale("log")

    for model, style in ((paper, PAPER), (emm, EMM), (ours, OURS)):
        if model is not None:
            draw(grid, model.freqresp(grid), **style)
    band = ours.fit.confidence_band if ours is not None and ours.fit is not None else None
    if band is not None:
        w = np.array(band.omega_rad_s)
        lower = np.maximum(np.array(band.magnitude_lower), 1e-300)
        data_band = (omega_rows.min(), omega_rows.max())
        _shade_band(ax_mag, w, 20 * np.log10(lower), 20 * np.log10(band.magnitude_upper), data_band, legend=True)
        centre = phase_of(w, np.array(band.magnitude) * np.exp(1j * np.deg2rad(band.phase_deg)))
        half = (np.array(band.phase_upper_deg) - np.array(band.phase_lower_deg)) / 2
        _shade_band(ax_phase, w, centre - half, centre + half, data_band)
    for k, (amplitude, group) in enumerate(rows.groupby("input_amplitude_deg", sort=True)):
        w, g = group["omega_rad_s"].to_numpy(float), complex_response(group)
        marker = MARKERS[k % len(MARKERS)]
        style = {"marker": marker, "linestyle": "none", "markersize": 6, "markerfacecolor": "none", "color": "0.25"}
        draw(w, g, label=f"CFD A = {amplitude:g}°", **style)
    means = frequency_means(rows)
    mean_style = {"marker": "x", "linestyle": "none", "markersize": 8, "color": "black"}
    draw(means["omega_rad_s"].to_numpy(float), means["G"].to_numpy(complex), label="complex mean", **mean_style)
    _limit_to_curves(ax_mag, margin=5.0)
    _limit_to_curves(ax_phase, margin=30.0)
    unit = str(rows["output_unit"].iloc[0]).replace("*", "·")
    ax_mag.set_ylabel(f"|G| (dB re 1 {unit}/rad)")
    ax_phase.set_ylabel("∠G (°)")
    ax_phase.set_xlabel("ω (rad/s)")
    plain = FuncFormatter(lambda value, _: f"{value:g}")
    for axis in (ax_mag, ax_phase):
        axis.grid(True, which="both", linewidth=0.4, alpha=0.5)
        axis.xaxis.set_major_formatter(plain)
        axis.xaxis.set_minor_formatter(FuncFormatter(lambda value, _: f"{value:g}" if f"{value:g}"[0] in "235" else ""))
    ax_mag.legend(fontsize=7, ncols=2, loc="best")
    return figure


def nyquist(
    rows: pd.DataFrame,
    ours: ModelDocument | None = None,
    paper: ModelDocument | None = None,
    ax: Axes | None = None,
    emm: ModelDocument | None = None,
) -> Figure:
    """Nyquist plot over the data band: Re G against Im G, CFD points per amplitude, the models
    (the mechanical one where ``emm`` is given)."""
    figure, (axis,) = _new_axes(ax, *LAYOUTS["nyquist"])
    omega_rows = rows["omega_rad_s"].to_numpy(float)
    grid = np.geomspace(omega_rows.min(), omega_rows.max(), 200)
    for model, style in ((paper, PAPER), (emm, EMM), (ours, OURS)):
        if model is not None:
            g = model.freqresp(grid)
            axis.plot(g.real, g.imag, **style)
    for k, (amplitude, group) in enumerate(rows.groupby("input_amplitude_deg", sort=True)):
        g = complex_response(group)
        axis.plot(g.real, g.imag, MARKERS[k % len(MARKERS)], markerfacecolor="none", color="0.25",
                  label=f"CFD A = {amplitude:g}°")  # fmt: skip
    labelled = next((m for m in (ours, paper, emm) if m is not None), None)
    if labelled is not None:
        _frequency_marks(axis, labelled, np.unique(omega_rows), grid)
    unit = str(rows["output_unit"].iloc[0]).replace("*", "·")
    axis.set_xlabel(f"Re G ({unit}/rad)")
    axis.set_ylabel(f"Im G ({unit}/rad)")
    axis.axhline(0, color="0.6", linewidth=0.6)
    axis.axvline(0, color="0.6", linewidth=0.6)
    axis.grid(True, linewidth=0.4, alpha=0.5)
    axis.legend(fontsize=7, loc="best")
    # one scale on both axes: a response on the real axis (Fsz, phases 0 and 180°) would
    # otherwise be stretched until its round-off (Im G ~ 10⁻¹³) fills the plot
    axis.set_aspect("equal", adjustable="datalim")
    return figure


def _frequency_marks(axis: Axes, model: ModelDocument, omega_data: np.ndarray, grid: np.ndarray) -> None:
    """On a Nyquist curve: the data frequencies, labelled in rad/s, and an arrow the way ω grows."""
    at_data = model.freqresp(omega_data)
    curve = model.freqresp(grid)
    axis.plot(at_data.real, at_data.imag, "o", color="black", markersize=2.5)
    # points closer than 4 % of the curve's extent share one label ("1.57, 2.09"): no overprint
    near = 0.04 * max(np.ptp(curve.real), np.ptp(curve.imag), 1e-300)
    labels: list[tuple[complex, list[str]]] = []
    for omega, g in zip(omega_data, at_data, strict=True):
        if labels and abs(g - labels[-1][0]) < near:
            labels[-1][1].append(f"{omega:g}")
        else:
            labels.append((g, [f"{omega:g}"]))
    for k, (g, texts) in enumerate(labels):
        text = ", ".join(texts) + (" rad/s" if k == 0 else "")
        axis.annotate(text, (g.real, g.imag), textcoords="offset points", xytext=(4, 4), fontsize=6.5, color="0.2")
    middle = len(grid) // 2
    arrow = {"arrowstyle": "-|>", "color": "black", "linewidth": 1.0, "mutation_scale": 12}
    tip, tail = curve[middle + 1], curve[middle]
    axis.annotate("", xy=(tip.real, tip.imag), xytext=(tail.real, tail.imag), arrowprops=arrow)
    axis.plot([], [], marker=r"$\rightarrow$", linestyle="none", color="black", label="ω increasing")


def svg_text(figure: Figure, salt: str) -> str:
    """The figure as an inline ``<svg>`` element: text as paths (no fonts), stable ids and bytes."""
    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": salt, "svg.fonttype": "path"}):
        figure.savefig(buffer, format="svg", metadata={"Date": None, "Creator": None})
    text = buffer.getvalue()
    return text[text.index("<svg") :]


def save_bode(
    data: str | Path | DataSource, models_dir: str | Path, tank: str, channel: str, target: str | Path
) -> Path:
    """Write the Bode figure of one channel to an .svg or .png file, atomically."""
    from ident.models.document import load_models
    from ident.paper.documents import paper_documents
    from ident.source import DataSource, load_source

    source = data if isinstance(data, DataSource) else load_source(data)
    rows = source.rows(tank, channel)
    ours = load_models(models_dir, source, [(tank, channel)])[tank, channel]
    paper = next((p for p in paper_documents(source) if (p.tank, p.channel) == (tank, channel)), None)
    figure = bode(rows, ours, paper)
    figure.suptitle(plain_text(f"{tank}/{channel}"))
    target = Path(target)
    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": f"{tank}-{channel}", "svg.fonttype": "path"}):
        image = target.suffix.lstrip(".").lower()
        figure.savefig(buffer, format=image, metadata={"Date": None} if image == "svg" else None, dpi=150)
    return write_bytes_atomic(target, buffer.getvalue())


def damping_plot(
    omega: np.ndarray,
    curves: dict[str, np.ndarray],
    bands: list[tuple[float, float]],
    ax: Axes | None = None,
    measured: tuple[np.ndarray, np.ndarray] | None = None,
    data_band: tuple[float, float] | None = None,
) -> Figure:
    """Equivalent pitch damping :math:`M_{q,eq}(\\omega)` per model set, the destabilising band shaded.

    ``bands`` are the intervals where the first curve is > 0 (destabilising). ``measured`` is
    ``(omega, damping)`` from the CFD means, drawn as points; outside ``data_band`` the models
    extrapolate, and that part of the axis is greyed.
    """
    figure, (axis,) = _new_axes(ax, 1, (7.0, 3.4))
    for low, high in bands:
        axis.axvspan(low, high, color="#e67e22", alpha=0.18, linewidth=0)
    if data_band is not None:
        for low, high in ((omega.min(), data_band[0]), (data_band[1], omega.max())):
            if high > low:
                axis.axvspan(low, high, facecolor="none", edgecolor="0.6", hatch="///", linewidth=0)
    styles = [OURS, PAPER]
    for (label, values), style in zip(curves.items(), styles, strict=False):
        axis.semilogx(omega, values, **{**style, "label": label})
    if measured is not None:
        axis.semilogx(*measured, "o", color="black", markersize=4, label="CFD means (same geometry)")
    axis.axhline(0.0, color="0.3", linewidth=0.8)
    axis.set_xlabel("ω (rad/s)")
    axis.set_ylabel("M_q,eq = Im G_Ms / ω (N·m·s/rad)")
    axis.grid(True, which="both", linewidth=0.4, alpha=0.5)
    axis.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    axis.xaxis.set_minor_formatter(FuncFormatter(lambda value, _: f"{value:g}" if f"{value:g}"[0] in "235" else ""))
    handles, labels = axis.get_legend_handles_labels()
    from matplotlib.patches import Patch

    if bands:
        handles.append(Patch(color="#e67e22", alpha=0.18))
        labels.append(f"destabilising ({labels[0] if labels else 'first'})")
    if data_band is not None:
        handles.append(Patch(facecolor="none", edgecolor="0.6", hatch="///"))
        labels.append("outside the data: extrapolated")
    axis.legend(handles, labels, fontsize=7, loc="best")
    return figure
