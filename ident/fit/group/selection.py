"""Choosing a group's shared structure by honest leave-one-frequency-out cross-validation.

A *fold* leaves out every row of the group at one interior frequency (all but the lowest and
the highest: leaving out an end would test extrapolation, and would move the band in which
:mod:`ident.fit.group` lets the poles lie). The group is refitted from scratch on the other
rows, with the same starts and search as the full fit (:func:`ident.fit.group.solve.fit_group`),
never from the full fit's parameters, and each channel's model predicts the complex mean of
the left-out rows. Per channel,

.. math:: \\mathrm{CV}_c = \\sqrt{\\sum_f |\\hat G_{c,-f}(\\omega_f) - \\bar G_c(\\omega_f)|^2
                               \\Big/ \\sum_f |\\bar G_c(\\omega_f)|^2 },

which is what a user gets by deleting that frequency from the CSV and refitting the same
structure (:func:`cross_validate` does exactly that). A structure is scored by
:math:`\\sum_c \\mathrm{CV}_c`, each channel counting alike.

The search:

1. Each channel's best polynomial (order 0–2, no poles) and its CV. A channel whose
   polynomial predicts to within :data:`QUASI_STATIC_CV` is quasi-static: it takes no part in
   estimating the poles (Fsz = m x s² + …, the roll moments Msx).
2. For each shared denominator of :data:`DENOMINATORS` and each pole-estimation part of
   :data:`POLE_PARTS`, the poles are fitted in every fold (stage 1 of
   :func:`ident.fit.group.solve.fit_group`). Stage 2 fits each channel to the poles on its own, so
   the CV of every part of every channel follows from those fold poles at the cost of a linear
   solve and a delay search: each channel takes its part of least CV among
   :func:`channel_options` (a polynomial, or the modes with a polynomial of order −1 to 2, with a
   delay where the poles were estimated with one). That CV is the honest CV of the structure,
   not an approximation of it. Of the parts within :data:`TIE` (or :data:`TIE_ABSOLUTE`) of a
   channel's least CV, the one with the fewest parameters. A denominator with more parameters
   than a fold's frequencies determine is not tried.
3. Of all the candidates the least score wins; of those within :data:`TIE` of it, the one with
   the fewest parameters. It is fitted to all rows; if a mode of that fit sits on the damping
   floor (:func:`ident.fit.credible.modes_on_damping_floor`), or a pole on a bound of the search
   (:func:`ident.fit.credible.poles_on_bounds`), the candidate is rejected and the choice is made
   again among the others. A mode held there is
   as light as the nearest data frequency allows: its damping, which decides a closed loop, is
   the credibility rule's and not the data's. A candidate whose search does not converge in a
   fold (:mod:`ident.fit.search`: where two of its modes merge, no step improves on a point far
   from stationary) is rejected too: the data do not place its poles, and its held-out error,
   which depends on where such a search happens to stop, is not a number they determine. The
   quasi-static candidate has no modes, so a choice is always made.
4. The physics at DC. The slosh force (Fsx in pitch, Fsy in roll) has no static part: the loads
   exclude the weight, so it vanishes like s² (:func:`ident.models.mechanical.dc_zeros`). The
   chosen structure's grounded twin, the same with that channel times s² while the poles are
   fitted and after, is scored by the same folds. It is taken where the data leave the DC to
   the physics: the chosen fit's DC gain lies within :data:`DC_RESOLVED` standard errors of zero,
   and the twin's score within one standard error of the chosen's (:data:`MIN_FOLDS_FOR_STDERR`
   folds or more, :func:`ident.fit.validation.held_out_error_stderr`). Elsewhere the data win,
   and the document says why (``group.selection.dc_decision``). On Appendix B: LOX pitch is
   grounded; kerosene pitch resolves a DC gain (−265 ± 84 N/rad); roll rejects the zero.

Dense data. With more than :data:`DENSE_FOLDS` × 12 interior frequencies, the choice has
DENSE_FOLDS folds, each leaving out every DENSE_FOLDS-th of them (:func:`choice_folds`). With
more than :data:`ident.fit.group.solve.COARSE_FREQUENCIES` frequencies, steps 1–4 run on that
many of them (:func:`choice_frequencies`), and the chosen structure is fitted to every row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ident._parallel import fan_out
from ident.errors import ModelSpecError
from ident.fit.band import ParameterCovariance
from ident.fit.credible import modes_on_damping_floor, poles_on_bounds
from ident.fit.delay import default_max_delay
from ident.fit.group.model import ChannelData, ChannelPart, GroupFit, GroupStructure, PoleFit, data_frequencies
from ident.fit.group.problem import per_frequency
from ident.fit.group.solve import (
    coarse_frequencies,
    fit_group,
    fit_poles_each,
    group_scale,
    part_response,
    part_solution_each,
)
from ident.fit.group.uncertainty import dc_gains, joint_covariance
from ident.fit.validation import (
    MAX_FOLDS,
    held_out_error,
    held_out_error_stderr,
    held_out_frequencies,
    parameter_budget,
)

#: Shared denominators tried: (modes, real poles).
DENOMINATORS = ((1, 0), (1, 1), (2, 0))
#: The part of every non-quasi-static channel while the poles are estimated.
POLE_PARTS = (ChannelPart(True, 0), ChannelPart(True, 0, delay=True), ChannelPart(True, 1), ChannelPart(True, 2))
#: A channel whose best polynomial predicts its left-out frequencies to within this relative
#: error is quasi-static: far above what a load that follows the attitude leaves, far below a
#: resonant load's.
QUASI_STATIC_CV = 0.2
#: A DC gain further than this many standard errors from zero is resolved by the data (≈ 95 %).
DC_RESOLVED = 2.0
#: The fewest folds whose scatter gives a standard error (with two, the one-standard-error rule
#: would follow the noise of one fold).
MIN_FOLDS_FOR_STDERR = 3
#: Dense data's choice has this many folds: fold k leaves out every DENSE_FOLDS-th interior
#: frequency from the k-th on (:func:`choice_folds`), where there are more than DENSE_FOLDS ×
#: :data:`ident.fit.validation.MAX_FOLDS` of them.
DENSE_FOLDS = 4
#: Scores within this fraction of the least count as ties, which the fewest parameters break.
TIE = 0.02
#: A channel's parts also tie within this absolute CV error (1 % of its load): below what CFD
#: runs at three amplitudes resolve (their spread across amplitudes, the nonlinearity floor).
TIE_ABSOLUTE = 0.01
RULE = (
    "shared-mode leave-one-interior-frequency-out CV, each fold refitted from scratch: the least sum over "
    f"channels of CV errors; within {TIE:.0%} of it, the fewest parameters; a candidate whose fit to all rows "
    "has a mode on the damping floor or a pole on a bound of the search, or whose search does not converge in a "
    "fold, is rejected; then the chosen structure with the slosh force zero at DC (like s^2) is taken where the "
    f"data do not resolve its DC gain (within {DC_RESOLVED:g} standard errors of 0) and it scores within one "
    f"standard error of the chosen ({MIN_FOLDS_FOR_STDERR} folds or more)"
)


@dataclass(frozen=True)
class GroupScore:
    """One structure's honest CV error per channel (in channel order)."""

    structure: GroupStructure
    cv_rel_errors: tuple[float, ...]
    rejected: str | None = None  # why it may not be chosen
    converged: bool = True  # every fold's search converged; else its errors are not numbers the data determine
    cv_stderrs: tuple[float, ...] = ()  # each CV's standard error over the folds
    grounded: bool = False  # the loads with no static part are zero at DC (the physics)

    @property
    def score(self) -> float:
        r""":math:`\sum_c \mathrm{CV}_c`."""
        return float(sum(self.cv_rel_errors))

    @property
    def score_stderr(self) -> float:
        """Standard error of :attr:`score`: the sum of the channels' (their folds move together,
        as the channels share the poles)."""
        return float(sum(self.cv_stderrs))


