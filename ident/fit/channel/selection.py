"""Choosing the numerator and denominator orders from the data.

Every candidate structure is fitted and scored three ways. With :math:`N_r` real residuals
(twice the rows), *k* real parameters and :math:`S` the weighted sum of squared residuals:

.. math:: \\mathrm{AICc} = N_r \\ln\\frac{S}{N_r} + 2k + \\frac{2k(k+1)}{N_r - k - 1},
          \\qquad
          \\mathrm{BIC} = N_r \\ln\\frac{S}{N_r} + k \\ln N_r,

and the leave-one-frequency-out prediction error: each interior frequency in turn is left
out, the structure is refitted on the others, and the complex mean at the left-out frequency
is predicted,

.. math:: \\mathrm{CV} = \\sqrt{\\sum_j |\\bar G_j - \\hat G_{-j}(\\omega_j)|^2
                              \\Big/ \\sum_j |\\bar G_j|^2 } .

AICc and BIC assume independent residuals, which rows at several amplitudes of one frequency
are not (their scatter is the nonlinearity floor), so the choice rests on CV, with the
one-standard-error rule (Hastie, Tibshirani & Friedman, *The Elements of Statistical
Learning*, 2nd ed., §7.10): with :math:`L_j` the squared prediction error of fold *j*, a
structure is eligible when its :math:`\\sum_j L_j` is within one standard error,
:math:`\\sqrt{K}\\,\\mathrm{sd}(L_j)`, of the least; of the eligible ones the one with the fewest
parameters wins, and BIC breaks ties. With a handful of frequencies CV is noisy, and the rule
keeps it from rewarding a structure that got one lucky fold.

Each candidate is fitted from the data (the global search of
:func:`ident.fit.channel.optimize.fit_rational`) and also refitted from the fits of the candidates nested
in it, and the better fit is kept. One more numerator coefficient keeps the smaller fit's poles,
whose least-squares numerator can only fit better; one more pole is started far above the data,
where it hardly changes the response. So a structure never scores worse than one it contains;
the global search alone had kerosene Msx as 0/4 + τ at 120× the cost of its 0/2 + τ.

Each fold leaves out one interior frequency (not the lowest or highest, which would test
extrapolation) and refits the structure from scratch, with the same starts and search as the
full fit, never from the full fit's parameters: a refit started from the full fit stays in its
basin, so the full fit's shape leaks into every fold and the CV error falls far below what a
user gets by deleting that frequency and refitting. The fold predicts the complex mean of the
left-out rows. A candidate with a pole that the data cannot place
(:func:`ident.fit.credible.forbidden_poles`) is not eligible.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from ident.errors import FitError, ModelSpecError
from ident.fit.channel.optimize import FitResult, fit_rational
from ident.fit.channel.structure import Structure
from ident.fit.credible import forbidden_poles
from ident.fit.settings import FitOptions
from ident.fit.validation import held_out_error, held_out_frequencies, parameter_budget
from ident.metrics import relative_error
from ident.models.transfer_function import TransferFunction

MAX_DEN_ORDER = 4
MAX_EXCESS_NUM_ORDER = 2
RULE = (
    "leave-one-frequency-out CV with the one-standard-error rule: among structures whose CV error is within "
    "one standard error of the least, the one with the fewest parameters, then the least BIC"
)
#: The extra pole of a nested start sits this many times above the highest data frequency.
NESTED_POLE_FACTOR = 1e4


@dataclass(frozen=True)
class CandidateScore:
    """Scores of one candidate structure (see the module docstring)."""

    structure: Structure
    n_parameters: int
    rel_err: float
    aicc: float | None
    bic: float
    cv_rel_err: float | None
    cv_upper: float | None = None


def candidate_structures(
    n_frequencies: int, num_order: int | None, den_order: int | None, delay: str | float
) -> list[Structure]:
    """Structures to try: den order 0…4 and num order 0…den+2 unless fixed, that CV can fit."""
    dens = [den_order] if den_order is not None else list(range(MAX_DEN_ORDER + 1))
    candidates = []
    for n in dens:
        nums = [num_order] if num_order is not None else list(range(n + MAX_EXCESS_NUM_ORDER + 1))
        for m in nums:
            structure = Structure(m, n, delay)
            # leaving one frequency out must still leave enough data for the structure
            if structure.n_real_parameters <= parameter_budget(n_frequencies, left_out=1):
                candidates.append(structure)
    if not candidates:
        raise ModelSpecError(
            f"no structure can be chosen automatically from {n_frequencies} frequencies: cross-validation needs "
            "more real data than parameters with one frequency left out"
        )
    return candidates


def _information(cost: float, n_residuals: int, k: int) -> tuple[float | None, float]:
    log_likelihood_term = n_residuals * np.log(max(2.0 * cost, 1e-300) / n_residuals)
    aicc = None
    if n_residuals - k - 1 > 0:
        aicc = float(log_likelihood_term + 2 * k + 2 * k * (k + 1) / (n_residuals - k - 1))
    return aicc, float(log_likelihood_term + k * np.log(n_residuals))


def cross_validation_error(
    omega: np.ndarray,
    response: np.ndarray,
    weights: np.ndarray,
    structure: Structure,
    options: FitOptions,
) -> tuple[float, float] | None:
    """CV error and its one-standard-error upper end, or None if a fold cannot be fitted or its
    search does not converge (:mod:`ident.fit.search`: where it stops is then not a number the
    data determine).

    Each interior frequency is left out in turn and the structure refitted from scratch, with
    the same starts and search as the full fit; it predicts the complex mean there.
    """
    predicted, measured = [], []
    quiet = replace(options, uncertainty=False, polish=False)
    for w in held_out_frequencies(omega):
        train = omega != w
        try:
            result = fit_rational(omega[train], response[train], structure, quiet, weights[train])
        except (FitError, ModelSpecError):
            return None
        if not result.success:
            return None  # the search did not converge: the data do not place the structure without w
        predicted.append(result.model.freqresp(np.array([w]))[0])
        measured.append(response[~train].mean())
    if not predicted:
        return None
    losses = np.abs(np.array(predicted) - np.array(measured)) ** 2
    spread = float(np.sqrt(losses.size) * np.std(losses, ddof=1)) if losses.size > 1 else 0.0
    scale = float(np.sum(np.abs(np.array(measured)) ** 2))
    return held_out_error(predicted, measured), float(np.sqrt((float(np.sum(losses)) + spread) / scale))


def _nested_starts(
    structure: Structure, fitted: dict[tuple[int, int], TransferFunction], omega_max: float
) -> list[TransferFunction]:
    """Starts for ``structure`` from the fits of the structures with one coefficient fewer.

    (m − 1, n) gives its own poles and delay (the numerator is re-solved); (m, n − 1) gives its
    poles plus a real pole at :data:`NESTED_POLE_FACTOR` × ω_max.
    """
    m, n = structure.num_order, structure.den_order
    starts = []
    if (m - 1, n) in fitted:
        starts.append(fitted[m - 1, n])
    if (m, n - 1) in fitted:
        smaller = fitted[m, n - 1]
        far = np.polymul(smaller.den, [1.0, NESTED_POLE_FACTOR * omega_max])
        starts.append(TransferFunction(smaller.num, far, smaller.delay_s))
    return starts


def select_structure(
    omega: ArrayLike,
    response: ArrayLike,
    candidates: list[Structure],
    options: FitOptions | None = None,
    weights: ArrayLike | None = None,
    allow_out_of_band: bool = False,
    phase_sigma_rad: float | None = None,
) -> tuple[FitResult, list[CandidateScore]]:
    """Fit every candidate, score it, and return the chosen fit with all the scores.

    A candidate whose fit has a pole that :func:`ident.fit.credible.forbidden_poles` names is not
    cross-validated, and so never chosen, unless ``allow_out_of_band``. ``phase_sigma_rad``
    enters the chosen fit's covariance (:func:`ident.fit.channel.optimize.fit_rational`).
    """
    options = options or FitOptions()
    # candidates are compared unpolished and without covariance; only the chosen one gets both
    screening = replace(options, uncertainty=False, polish=False, stop_stalled=True)
    w = np.asarray(omega, dtype=float)
    g = np.asarray(response, dtype=complex)
    row_weights = np.ones(w.size) if weights is None else np.asarray(weights, dtype=float)
    fits: list[FitResult] = []
    scores: list[CandidateScore] = []
    fitted: dict[tuple[int, int], TransferFunction] = {}
    for structure in candidates:
        results = []
        for start in [None, *_nested_starts(structure, fitted, float(w.max()))]:
            try:
                results.append(fit_rational(w, g, structure, screening, row_weights, initial=start))
            except FitError:
                continue
        if not results:
            continue
        result = min(results, key=lambda r: r.cost)
        fitted[structure.num_order, structure.den_order] = result.model
        k = structure.n_real_parameters
        aicc, bic = _information(result.cost / float(np.mean(np.abs(g) ** 2)), 2 * w.size, k)
        rel_err = relative_error(g, result.model.freqresp(w))
        # a pole that the data cannot place: not a candidate (item 3 of the credible poles), and
        # not worth its folds
        forbidden = not allow_out_of_band and forbidden_poles(result.model.poles, w)
        cv = None if forbidden else cross_validation_error(w, g, row_weights, structure, options)
        fits.append(result)
        scores.append(CandidateScore(structure, k, rel_err, aicc, bic, *(cv or (None, None))))
    scored = [(s, f) for s, f in zip(scores, fits, strict=True) if s.cv_rel_err is not None]
    if not scored:
        raise FitError("order selection: no candidate structure could be cross-validated")
    best = min((s for s, _ in scored), key=lambda s: s.cv_rel_err)
    eligible = [(s, f) for s, f in scored if s.cv_rel_err <= best.cv_upper]
    score, screened = min(eligible, key=lambda item: (item[0].n_parameters, item[0].bic))
    final = fit_rational(w, g, score.structure, options, row_weights, screened.model, phase_sigma_rad)
    return (final if final.cost <= screened.cost else screened), scores
