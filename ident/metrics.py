"""Figures of merit of a transfer-function model against harmonic data.

All of them follow Appendix C of Liao et al., *Aerospace* 2026, 13(2), 148
(doi:10.3390/aerospace13020148), where the paper defines them, and say where the printed
formula and the paper's printed numbers disagree.

Notation: :math:`G_i` is the measured complex response of data row *i* (output unit per rad),
:math:`\\bar G_j` the complex mean over input amplitudes at frequency :math:`\\omega_j`
(:func:`ident.data.frequency_means`), :math:`\\hat G` the model's response, *k* the number of
frequencies and *n* the number of input amplitudes at one frequency.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from ident.data.harmonic import FrequencyGroups, complex_response
from ident.models.transfer_function import TransferFunction


def relative_error(measured: ArrayLike, predicted: ArrayLike) -> float:
    """Complex relative error :math:`\\|G - \\hat G\\|_2 / \\|G\\|_2`."""
    g = np.asarray(measured, dtype=complex)
    return float(np.linalg.norm(g - np.asarray(predicted, dtype=complex)) / np.linalg.norm(g))


def goodness_of_fit(measured: ArrayLike, predicted: ArrayLike, form: Literal["root", "squared"] = "root") -> float:
    """Goodness of fit R of Appendix C, in percent.

    .. math:: R = \\left(1 - \\sqrt{\\frac{\\sum_{j=1}^k |Y_j - \\hat Y_j|^2}
                                         {\\sum_{j=1}^k |Y_j - \\bar Y|^2}}\\right) \\times 100\\%,
              \\qquad \\bar Y = \\frac1k \\sum_{j=1}^k Y_j

    with complex :math:`Y_j = \\bar G_j`. The extracted text shows no radical; ``form="squared"``
    gives that reading, :math:`1 - \\sum|\\cdot|^2/\\sum|\\cdot|^2`. With the root, the paper's
    own models reproduce its printed R on the six pitch channels within 1.2 points; neither
    form reproduces the printed R of the roll channels, which the paper probably computed on
    CFD time histories that it does not publish. R can be negative for data that barely vary
    with frequency (a pure gain): the denominator is then small. It is NaN for data that do not
    vary at all (a single frequency).
    """
    y = np.asarray(measured, dtype=complex)
    spread = np.sum(np.abs(y - y.mean()) ** 2)
    if spread == 0:
        return float("nan")
    ratio = np.sum(np.abs(y - np.asarray(predicted, dtype=complex)) ** 2) / spread
    if form == "root":
        return float(100.0 * (1.0 - np.sqrt(ratio)))
    if form == "squared":
        return float(100.0 * (1.0 - ratio))
    raise ValueError(f"form must be 'root' or 'squared', got {form!r}")


def magnitude_dispersion(
    omega: ArrayLike,
    response: ArrayLike,
    convention: Literal["paper", "printed"] = "paper",
    *,
    groups: FrequencyGroups | None = None,
) -> float:
    """Magnitude dispersion r̄σ of Appendix C across input amplitudes, in percent.

    .. math:: \\bar r_\\sigma = \\frac1k \\sum_{j=1}^k \\frac{\\sigma_{y_j}}{\\bar y_j} \\times 100\\%,
              \\qquad \\bar y_j = \\frac1n \\sum_{i=1}^n y_i

    ``convention="paper"`` (default) reproduces the r̄σ column of Tables A6/A7 within
    0.05 points on all twelve channels: :math:`y_i = 20\\log_{10}|G_i|` is the magnitude in dB
    of the gain in SI units per rad, and :math:`\\sigma` is the sample standard deviation,
    :math:`\\sigma^2 = \\frac{1}{n-1}\\sum (y_i - \\bar y_j)^2`. (The ratio does not depend on
    the base of the logarithm, but it does depend on the unit: per degree gives other values.)

    ``convention="printed"`` is the formula as printed: linear magnitudes
    :math:`y_i = |G_i|` and the population deviation,
    :math:`\\sigma^2 = \\frac1n\\sum (y_i - \\bar y_j)^2`. It does not give the printed
    numbers (about 2–22 % against 0.5–3.6 %).

    ``groups``: the rows of ``omega`` by frequency, where the caller has them (a sort of the rows).
    """
    omega = np.asarray(omega, dtype=float)
    magnitude = np.abs(np.asarray(response, dtype=complex))
    if convention == "paper":
        y, ddof = 20.0 * np.log10(magnitude), 1
    elif convention == "printed":
        y, ddof = magnitude, 0
    else:
        raise ValueError(f"convention must be 'paper' or 'printed', got {convention!r}")
    groups = groups or FrequencyGroups(omega)
    mean = groups.mean(y)
    deviation_sq = groups.sum((y - mean[groups.index]) ** 2)  # two passes, as np.std
    kept = groups.counts > ddof
    if not kept.any():
        return float("nan")
    ratios = np.sqrt(deviation_sq[kept] / (groups.counts[kept] - ddof)) / np.abs(mean[kept])
    return float(100.0 * np.mean(ratios))


def nonlinearity_floor(omega: ArrayLike, response: ArrayLike, *, groups: FrequencyGroups | None = None) -> float:
    """Relative error of the per-frequency complex means against every row.

    No linear time-invariant model can reproduce different responses at one frequency, so
    :math:`\\|G - \\bar G(\\omega)\\|_2/\\|G\\|_2` bounds :func:`relative_error` from below.
    ``groups`` as in :func:`magnitude_dispersion`.
    """
    g = np.asarray(response, dtype=complex)
    groups = groups or FrequencyGroups(omega)
    return relative_error(g, groups.mean(g)[groups.index])


def _defined(value: float) -> float | None:
    return None if np.isnan(value) else value


def channel_metrics(model: TransferFunction, rows: pd.DataFrame) -> dict[str, float | int | None]:
    """Every figure of merit of ``model`` on the rows of one channel.

    Keys match :class:`ident.models.document.Metrics`; a figure that the data cannot define
    (R with one frequency, r̄σ with one amplitude) is None. So is R of a pure gain: R measures
    the fit against the mean of the data, and the best gain *is* that mean, so its R is 0 %
    however well it fits.
    """
    omega = rows["omega_rad_s"].to_numpy(float)
    g = complex_response(rows)
    groups = FrequencyGroups(omega)  # once: a dense sweep has many rows at few ω
    g_means = groups.mean(g)  # as frequency_means(rows), without its second complex_response
    fitted_means = model.freqresp(groups.omega)
    error = relative_error(g, fitted_means[groups.index])
    floor = nonlinearity_floor(omega, g, groups=groups)
    gain = model.is_pure_gain
    return {
        "R_pct": None if gain else _defined(goodness_of_fit(g_means, fitted_means, "root")),
        "R_squared_form_pct": None if gain else _defined(goodness_of_fit(g_means, fitted_means, "squared")),
        "r_sigma_pct": _defined(magnitude_dispersion(omega, g, "paper", groups=groups)),
        "r_sigma_printed_formula_pct": _defined(magnitude_dispersion(omega, g, "printed", groups=groups)),
        "rel_err": error,
        "rel_err_means": relative_error(g_means, fitted_means),
        "nonlinearity_floor": floor,
        "rel_err_over_floor": error / floor if floor > 0 else None,
        "n_rows": len(rows),
        "n_frequencies": groups.omega.size,
    }