@dataclass(frozen=True)
class GroupSelection:
    """The chosen structure fitted to all rows, its honest CV, and every candidate scored."""

    fit: GroupFit
    chosen: GroupScore
    candidates: tuple[GroupScore, ...]
    folds_omega: tuple[float, ...]
    dc_decision: str | None = None  # whether the loads with no static part were grounded, and why
    #: cov(θ) at ``fit`` (:func:`ident.fit.group.uncertainty.joint_covariance`), where the choice
    #: worked it out: the documents' standard errors then need not work it out again
    covariance: ParameterCovariance | None = None
    #: dense data: how many of their frequencies the choice was made on (:func:`choice_frequencies`);
    #: None where it saw every one
    chosen_on: int | None = None
    #: how many folds the choice had: one per frequency of ``folds_omega``, or :data:`DENSE_FOLDS`
    n_folds: int = 0


def interior_frequencies(channels: Sequence[ChannelData]) -> NDArray[np.float64]:
    """The group's frequencies that the folds leave out (:func:`ident.fit.validation.held_out_frequencies`)."""
    return held_out_frequencies(np.concatenate([c.omega for c in channels]))


def choice_frequencies(data_omega: NDArray) -> NDArray:
    """The frequencies on which a group's structure is chosen: all of sparse data; of dense data,
    the :func:`ident.fit.group.solve.coarse_frequencies` on which every fit already picks its basin.

    The choice refits every candidate in every fold, so its cost grows with the frequencies it
    sees: on all 10⁴ of a sweep it took 70 s. What it must tell apart, a mode that the data hold
    from one that they do not, shows at a few hundred frequencies as at 10⁵, as the basin does.
    The folds then leave out frequencies of that subset and refit on the rest of it, from
    scratch; the chosen structure is fitted to every row.
    """
    return coarse_frequencies(data_omega)


