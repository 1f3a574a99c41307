"""Fitting a shared-mode group, in two stages, as multi-output vector fitting does.

Stage 1 (:func:`fit_poles`) fits the poles jointly to the channels that carry them, minimising
:math:`\\sum_c \\lVert w (G_c - \\hat G_c)\\rVert^2 / \\lVert w G_c\\rVert^2`: each channel
normalised by its own norm, so channels in N and N·m weigh alike and the cost is the sum of the
channels' squared relative errors. The residues and polynomial coefficients enter linearly and
are solved for at every step (variable projection, :mod:`ident.fit.group.problem`); the search
moves only the poles and the delays, from a fixed grid of starts, by the search of
:mod:`ident.fit.search`. Stage 2 (:func:`fit_to_poles`) fits each channel's own part to those
poles: its residues and polynomial by least squares, its delay by the same search.

Cross-validation fits one structure to the folds' nearly equal data: :func:`fit_poles_each`
and :func:`part_solution_each` run the searches of every fold (and of every channel part) in
lockstep (:func:`ident.fit.search.searches_in_lockstep`), each round's evaluations in one call,
with the numbers of each fit made alone.

The poles are credible by construction (:mod:`ident.fit.credible`, unless
``allow_out_of_band``): no lightly damped mode sits past the last data point, where a closed
loop would take it for physics.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ident.errors import ModelSpecError
from ident.fit.credible import Mode
from ident.fit.delay import default_max_delay, delay_grid
from ident.fit.group.model import (
    ChannelData,
    ChannelPart,
    GroupFit,
    GroupStructure,
    PoleFit,
    channel_basis,
    data_frequencies,
)
from ident.fit.group.problem import GroupProblem, ProblemStack, per_frequency, scatter_norms
from ident.fit.least_squares import ScaledSolver
from ident.fit.memo import remembered
from ident.fit.search import SearchResult, first_least, found_twice, searches_in_lockstep
from ident.fit.validation import parameter_budget
from ident.models.transfer_function import ParallelForm, TransferFunction

#: Starts refined by a short screening search (of SCREENING_NFEV evaluations), best first; the
#: best of them is then converged (:mod:`ident.fit.search`).
LOCAL_SEARCHES = 3
SCREENING_NFEV = 20
#: Dense data score their starts and run the screening searches on this many of their
#: frequencies (:func:`coarse_frequencies`); the converged search runs on all of them.
COARSE_FREQUENCIES = 256


def channel_model(
    x: NDArray,
    part: ChannelPart,
    omega_n: NDArray,
    zeta: NDArray,
    reals: NDArray,
    omega_scale: float,
    delay_s: float,
) -> TransferFunction:
    """The physical model of a channel whose linear parameters over :func:`channel_basis` are x."""
    s0 = omega_scale
    sections, k = [], 0
    if part.dynamic:
        for wn, ze in zip(omega_n, zeta, strict=True):
            # (u s̃ + v)/(s̃² + 2ζω̃ s̃ + ω̃²) = (u s0 s + v s0²)/(s² + 2ζω s + ω²)
            sections.append((np.array([x[k] * s0, x[k + 1] * s0**2]), np.array([1.0, 2 * ze * wn, wn**2])))
            k += 2
        for p in reals:
            sections.append((np.array([x[k] * s0]), np.array([1.0, p])))
            k += 1
    poly = x[k:] * s0 ** -np.arange(part.poly_order, -1, -1.0)
    num, den = ParallelForm(sections, poly if poly.size else [0.0]).num_den()
    if part.dc_zeros:  # s̃ⁿ = sⁿ/s0ⁿ
        num = np.concatenate([num, np.zeros(part.dc_zeros)]) / s0**part.dc_zeros
    return TransferFunction(num, den, delay_s)


def _pole_arrays(modes: Sequence[Mode], real_poles: Sequence[float]) -> tuple[NDArray, NDArray, NDArray]:
    """The modes' natural frequencies (rad/s) and damping ratios, and the real poles' |p| (rad/s),
    as the arrays :func:`channel_basis` and :func:`channel_model` take."""
    return np.array([m.omega_n for m in modes]), np.array([m.zeta for m in modes]), np.array(real_poles, dtype=float)


def fit_to_poles(
    channel: ChannelData,
    part: ChannelPart,
    modes: Sequence[Mode],
    real_poles: Sequence[float],
    omega_scale: float,
    max_delay_s: float,
) -> TransferFunction:
    """One channel's part fitted with the poles held (:func:`part_solution`), as its model."""
    x, tau = part_solution(channel, part, modes, real_poles, omega_scale, max_delay_s)
    return channel_model(x, part, *_pole_arrays(modes, real_poles), omega_scale, tau)


