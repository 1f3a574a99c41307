"""Weights of the output error, one per data row.

Schemes
-------
``unweighted`` (default)
    :math:`w_i = 1`. The complex output error in the units of the data, the measure the
    paper's R, our acceptance criterion and the moment balance of a vehicle all use; with the
    same number of amplitudes at every frequency it is also the fit to the complex means. It
    is the default because the alternatives need information the data rarely give: three
    amplitudes per frequency estimate a variance poorly, and relative weighting lets the
    smallest, least important loads (far below resonance) steer the model.
``relative``
    :math:`w_i = 1/|G_i|`: every row counts by its relative error, as on a Bode plot.
``inverse-variance``
    :math:`w_i = 1/\\sigma_j` at the row's frequency :math:`\\omega_j`, with
    :math:`\\sigma_j^2 = \\frac{1}{n-1}\\sum_{i \\in j}|G_i - \\bar G_j|^2` the spread across
    amplitudes. Where the phases lie on a grid (:mod:`ident.data.resolution`, σ_φ = Δ/√12),
    the rounding is an error the spread does not see (amplitudes that print the same phase
    share it), so :math:`\\sigma_j^2 + \\sigma_\\varphi^2\\,\\overline{|G|^2}_j` is used. A frequency
    where the amplitudes happen to agree would still get an unbounded weight on unrounded
    data, so :math:`\\sigma_j` is floored at a tenth of the median :math:`\\sigma`.
``user``
    Weights given per frequency (a CSV with columns ``omega_rad_s`` and ``weight``).
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ident._files import load_csv
from ident.data.harmonic import FrequencyGroups, complex_response
from ident.errors import DataError, ModelSpecError
from ident.fit.settings import WEIGHTINGS, Weighting


def spread_by_frequency(omega: NDArray, response: NDArray, groups: FrequencyGroups | None = None) -> NDArray:
    """Per-row :math:`\\sigma_j`, the sample spread of the complex response at its frequency;
    ``groups``: the rows of ``omega`` by frequency, where the caller has them."""
    groups = groups or FrequencyGroups(omega)
    single = np.flatnonzero(groups.counts < 2)
    if single.size:
        w = groups.omega[single[0]]
        raise ModelSpecError(f"inverse-variance weighting needs two or more amplitudes at every ω; ω={w} has one")
    mean = groups.mean(response)
    spread = np.sqrt(groups.sum(np.abs(response - mean[groups.index]) ** 2) / (groups.counts - 1))
    return spread[groups.index]


def load_user_weights(path: str | os.PathLike[str]) -> dict[float, float]:
    """Read a weights CSV: columns ``omega_rad_s`` and ``weight`` (> 0), one row per ω."""
    source = str(path)
    table = load_csv(path)
    for column in ("omega_rad_s", "weight"):
        if column not in table.columns:
            raise DataError(f"{source}: missing column {column}")
    weights: dict[float, float] = {}
    lines: dict[float, int] = {}
    for index, (omega, weight) in enumerate(zip(table["omega_rad_s"], table["weight"], strict=True)):
        try:
            omega, weight = float(omega), float(weight)
        except (TypeError, ValueError):
            raise DataError(f"{source}, line {index + 2}: omega_rad_s and weight must be numbers") from None
        if not (np.isfinite(weight) and weight > 0 and np.isfinite(omega) and omega > 0):
            raise DataError(f"{source}, line {index + 2}, field weight: must be a finite number > 0 at ω > 0")
        if omega in weights and weights[omega] != weight:
            raise DataError(
                f"{source}, line {index + 2}, field weight: {weight:g} at ω = {omega:g} rad/s, but line "
                f"{lines[omega]} gives {weights[omega]:g} for the same ω"
            )
        weights[omega], lines[omega] = weight, index + 2
    return weights


def row_weights(
    omega: ArrayLike,
    response: ArrayLike,
    scheme: Weighting = "unweighted",
    user: dict[float, float] | None = None,
    phase_sigma_rad: float | None = None,
) -> NDArray[np.float64]:
    """Weights :math:`w_i` for every row under ``scheme`` (see the module docstring);
    ``phase_sigma_rad`` is σ_φ of the phase grid (None: the phases are not rounded)."""
    w = np.asarray(omega, dtype=float)
    g = np.asarray(response, dtype=complex)
    if scheme == "unweighted":
        return np.ones(w.size)
    if scheme == "relative":
        magnitude = np.abs(g)
        if np.any(magnitude == 0):
            raise ModelSpecError("relative weighting needs every |G| > 0")
        return 1.0 / magnitude
    if scheme == "inverse-variance":
        groups = FrequencyGroups(w)
        sigma = spread_by_frequency(w, g, groups)
        if phase_sigma_rad:  # the rounding's variance |G|²σ_φ², averaged over the frequency's rows
            sigma = np.sqrt(sigma**2 + phase_sigma_rad**2 * groups.mean(np.abs(g) ** 2)[groups.index])
        return 1.0 / np.maximum(sigma, 0.1 * np.median(sigma))
    if scheme == "user":
        if not user:
            raise ModelSpecError("user weighting needs a weights file ({p})", p="weights")
        missing = sorted({float(x) for x in w} - set(user))
        if missing:
            raise ModelSpecError(f"the weights file has no weight for ω = {', '.join(map(str, missing))} rad/s")
        return np.array([user[float(x)] for x in w])
    raise ModelSpecError(f"weighting must be one of {', '.join(WEIGHTINGS)}, got {scheme!r}")


def weighted_rows(
    rows: pd.DataFrame,
    weighting: Weighting = "unweighted",
    user: dict[float, float] | None = None,
    phase_sigma_rad: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.complex128], NDArray[np.float64]]:
    """A channel's rows as a fit takes them: frequencies (rad/s), complex responses and weights
    (:func:`row_weights`)."""
    omega = rows["omega_rad_s"].to_numpy(float)
    response = complex_response(rows)
    return omega, response, row_weights(omega, response, weighting, user, phase_sigma_rad)