def choice_folds(channels: Sequence[ChannelData]) -> tuple[NDArray[np.float64], ...]:
    """The folds of a structure choice, each the frequencies it leaves out.

    Each of :func:`interior_frequencies` alone, but where there are more than
    :data:`DENSE_FOLDS` × :data:`ident.fit.validation.MAX_FOLDS` interior frequencies: then
    DENSE_FOLDS folds, fold k every DENSE_FOLDS-th interior frequency from the k-th on. Every
    interior frequency is then predicted once, by a fit that did not see it, at a third of the
    refits of twelve one-frequency folds; each fold still leaves out at least twelve, and a fit
    without a quarter of the frequencies sees every feature the data hold at three quarters of
    their density.
    """
    interior = np.unique(np.concatenate([c.omega for c in channels]))[1:-1]
    if interior.size <= DENSE_FOLDS * MAX_FOLDS:
        return tuple(np.array([w]) for w in interior_frequencies(channels))
    return tuple(interior[k::DENSE_FOLDS] for k in range(DENSE_FOLDS))


def without_frequency(channels: Sequence[ChannelData], omega: float) -> list[ChannelData]:
    """The channels with every row at ``omega`` removed."""
    return [c.select(c.omega != omega) for c in channels]


def without_fold(channels: Sequence[ChannelData], fold: NDArray) -> list[ChannelData]:
    """The channels with every row at the frequencies of ``fold`` removed."""
    return [c.select(~np.isin(c.omega, fold)) for c in channels]


def _fold_means(channel: ChannelData, folds: Sequence[NDArray]) -> list[complex]:
    return channel.means_at(np.concatenate(folds)) if folds else []


def _cv_error(channel: ChannelData, left_out: NDArray, predicted: NDArray) -> float:
    """A channel's CV error from its predictions at the ``left_out`` frequencies, one per fold."""
    return held_out_error(predicted, [channel.mean_at(w) for w in left_out])


def _channel_cv(
    means: Sequence[complex],
    part: ChannelPart,
    folds: Sequence[NDArray],
    fold_poles: Sequence[PoleFit],
    scale: float,
    solutions: Sequence[tuple[NDArray, float]],
) -> tuple[float, float]:
    """CV of one channel's part with each fold's poles (stage 2 of the fold refits), and its
    standard error (:func:`ident.fit.validation.held_out_error_stderr`); ``solutions`` are the
    part's :func:`ident.fit.group.solve.part_solution` on the channel without each fold's
    frequencies, ``means`` its means at them (:func:`_fold_means`)."""
    predicted = []
    for (x, tau), fold, poles in zip(solutions, folds, fold_poles, strict=True):
        predicted.append(part_response(x, tau, part, poles.modes, poles.real_poles, scale, fold))
    predicted = np.concatenate(predicted)
    return held_out_error(predicted, means), held_out_error_stderr(predicted, means)