def part_response(
    x: NDArray,
    tau: float,
    part: ChannelPart,
    modes: Sequence[Mode],
    real_poles: Sequence[float],
    omega_scale: float,
    omega: NDArray,
) -> NDArray:
    r"""The response at ``omega`` (rad/s) of the part whose linear parameters over
    :func:`channel_basis` are x, delayed by τ: :math:`e^{-j\omega\tau} B(j\omega) x`, the
    :func:`channel_model` of x without forming its N(s)/D(s) (a fold's prediction needs one point)."""
    basis = channel_basis(1j * omega / omega_scale, part, *_pole_arrays(modes, real_poles), omega_scale)
    return (basis @ x) * np.exp(-1j * omega * tau)


@remembered  # validation refits the same reduced data many times over (ident.fit.memo)
def part_solution(
    channel: ChannelData,
    part: ChannelPart,
    modes: Sequence[Mode],
    real_poles: Sequence[float],
    omega_scale: float,
    max_delay_s: float,
) -> tuple[NDArray, float]:
    """One channel's part fitted with the poles held: its linear parameters x over
    :func:`channel_basis` by least squares and, for a delayed part, τ (s) from the best point of
    :func:`delay_grid`, converged by the search of :mod:`ident.fit.search`. The rows of a
    frequency are merged first (:func:`per_frequency`): the same least-squares solution; what
    they took out is kept as one constant residual."""
    return _part_solutions_in_lockstep([(channel, part, modes, real_poles, omega_scale, max_delay_s)])[0]


def part_solution_each(calls: Sequence[tuple]) -> list[tuple[NDArray, float]]:
    """``[part_solution(*arguments) for arguments in calls]``, the same solutions, remembered alike
    (:mod:`ident.fit.memo`), with the delay searches of all of them run in lockstep
    (:func:`ident.fit.search.searches_in_lockstep`): a structure's every part of a channel, in every fold."""
    return part_solution.each(calls, _part_solutions_in_lockstep)


def _part_solutions_in_lockstep(calls: Sequence[tuple]) -> list[tuple[NDArray, float]]:
    """:func:`part_solution` of each of ``calls``, the delay searches beside each other."""
    fits = [_PartFit(*arguments) for arguments in calls]
    delayed = [k for k, fit in enumerate(fits) if fit.part.delay]
    starts = [[fits[k].grid_start()] for k in delayed]
    lower, upper = [[0.0]] * len(delayed), [[fits[k].max_delay_s] for k in delayed]
    searches = _DelaySearches([fits[k] for k in delayed])
    taus = [0.0] * len(fits)
    for k, result in zip(delayed, searches_in_lockstep(searches, starts, lower, upper) if delayed else [], strict=True):
        taus[k] = float(result.x[0])
    return [(fit.solve(fit.delayed(tau))[0], tau) for fit, tau in zip(fits, taus, strict=True)]


