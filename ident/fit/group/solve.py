"""Fitting a shared-mode group, in two stages, as multi-output vector fitting does.

Stage 1 (:func:`fit_poles`) fits the poles jointly to the channels that carry them, minimising
:math:`\\sum_c \\lVert w (G_c - \\hat G_c)\\rVert^2 / \\lVert w G_c\\rVert^2`: each channel
normalised by its own norm, so channels in N and N·m weigh alike and the cost is the sum of the
channels' squared relative errors. The residues and polynomial coefficients enter linearly and
are solved for at every step (variable projection, :mod:`ident.fit.group.problem`); the search
moves only the poles and the delays, from a fixed grid of starts, by the search of
:mod:`ident.fit.search`. Stage 2 (:func:`fit_to_poles`) fits each channel's own part to those
poles: its residues and polynomial by least squares, its delay by the same search.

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
from ident.fit.group.problem import GroupProblem, per_frequency, scatter_norms
from ident.fit.least_squares import ScaledSolver
from ident.fit.memo import remembered
from ident.fit.search import SearchResult, first_least, found_twice, least_squares_in_box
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
    channel = per_frequency(channel)
    scatter, scatter_turn = scatter_norms(channel)
    basis = channel_basis(1j * channel.omega / omega_scale, part, *_pole_arrays(modes, real_poles), omega_scale)
    basis = basis * channel.weights[:, None]
    a = np.vstack([basis.real, basis.imag])
    solver = ScaledSolver(a)  # the poles are held: one factorisation serves every delay

    last: dict[float, NDArray] = {}  # the delayed data at the last τ: the search asks for ∂r/∂τ where it just found r

    def delayed(tau: float) -> NDArray:
        if tau not in last:
            last.clear()
            last[tau] = channel.weights * channel.response * np.exp(1j * channel.omega * tau)
        return last[tau]

    def residual(tau: float) -> tuple[NDArray, NDArray]:
        y = delayed(tau)
        b = np.concatenate([y.real, y.imag])
        x = solver.solve(b)
        return x, np.concatenate([a @ x - b, [scatter, 0.0]])

    tau = 0.0
    if part.delay:
        grid = delay_grid(max_delay_s, channel.omega.max())
        delayed_grid = np.stack([delayed(t) for t in grid], axis=1)
        targets = np.concatenate([delayed_grid.real, delayed_grid.imag])
        best = int(np.argmin(np.sum((a @ solver.solve(targets) - targets) ** 2, axis=0)))  # the scatter adds alike

        def jacobian(t: NDArray) -> NDArray:
            # Kaufman: ∂r/∂τ = −P⊥ ∂b/∂τ, with b the delayed data
            d = 1j * channel.omega * delayed(float(t[0]))
            d = -np.concatenate([d.real, d.imag])[:, None]
            # the scatter: a constant residual, turned by τ (per_frequency)
            return np.vstack([solver.project_out(d), [[0.0]], [[scatter_turn]]])

        tau = float(
            least_squares_in_box(lambda t: residual(float(t[0]))[1], jacobian, [grid[best]], [0.0], [max_delay_s]).x[0]
        )
    return residual(tau)[0], tau


def _local_search(problem: GroupProblem, z0: NDArray, max_nfev: int | None = None) -> SearchResult:
    """The bounded Levenberg–Marquardt search (:mod:`ident.fit.search`) from ``z0``: a short
    screening search with ``max_nfev``, else converged."""
    return least_squares_in_box(
        problem.residual, problem.jacobian, z0, problem.lower, problem.upper, max_nfev, gradients=problem.gradients
    )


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
    carriers = [k for k, part in enumerate(parts) if part.dynamic]
    if not pairs + reals or not carriers:
        return PoleFit((), (), 0.0, 0, 0)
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
    coarse = problem
    if picked.size < data_omega.size:
        subset = [c.select(np.isin(c.omega, picked)) for c in carrying]
        coarse = GroupProblem(subset, pairs, reals, carrier_parts, max_delay_s, allow_out_of_band, data_omega)
    scored = coarse.score_starts(coarse.start_points(effort))
    scored.sort(key=lambda item: item[0])
    nfev = len(scored)
    # short searches from the best starts pick the basins; effort 1 converges the best of them,
    # a higher effort converges them, best first, until the least cost is found twice
    screened = [_local_search(coarse, z0, SCREENING_NFEV) for _, z0 in scored[: LOCAL_SEARCHES * effort]]
    nfev += sum(r.nfev for r in screened)
    ranked = sorted(screened, key=lambda r: r.cost)  # stable: of equal costs, the better start first
    converged: list[SearchResult] = []
    for start in ranked[: 1 if effort == 1 else None]:
        converged.append(_local_search(coarse, start.x))
        nfev += converged[-1].nfev
        if found_twice([r.cost for r in converged]):
            break
    final = converged[first_least([r.cost for r in converged])]
    if coarse is not problem:  # converged on the subset first: the search on every row then starts at its end
        final = _local_search(problem, final.x)
        nfev += final.nfev
    best = final.x
    omega_n, zeta, real_poles = problem.modes(best)
    order = np.argsort(omega_n)
    return PoleFit(
        modes=tuple(Mode(float(omega_n[k]), float(zeta[k])) for k in order),
        real_poles=tuple(float(p) for p in np.sort(real_poles)),
        cost=problem.cost(best),
        nfev=nfev,
        starts=len(scored),
        converged=final.converged,
    )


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