def _fold_poles(
    channels: Sequence[ChannelData],
    structure: GroupStructure,
    folds: Sequence[NDArray],
    max_delay_s: float,
    allow_out_of_band: bool,
    effort: int = 1,
) -> list[PoleFit]:
    # the folds' searches in lockstep: the same structure on nearly the same data evaluates alike
    return fit_poles_each(
        [without_fold(channels, fold) for fold in folds],
        structure.pairs,
        structure.reals,
        structure.pole_parts,
        max_delay_s,
        allow_out_of_band,
        effort,
    )


def cross_validate(
    channels: Sequence[ChannelData],
    structure: GroupStructure,
    max_delay_s: float | None = None,
    allow_out_of_band: bool = False,
    effort: int = 1,
) -> GroupScore:
    """Honest CV of ``structure``: each fold refitted with :func:`fit_group`, from scratch."""
    folds = interior_frequencies(channels)
    if folds.size == 0:
        raise ModelSpecError("cross-validation needs at least 3 frequencies in the group")
    max_delay_s = default_max_delay(data_frequencies(channels)) if max_delay_s is None else max_delay_s
    predicted = np.zeros((len(channels), folds.size), dtype=complex)
    for f, omega in enumerate(folds):
        fit = fit_group(without_frequency(channels, omega), structure, max_delay_s, allow_out_of_band, effort)
        predicted[:, f] = [model.freqresp(np.array([omega]))[0] for model in fit.models]
    return GroupScore(structure, tuple(_cv_error(channel, folds, predicted[c]) for c, channel in enumerate(channels)))


def channel_options(n_frequencies: int, pairs: int, reals: int, allow_delay: bool) -> list[ChannelPart]:
    """Every channel part that a fold, with ``n_frequencies − 1`` frequencies, still determines."""
    options = [ChannelPart(False, p) for p in range(3)]
    if pairs + reals:
        delays = (False, True) if allow_delay else (False,)
        # up to s²: a dynamic load that carries the rigid inertia term (Msy = −J s² + …) needs it,
        # and without it the poles stand in for it, as a fake mode 4–5× above the data
        options += [ChannelPart(True, p, d) for p in (-1, 0, 1, 2) for d in delays]
    budget = parameter_budget(n_frequencies, left_out=1, spare=1)
    return [o for o in options if o.n_linear(pairs, reals) + int(o.delay) <= budget]


def _best_parts(
    channels: Sequence[ChannelData],
    options: Sequence[Sequence[ChannelPart]],
    folds: Sequence[NDArray],
    fold_poles: Sequence[PoleFit],
    max_delay_s: float,
) -> tuple[tuple[ChannelPart, ...], tuple[float, ...], tuple[float, ...]]:
    """Each channel's part, of its ``options``, with the poles of each of ``folds``: of the parts
    whose CV is within :data:`TIE` (or :data:`TIE_ABSOLUTE`) of the least, the one with the
    fewest parameters; its CV and the CV's standard error."""
    scale = group_scale(channels)
    pairs, reals = len(fold_poles[0].modes), len(fold_poles[0].real_poles)
    # once for every part: a dense choice's 254 means took a quarter of its time per part
    reduced = [[without_fold([channel], fold)[0] for fold in folds] for channel in channels]
    # every part of every channel in every fold at once: their delay searches run in lockstep
    calls = [
        (rows, o, poles.modes, poles.real_poles, scale, max_delay_s)
        for channel_rows, allowed in zip(reduced, options, strict=True)
        for o in allowed
        for rows, poles in zip(channel_rows, fold_poles, strict=True)
    ]
    solutions = iter(part_solution_each(calls))
    parts, errors, stderrs = [], [], []
    for channel, allowed in zip(channels, options, strict=True):
        means = _fold_means(channel, folds)
        scored = [_channel_cv(means, o, folds, fold_poles, scale, [next(solutions) for _ in folds]) for o in allowed]
        least = min(cv for cv, _ in scored)
        tied = [k for k, (cv, _) in enumerate(scored) if cv <= max(least * (1 + TIE), least + TIE_ABSOLUTE)]
        cost = [o.n_linear(pairs, reals) + int(o.delay) for o in allowed]
        best = min(tied, key=lambda k: (cost[k], scored[k][0]))
        parts.append(allowed[best])
        errors.append(scored[best][0])
        stderrs.append(scored[best][1])
    return tuple(parts), tuple(errors), tuple(stderrs)