class _PartFit:
    """One channel's part fitted to held poles (:func:`part_solution`): its weighted basis A,
    factored once (the poles are held: one factorisation serves every delay), and the residual
    and Jacobian of its delay search."""

    def __init__(
        self,
        channel: ChannelData,
        part: ChannelPart,
        modes: Sequence[Mode],
        real_poles: Sequence[float],
        omega_scale: float,
        max_delay_s: float,
    ) -> None:
        self.channel = channel = per_frequency(channel)
        self.part, self.max_delay_s = part, max_delay_s
        self.scatter, self.scatter_turn = scatter_norms(channel)
        basis = channel_basis(1j * channel.omega / omega_scale, part, *_pole_arrays(modes, real_poles), omega_scale)
        basis = basis * channel.weights[:, None]
        self.a = np.vstack([basis.real, basis.imag])
        self.solver = ScaledSolver(self.a)
        self.weighted = channel.weights * channel.response  # the data the delay turns
        self._last: dict[float, NDArray] = {}  # the delayed data at the last τ

    def delayed(self, tau: float) -> NDArray:
        r"""The weighted data with the delay moved onto them, :math:`w y e^{j\omega\tau}`."""
        if tau not in self._last:
            self._last.clear()
            self._last[tau] = self.weighted * np.exp(1j * self.channel.omega * tau)
        return self._last[tau]

    def solve(self, y: NDArray) -> tuple[NDArray, NDArray]:
        """x = A⁺b for the delayed data y, and the residual Ax − b with the scatter the merge took
        out (and a zero for its turn by τ, :func:`per_frequency`)."""
        b = np.concatenate([y.real, y.imag])
        x = self.solver.solve(b)
        return x, np.concatenate([self.a @ x - b, [self.scatter, 0.0]])

    def jacobian(self, y: NDArray) -> NDArray:
        """∂r/∂τ where the delayed data are y: Kaufman's −P⊥ ∂b/∂τ, then the scatter's turn."""
        d = 1j * self.channel.omega * y
        return self._jacobian_of(-np.concatenate([d.real, d.imag]))

    def _jacobian_of(self, derivative: NDArray) -> NDArray:
        # the scatter: a constant residual, turned by τ (per_frequency)
        return np.vstack([self.solver.project_out(derivative[:, None]), [[0.0]], [[self.scatter_turn]]])

    def grid_start(self) -> float:
        """The best τ of :func:`delay_grid` (the scatter adds alike to every one)."""
        grid = delay_grid(self.max_delay_s, self.channel.omega.max())
        # delayed(t) of every t at once, each element the same expression
        delayed_grid = self.weighted[:, None] * np.exp(1j * self.channel.omega[:, None] * grid)
        targets = np.concatenate([delayed_grid.real, delayed_grid.imag])
        return grid[int(np.argmin(np.sum((self.a @ self.solver.solve(targets) - targets) ** 2, axis=0)))]


class _DelaySearches:
    """The delay searches of several :class:`_PartFit` at once (an :class:`ident.fit.search.
    Evaluator`): the delayed data of the points of channels with as many rows in one call, each
    element the same expression as :meth:`_PartFit.delayed`; the solves point by point."""

    def __init__(self, fits: Sequence[_PartFit]) -> None:
        self.fits = list(fits)
        sizes = [fit.channel.omega.size for fit in fits]
        self.size_of = np.array(sizes)
        # per number of rows: the weighted data and the frequencies of its fits, and each fit's row there
        self.row_of = np.array([sizes[:k].count(size) for k, size in enumerate(sizes)])
        self.classes = {}
        for size in dict.fromkeys(sizes):
            members = [fit for fit in fits if fit.channel.omega.size == size]
            weighted = np.stack([fit.weighted for fit in members])
            self.classes[size] = weighted, np.stack([fit.channel.omega for fit in members])
        self._picked: dict[bytes, list[tuple[NDArray, NDArray, NDArray]]] = {}

    def _classes_of(self, searches: Sequence[int]) -> list[tuple[NDArray, NDArray, NDArray]]:
        """Per number of rows among the searches of a batch: their places in it, their weighted
        data and their frequencies; picked once per batch of searches, which repeats from round to round."""
        index = np.asarray(searches, dtype=int)
        key = index.tobytes()
        if key not in self._picked:
            sizes, self._picked[key] = self.size_of[index], []
            for size, (weighted, omega) in self.classes.items():
                mine = np.flatnonzero(sizes == size)
                if mine.size:
                    rows = self.row_of[index[mine]]
                    self._picked[key].append((mine, weighted[rows], omega[rows]))
        return self._picked[key]

    def residuals(self, points: NDArray, searches: Sequence[int]) -> list[tuple[NDArray, NDArray]]:
        delayed: list[NDArray] = [np.empty(0)] * len(searches)
        for mine, weighted, omega in self._classes_of(searches):
            for k, y in zip(mine.tolist(), weighted * np.exp(1j * omega * points[mine, :1]), strict=True):
                delayed[k] = y
        return [(self.fits[k].solve(y)[1], y) for k, y in zip(searches, delayed, strict=True)]

    def jacobians(self, points: NDArray, states: Sequence[NDArray], searches: Sequence[int]) -> list[NDArray]:
        jacobians: list[NDArray] = [np.empty(0)] * len(searches)
        for mine, _, omega in self._classes_of(searches):
            turned = 1j * omega * np.array([states[k] for k in mine.tolist()])  # _PartFit.jacobian, all at once
            derivatives = -np.concatenate([turned.real, turned.imag], axis=1)
            for k, derivative in zip(mine.tolist(), derivatives, strict=True):
                jacobians[k] = self.fits[searches[k]]._jacobian_of(derivative)
        return jacobians

    def gradients(self, points: NDArray, searches: Sequence[int]) -> NDArray:
        evaluated = self.residuals(points, searches)
        jacobians = self.jacobians(points, [y for _, y in evaluated], searches)
        return np.array([j.T @ r for j, (r, _) in zip(jacobians, evaluated, strict=True)])


def group_scale(channels: Sequence[ChannelData]) -> float:
    """ω₀, the geometric mean of a group's lowest and highest data frequency (rad/s)."""
    return float(np.sqrt(min(c.omega.min() for c in channels) * max(c.omega.max() for c in channels)))


def coarse_frequencies(data_omega: NDArray) -> NDArray:
    """The frequencies on which :func:`fit_poles` scores its starts and screens their basins:
    all of sparse data; of more than :data:`COARSE_FREQUENCIES`, that many, evenly spaced by rank
    (the lowest and the highest among them). Which basin the poles lie in shows at a few hundred
    frequencies as it does at 10⁵; what a 10⁵-point sweep adds is precision, which the converged
    search on every row gives."""
    if data_omega.size <= COARSE_FREQUENCIES:
        return data_omega
    return data_omega[np.round(np.linspace(0, data_omega.size - 1, COARSE_FREQUENCIES)).astype(int)]


@remembered
def fit_poles(
    channels: Sequence[ChannelData],
    pairs: int,
    reals: int,
    parts: Sequence[ChannelPart],
    max_delay_s: float,
    allow_out_of_band: bool = False,
    effort: int = 1,
) -> PoleFit:
    """Stage 1: the shared poles, fitted jointly to the channels whose part is dynamic.

    The global search scores every point of a fixed grid over the poles (:meth:`GroupProblem.
    start_points`), with each delay set to its best on a grid, runs short Levenberg–Marquardt
    searches from the :data:`LOCAL_SEARCHES` best and converges the best of those. Dense data
    score and screen on :func:`coarse_frequencies`, then converge on every row. The grid
    depends only on the data band, so the fit is deterministic. ``effort`` K multiplies the
    grid's frequencies and the short searches (``ident fit --search-effort K``); above 1, the
    short searches are converged, best first, until two reach the least cost to within
    :data:`ident.fit.search.REPEAT_RTOL` (at most all K × :data:`LOCAL_SEARCHES` of them), and the
    first of those is the fit: a check that the optimum is the least the starts find, not the first.
    """
    return _fit_poles_in_lockstep([channels], pairs, reals, parts, max_delay_s, allow_out_of_band, effort)[0]


def fit_poles_each(
    channel_sets: Sequence[Sequence[ChannelData]],
    pairs: int,
    reals: int,
    parts: Sequence[ChannelPart],
    max_delay_s: float,
    allow_out_of_band: bool = False,
    effort: int = 1,
) -> list[PoleFit]:
    """:func:`fit_poles` of each of ``channel_sets`` (the folds of a cross-validation), the same
    fits, remembered alike (:mod:`ident.fit.memo`), with the searches of all the sets run in
    lockstep (:func:`ident.fit.search.searches_in_lockstep`): the screening searches of every set
    at once, then the converging ones. Each fold is fitted from its own starts, as on its own."""
    shared = (pairs, reals, parts, max_delay_s, allow_out_of_band, effort)
    calls = [(channels, *shared) for channels in channel_sets]
    return fit_poles.each(calls, lambda missing: _fit_poles_in_lockstep([call[0] for call in missing], *shared))