def _fold_name(fold: NDArray) -> str:
    """A fold's left-out frequencies for a message: the one, or the first of every DENSE_FOLDS-th."""
    return f"{fold[0]:g}" if fold.size == 1 else f"{fold[0]:g}, every {DENSE_FOLDS}th interior frequency on"


def _not_placed(fit: GroupFit, data_omega: NDArray, allow_out_of_band: bool) -> str | None:
    """Why ``fit`` may not ship: a mode on its damping floor, or a pole on a bound of the search,
    where the data cannot place it; None if neither (nor with ``allow_out_of_band``)."""
    if allow_out_of_band:
        return None
    held = modes_on_damping_floor(fit.modes, data_omega)
    if held:
        modes = ", ".join(f"ωn {m.omega_n:.4g} rad/s, ζ {m.zeta:.3g}" for m in held)
        return f"its mode ({modes}) sits on the damping floor: the data cannot place it"
    bounded = poles_on_bounds(fit.modes, fit.real_poles, data_omega)
    return "; ".join(bounded) if bounded else None


def _grounded(options: Sequence[ChannelPart], dc_zeros: int) -> list[ChannelPart]:
    """The ``options`` with ``dc_zeros`` zeros at DC and the same total polynomial order, where
    one remains (:meth:`ChannelPart.grounded`)."""
    return [g for g in (o.grounded(dc_zeros) for o in options) if g is not None]


def _grounded_twin(
    channels: Sequence[ChannelData],
    merged: Sequence[ChannelData],
    folds: Sequence[NDArray],
    chosen: GroupScore,
    fit: GroupFit,
    covariance: ParameterCovariance | None,
    zeros: Sequence[int],
    options: Sequence[ChannelPart],
    max_delay_s: float,
    allow_out_of_band: bool,
    effort: int = 1,
) -> tuple[GroupScore | None, GroupFit | None, str] | None:
    """The chosen structure with the channels of ``zeros`` > 0 grounded (zero at DC, also while
    the poles are fitted), scored by the same folds and fitted, and why it is taken or not.
    ``covariance`` is ``fit``'s (:func:`ident.fit.group.uncertainty.joint_covariance`).

    It is taken where the data leave the DC to the physics: every such channel's DC gain in
    ``fit`` lies within :data:`DC_RESOLVED` standard errors of zero (:func:`ident.fit.group.
    uncertainty.dc_gains`), and the twin's score is within one standard error of the chosen's
    (the one-standard-error rule: the folds cannot tell them apart), with at least
    :data:`MIN_FOLDS_FOR_STDERR` folds. The twin is not scored where the DC gains are resolved
    or the folds are too few. None where no carrier has zeros.
    """
    structure = chosen.structure
    grounded = [k for k, (n, part) in enumerate(zip(zeros, structure.parts, strict=True)) if n and part.dynamic]
    if not grounded:
        return None
    gains = dc_gains(fit, channels, covariance)
    resolved = [k for k in grounded if gains[k][1] is None or abs(gains[k][0]) > DC_RESOLVED * gains[k][1]]
    gain_text = ", ".join(f"{gains[k][0]:.4g} ± {gains[k][1] or float('nan'):.3g}" for k in grounded)
    if resolved:
        return None, None, f"not grounded: the data resolve a DC gain ({gain_text}), and the data win over the physics"
    if len(folds) < MIN_FOLDS_FOR_STDERR:
        return None, None, f"not grounded: {len(folds)} folds cannot tell a grounded structure from the free one"
    base = next(p for p in structure.pole_parts if p.dynamic)
    pole_parts = tuple(
        (part.grounded(n) or ChannelPart(True, -1, part.delay, n)) if n and part.dynamic else part
        for n, part in zip(zeros, structure.pole_parts, strict=True)
    )
    twin_structure = GroupStructure(structure.pairs, structure.reals, pole_parts, pole_parts)
    try:
        fold_poles = _fold_poles(merged, twin_structure, folds, max_delay_s, allow_out_of_band, effort)
    except ModelSpecError:
        return None
    kept = [o for o in options if not o.dynamic or o.delay == base.delay]
    own = [
        _grounded(kept, n) if k in grounded else [part]
        for k, (n, part) in enumerate(zip(zeros, structure.parts, strict=True))
    ]
    parts, errors, stderrs = _best_parts(merged, own, folds, fold_poles, max_delay_s)
    twin = GroupScore(
        GroupStructure(structure.pairs, structure.reals, parts, pole_parts),
        errors,
        None,
        all(p.converged for p in fold_poles),
        stderrs,
        grounded=True,
    )
    if not twin.converged:
        reason = "its search did not converge in a fold"
    elif twin.score > chosen.score + chosen.score_stderr:
        reason = (
            f"it predicts worse ({twin.score:.3f} against {chosen.score:.3f} ± {chosen.score_stderr:.3f}): "
            "the data reject a zero at DC"
        )
    else:
        twin_fit = fit_group(channels, twin.structure, max_delay_s, allow_out_of_band, effort)
        if _not_placed(twin_fit, data_frequencies(channels), allow_out_of_band) is None:
            return (
                twin,
                twin_fit,
                (
                    f"grounded: the data do not resolve the DC gain ({gain_text}) and the zero at DC predicts within "
                    f"one standard error ({twin.score:.3f} against {chosen.score:.3f} ± {chosen.score_stderr:.3f})"
                ),
            )
        reason = "a mode of its fit sits on the damping floor or a pole on a bound"
    return replace(twin, rejected=reason), None, f"not grounded: {reason}"