def _fit_poles_in_lockstep(
    channel_sets: Sequence[Sequence[ChannelData]],
    pairs: int,
    reals: int,
    parts: Sequence[ChannelPart],
    max_delay_s: float,
    allow_out_of_band: bool,
    effort: int,
) -> list[PoleFit]:
    """:func:`fit_poles` of each channel set, its searches beside the others' (:func:`fit_poles_each`)."""
    carriers = [k for k, part in enumerate(parts) if part.dynamic]
    if not pairs + reals or not carriers:
        return [PoleFit((), (), 0.0, 0, 0) for _ in channel_sets]
    problems = [
        _pole_problems(channels, pairs, reals, parts, carriers, max_delay_s, allow_out_of_band)
        for channels in channel_sets
    ]
    scored = [
        sorted(coarse.score_starts(coarse.start_points(effort)), key=lambda item: item[0]) for _, coarse in problems
    ]
    nfev = [len(fold_starts) for fold_starts in scored]
    # short searches from the best starts pick the basins; effort 1 converges the best of them,
    # a higher effort converges them, best first, until the least cost is found twice
    best = [fold_starts[: LOCAL_SEARCHES * effort] for fold_starts in scored]
    owners = [f for f, fold_starts in enumerate(best) for _ in fold_starts]
    starts = [z0 for fold_starts in best for _, z0 in fold_starts]
    screened = _in_lockstep([problems[f][1] for f in owners], starts, SCREENING_NFEV)
    ranked: list[list[SearchResult]] = [[] for _ in channel_sets]
    for f, result in zip(owners, screened, strict=True):
        ranked[f].append(result)
        nfev[f] += result.nfev
    # stable: of equal costs, the better start first
    ranked = [sorted(results, key=lambda r: r.cost) for results in ranked]
    converged: list[list[SearchResult]] = [[] for _ in channel_sets]
    going = list(range(len(channel_sets)))
    while going:
        results = _in_lockstep([problems[f][1] for f in going], [ranked[f][len(converged[f])].x for f in going])
        for f, result in zip(going, results, strict=True):
            converged[f].append(result)
            nfev[f] += result.nfev
        going = [
            f
            for f in going
            if effort > 1 and not found_twice([r.cost for r in converged[f]]) and len(converged[f]) < len(ranked[f])
        ]
    finals = [results[first_least([r.cost for r in results])] for results in converged]
    # converged on the subset first: the search on every row then starts at its end
    dense = [f for f, (problem, coarse) in enumerate(problems) if coarse is not problem]
    refined = _in_lockstep([problems[f][0] for f in dense], [finals[f].x for f in dense])
    for f, result in zip(dense, refined, strict=True):
        finals[f] = result
        nfev[f] += result.nfev
    fits = []
    for (problem, _), final, evaluations, fold_starts in zip(problems, finals, nfev, scored, strict=True):
        omega_n, zeta, real_poles = problem.modes(final.x)
        order = np.argsort(omega_n)
        fits.append(
            PoleFit(
                modes=tuple(Mode(float(omega_n[k]), float(zeta[k])) for k in order),
                real_poles=tuple(float(p) for p in np.sort(real_poles)),
                cost=problem.cost(final.x),
                nfev=evaluations,
                starts=len(fold_starts),
                converged=final.converged,
            )
        )
    return fits


def _pole_problems(
    channels: Sequence[ChannelData],
    pairs: int,
    reals: int,
    parts: Sequence[ChannelPart],
    carriers: Sequence[int],
    max_delay_s: float,
    allow_out_of_band: bool,
) -> tuple[GroupProblem, GroupProblem]:
    """The pole problem of the channels that carry the poles, and the one on
    :func:`coarse_frequencies` that scores and screens (the same where the data are sparse);
    :class:`ModelSpecError` where their frequencies do not determine its parameters."""
    unknowns = 2 * pairs + reals + sum(parts[k].n_linear(pairs, reals) + int(parts[k].delay) for k in carriers)
    known = sum(parameter_budget(channels[k].frequencies[0].size, spare=1) for k in carriers)
    if unknowns > known:
        raise ModelSpecError(
            f"too few points for {pairs} mode(s) and {reals} real pole(s): the channels that carry them have "
            f"{unknowns} parameters, but their frequencies determine at most {known}"
        )
    data_omega = data_frequencies(channels)
    carrying = [channels[k] for k in carriers]
    carrier_parts = [parts[k] for k in carriers]
    problem = GroupProblem(carrying, pairs, reals, carrier_parts, max_delay_s, allow_out_of_band, data_omega)
    # dense data pick their basin on a subset of their frequencies (the box stays the data's)
    picked = coarse_frequencies(data_omega)
    if picked.size == data_omega.size:
        return problem, problem
    subset = [c.select(np.isin(c.omega, picked)) for c in carrying]
    return problem, GroupProblem(subset, pairs, reals, carrier_parts, max_delay_s, allow_out_of_band, data_omega)