@dataclass(frozen=True)
class _Trial:
    """One modal candidate of a choice: the group's merged rows, its structure while the poles
    are estimated, each channel's parts to choose from, and the folds."""

    merged: Sequence[ChannelData]
    structure: GroupStructure
    options: Sequence[Sequence[ChannelPart]]
    folds: Sequence[NDArray]
    max_delay_s: float
    allow_out_of_band: bool
    effort: int


def _scored(trial: _Trial) -> GroupScore | None:
    """The candidate's poles refitted in every fold and each channel's best part on them
    (:func:`_best_parts`); None where a fold's data do not determine its parameters, or where no
    channel takes the poles (the quasi-static candidate, scored already)."""
    merged, folds, pole_parts = trial.merged, trial.folds, trial.structure.pole_parts
    try:
        fold_poles = _fold_poles(
            merged, trial.structure, folds, trial.max_delay_s, trial.allow_out_of_band, trial.effort
        )
    except ModelSpecError:
        return None  # more parameters than a fold's data determine
    parts, errors, stderrs = _best_parts(merged, trial.options, folds, fold_poles, trial.max_delay_s)
    if not any(p.dynamic for p in parts):
        return None
    unconverged = [_fold_name(f) for f, p in zip(folds, fold_poles, strict=True) if not p.converged]
    rejected = None
    if unconverged:
        rejected = (
            f"its search did not converge without ω = {', '.join(unconverged)} rad/s: "
            "the data do not place its poles there (its held-out errors are not written)"
        )
    structure = GroupStructure(trial.structure.pairs, trial.structure.reals, parts, pole_parts)
    return GroupScore(structure, errors, rejected, not unconverged, stderrs)