def _in_lockstep(
    problems: Sequence[GroupProblem], starts: Sequence[NDArray], max_nfev: int | None = None
) -> list[SearchResult]:
    """The bounded Levenberg–Marquardt search (:mod:`ident.fit.search`) of ``problems[k]`` from
    ``starts[k]``, for each k, in lockstep: a short screening search with ``max_nfev``, else converged."""
    lower, upper = [p.lower for p in problems], [p.upper for p in problems]
    return searches_in_lockstep(ProblemStack(problems), starts, lower, upper, max_nfev) if problems else []


def check_determined(channels: Sequence[ChannelData], structure: GroupStructure) -> None:
    """Raise :class:`ModelSpecError` if a channel has more parameters of its own than its
    frequencies determine beside the poles (:func:`ident.fit.validation.parameter_budget`, one spare)."""
    for c, part in [*zip(channels, structure.parts, strict=True), *zip(channels, structure.pole_parts, strict=True)]:
        distinct = c.frequencies[0].size
        needed = part.n_linear(structure.pairs, structure.reals) + int(part.delay)
        budget = parameter_budget(distinct, spare=1)
        if needed > budget:
            raise ModelSpecError(
                f"too few points for the group structure: a channel part with {part.describe()} has {needed} "
                f"parameters of its own, but {distinct} frequencies determine at most {budget} beside the poles"
            )


def fit_group(
    channels: Sequence[ChannelData],
    structure: GroupStructure,
    max_delay_s: float | None = None,
    allow_out_of_band: bool = False,
    effort: int = 1,
) -> GroupFit:
    """Fit one group model with shared poles (see the module docstring).

    Stage 1 (:func:`fit_poles`) finds the poles with each channel in its ``pole_parts``; stage 2
    (:func:`fit_to_poles`) fits each channel's ``parts`` to them, channel by channel: its
    residues and polynomial by least squares, and its delay.

    Parameters
    ----------
    channels
        The group's channels, in the order of ``structure.parts``.
    structure
        Modes, real poles and each channel's parts.
    max_delay_s
        Upper end of every delay (default :func:`default_max_delay`).
    allow_out_of_band
        Lift the credible-pole limits (poles may then lie up to 100× outside the data band).
    effort
        The search effort K of :func:`fit_poles`.
    """
    if len(channels) != len(structure.parts):
        raise ModelSpecError(f"{len(channels)} channels but {len(structure.parts)} channel parts")
    check_determined(channels, structure)
    if max_delay_s is None:
        max_delay_s = default_max_delay(data_frequencies(channels))
    poles = fit_poles(
        channels, structure.pairs, structure.reals, structure.pole_parts, max_delay_s, allow_out_of_band, effort
    )
    scale = group_scale(channels)
    models = tuple(
        fit_to_poles(c, part, poles.modes, poles.real_poles, scale, max_delay_s)
        for c, part in zip(channels, structure.parts, strict=True)
    )
    errors = tuple(weighted_rel_error(c, m) for c, m in zip(channels, models, strict=True))
    return GroupFit(structure, models, poles, errors)


def weighted_rel_error(channel: ChannelData, model: TransferFunction) -> float:
    """‖w(G − Ĝ)‖/‖wG‖ over a channel's rows."""
    scale = np.linalg.norm(channel.weights * channel.response) or 1.0
    omega, row, _ = channel.frequencies
    # Ĝ once per frequency where a frequency has many rows (a dense sweep: 6 for 4·10⁶)
    predicted = model.freqresp(omega)[row] if channel.repeats_frequencies else model.freqresp(channel.omega)
    return float(np.linalg.norm(channel.weights * (predicted - channel.response)) / scale)