def select_group(
    channels: Sequence[ChannelData],
    allow_delay: bool = True,
    allow_out_of_band: bool = False,
    max_delay_s: float | None = None,
    dc_zeros: Sequence[int] | None = None,
    effort: int = 1,
) -> GroupSelection:
    """Choose and fit a group's shared structure (see the module docstring).

    ``dc_zeros`` gives each channel's zeros at DC that the physics asks for (default none): the
    chosen structure's grounded twin (:func:`_grounded_twin`) is then tried, and taken where the
    data leave the DC to the physics. ``effort`` is every fit's search effort
    (:func:`ident.fit.group.solve.fit_poles`).

    Raises
    ------
    ModelSpecError
        if the group has fewer than 3 frequencies, so that no fold can be left out.
    """
    data_omega = data_frequencies(channels)
    scored_on = choice_frequencies(data_omega)
    dense = scored_on.size < data_omega.size
    scoring = [c.select(np.isin(c.omega, scored_on)) for c in channels] if dense else list(channels)
    folds = choice_folds(scoring)
    if not folds:
        raise ModelSpecError("choosing the structure needs at least 3 frequencies in the group")
    max_delay_s = default_max_delay(data_omega) if max_delay_s is None else max_delay_s
    n_frequencies = min(c.frequencies[0].size for c in scoring)
    zeros = tuple(dc_zeros) if dc_zeros is not None else (0,) * len(channels)
    no_poles = [PoleFit((), (), 0.0, 0, 0)] * len(folds)
    # the folds' many refits take each frequency's rows merged once: the same fits (per_frequency)
    merged = [per_frequency(c) for c in scoring]
    static_options = channel_options(n_frequencies, 0, 0, False)
    static, static_cv, static_se = _best_parts(merged, [static_options] * len(channels), folds, no_poles, max_delay_s)
    candidates = [GroupScore(GroupStructure(0, 0, static, static), static_cv, cv_stderrs=static_se)]
    carriers = [cv > QUASI_STATIC_CV for cv in static_cv]
    trials = []
    for pairs, reals in DENOMINATORS if any(carriers) else ():
        options = channel_options(n_frequencies, pairs, reals, allow_delay)
        for base in POLE_PARTS:
            if base not in options:
                continue
            pole_parts = tuple(base if carrier else part for carrier, part in zip(carriers, static, strict=True))
            # a channel with modes keeps the delay choice its poles were placed with: a delay added
            # to poles placed without one trades with their phase, and then predicts worse
            # and a quasi-static channel stays a polynomial: it takes no part in placing the poles
            kept = [o for o in options if not o.dynamic or o.delay == base.delay]
            own = [kept if carrier else static_options for carrier in carriers]
            structure = GroupStructure(pairs, reals, pole_parts, pole_parts)
            trials.append(_Trial(merged, structure, own, folds, max_delay_s, allow_out_of_band, effort))
    # each candidate's folds are refitted on their own: on the cores that the other groups leave idle
    candidates += [score for score in fan_out(_scored, trials) if score is not None]
    chosen_on, n_folds = (scored_on.size if dense else None), len(folds)
    while True:
        standing = [c for c in candidates if c.rejected is None]
        least = min(c.score for c in standing)
        chosen = min(
            (c for c in standing if c.score <= least * (1 + TIE)), key=lambda c: (c.structure.n_parameters(), c.score)
        )
        fit = fit_group(channels, chosen.structure, max_delay_s, allow_out_of_band, effort)
        reason = _not_placed(fit, data_omega, allow_out_of_band)
        if reason is None:
            fold_omega = tuple(float(w) for w in np.sort(np.concatenate(folds)))
            options = channel_options(n_frequencies, chosen.structure.pairs, chosen.structure.reals, allow_delay)
            covariance = joint_covariance(fit, channels)
            twin = _grounded_twin(
                channels, merged, folds, chosen, fit, covariance, zeros, options, max_delay_s, allow_out_of_band, effort
            )
            if twin is None:
                return GroupSelection(fit, chosen, tuple(candidates), fold_omega, None, covariance, chosen_on, n_folds)
            score, twin_fit, note = twin
            if score is not None:
                candidates.append(score)
            if twin_fit is not None and score is not None:
                return GroupSelection(twin_fit, score, tuple(candidates), fold_omega, note, None, chosen_on, n_folds)
            return GroupSelection(fit, chosen, tuple(candidates), fold_omega, note, covariance, chosen_on, n_folds)
        candidates[candidates.index(chosen)] = replace(chosen, rejected=reason)
