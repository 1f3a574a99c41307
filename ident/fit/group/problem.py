"""One shared-mode pole fit as a least-squares problem: the search vector, the projected residual and
its Jacobian (variable projection, Golub & Pereyra 1973, doi:10.1137/0710036)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from ident.fit.credible import OUT_OF_BAND_ZETA_FLOOR, ZETA_EXCESS_MAX, minimum_damping, search_bands
from ident.fit.delay import delay_grid
from ident.fit.group.model import ChannelData, ChannelPart, channel_bases
from ident.fit.least_squares import ScaledSolver

#: Starting grid of the global search: natural frequencies per mode, damping excesses.
START_FREQUENCIES = 7
START_DAMPINGS = (0.03, 0.15, 0.5)
#: The most numbers of one channel's stacked bases that the scoring of starts holds at once.
SCORING_CHUNK = 2_000_000
#: A channel's bases of this many numbers or more are weighted part by part (:func:`_weighted_stack`):
#: past about 3·10⁴ the complex temporary costs more than the arithmetic (measured: 1.6 ms against
#: 0.28 ms for a 10⁴-frequency basis of 6 columns, 5.7 against 1.7 ms for a dense fold's 189 scored
#: starts); below, the one complex product is the faster (21 against 69 µs for 6 points of a fold).
LARGE_STACK = 1 << 15
#: The most rows (over the channels, times the points) that a stack of points evaluates at once
#: (:class:`ProblemStack`): a dense choice's folds stack every point, a sweep of 10⁵ frequencies
#: evaluates one at a time, in the memory of one point.
STACK_ROWS = 1 << 16


#: One channel's solve at a z: its weighted stacked basis factored, its weighted data (complex;
#: None where it has no delay, which alone needs it), the linear parameters x and the residual Ax − b.
Solved = tuple[ScaledSolver, NDArray | None, NDArray, NDArray]
#: What :meth:`ProblemStack.jacobians` needs of a point that :meth:`ProblemStack.residuals` evaluated:
#: its modes (ωn, ζ, real poles) and its channels' solves.
Evaluated = tuple[tuple[NDArray, NDArray, NDArray], list[Solved]]


class _Rows(NamedTuple):
    """One channel's rows: s̃ = jω/ω₀, the row weights (over the channel's norm), the weights of
    the pole columns (times s̃ⁿ for n zeros at DC), ω (rad/s) and the response; each of shape (N,)
    in a problem, (K, N) in a stack of K problems' (:class:`ProblemStack`)."""

    s: NDArray
    weights: NDArray
    pole_weights: NDArray
    omega: NDArray
    response: NDArray


class _Picked(NamedTuple):
    """What the points of a stack's batch take from their problems (:meth:`ProblemStack._picked_for`):
    each channel's rows (K, N), ω₀ (K, 1), and each problem with the indices of its points."""

    rows: list[_Rows]
    scale: NDArray
    groups: list[tuple[GroupProblem, NDArray]]


#: Channels of at least this many rows share one factorisation where their weighted bases are
#: proportional (:meth:`GroupProblem._proportional`). Sparse data keep one per channel, as they
#: were validated: the same span, but not the same round-off, and a fold of the shipped lox-roll
#: selection that ends at the convergence bound (ω = 3.7 rad/s left out) then converges under one
#: CPU's BLAS kernel and not under another's, as it did when rows were merged (below).
SHARED_FACTOR_ROWS = 64


def per_frequency(channel: ChannelData) -> ChannelData:
    r"""The rows of each frequency merged into one, with what the merge takes out.

    For any model g(ω) that does not depend on the input amplitude (every model of the group
    engine), :math:`\sum_i w_i^2 |g - y_i|^2 = W^2 |g - \bar y|^2 + S^2` over the rows i of one
    frequency, with :math:`W^2 = \sum_i w_i^2`, :math:`\bar y = \sum_i w_i^2 y_i / W^2` and
    :math:`S^2 = \sum_i w_i^2 |y_i - \bar y|^2`, the scatter between amplitudes, which no pole
    can change: the same minimiser and gradient, at a cost per frequency, not per row (a dense
    amplitude sweep of 4·10⁶ rows is six frequencies). S² is kept as ``scatter_sq`` (summed with
    what earlier merges kept), and the rows' plain mean as ``row_mean``. A delay moved onto the
    data turns each row's scatter by e^{jωτ}: its norm stays, but the Gauss–Newton matrix of the
    rows has :math:`\sum \omega^2 S^2` more in the delay's diagonal. A search that keeps S as one
    constant residual and that turn as one Jacobian row of its own (zero residual) sees the rows'
    cost, gradient, optimality cosine and Gauss–Newton matrix, so it takes the steps it took on
    the rows (:class:`GroupProblem`, :func:`ident.fit.group.solve.fit_to_poles`). Channels with
    fewer than :data:`ident.fit.group.model.MERGE_ROWS_PER_FREQUENCY` rows per frequency are returned as
    they are.
    """
    return channel.merged  # found once per channel: a dense sweep sorts 4·10⁶ rows


def scatter_norms(channel: ChannelData) -> tuple[float, float]:
    """S, the norm of what merging took out of a channel's rows (:func:`per_frequency`), and
    the norm of its turn by a delay, ‖ω S‖; 0 for rows that are the CFD's own."""
    if channel.scatter_sq is None:
        return 0.0, 0.0
    return float(np.sqrt(np.sum(channel.scatter_sq))), float(np.sqrt(np.sum(channel.omega**2 * channel.scatter_sq)))


class GroupProblem:
    """The scaled data, structure and parametrisation of one group fit.

    The search vector is z = [log ω̃_k, Δζ_k for each mode; log p̃_j for each real pole; τ_c for
    each delayed channel], with ω̃ = ω/ω₀ and ω₀ the geometric mean of the data band.
    """

    def __init__(
        self,
        channels: Sequence[ChannelData],
        pairs: int,
        reals: int,
        parts: Sequence[ChannelPart],
        max_delay_s: float,
        allow_out_of_band: bool,
        data_omega: NDArray,
    ) -> None:
        self.pairs, self.reals, self.parts = pairs, reals, tuple(parts)
        # each channel's weighted rows, normalised to unit norm: the cost is Σ rel_err²
        norms = [c.norm() or 1.0 for c in channels]
        channels = [per_frequency(c) for c in channels]
        # what the merge took out, kept so that the search sees the rows' problem (per_frequency)
        scatter = [scatter_norms(c) for c in channels]
        self.scatter = float(np.hypot.reduce([s / n for (s, _), n in zip(scatter, norms, strict=True)] + [0.0]))
        self.scatter_turns = [turn / n for (_, turn), n in zip(scatter, norms, strict=True)]
        self.channels = channels
        self.data_omega = data_omega
        self.omega_scale = float(np.sqrt(data_omega.min() * data_omega.max()))
        self.allow_out_of_band = allow_out_of_band
        self.max_delay_s = max_delay_s
        self.s = [1j * c.omega / self.omega_scale for c in channels]
        self.row_weights = [c.weights / n for c, n in zip(channels, norms, strict=True)]
        self.delayed = [k for k, part in enumerate(self.parts) if part.delay]
        mode_band, real_band = search_bands(data_omega, allow_out_of_band)
        self.mode_band = mode_band
        self.real_band = real_band
        log = np.log
        s0 = self.omega_scale
        lower = [log(mode_band[0] / s0), 0.0] * pairs + [log(real_band[0] / s0)] * reals
        upper = [log(mode_band[1] / s0), ZETA_EXCESS_MAX] * pairs + [log(real_band[1] / s0)] * reals
        self.lower = np.array(lower + [0.0] * len(self.delayed))
        self.upper = np.array(upper + [max_delay_s] * len(self.delayed))
        # the Jacobian's last rows: the scatter does not depend on z; each delay turns its channel's scatter
        self.turn_rows = np.zeros((1 + len(self.delayed), self.lower.size))
        for k, c in enumerate(self.delayed):
            self.turn_rows[1 + k, self.n_pole_params + k] = self.scatter_turns[c]
        # channels at the same frequencies with the same part share one basis at every z
        self.basis_of = [
            next(k for k in range(c + 1) if self.parts[k] == self.parts[c] and np.array_equal(self.s[k], self.s[c]))
            for c in range(len(channels))
        ]
        # of those, channels whose row weights are proportional (w_c = α w_k: the same weighting,
        # other norms) have proportional weighted bases, with the same span and one factorisation
        self.solver_of = [self._proportional(c) for c in range(len(channels))]
        leads = [k for k, _ in self.solver_of]
        self.shared_leads = {k for k in leads if leads.count(k) > 1}
        # the zeros at DC scale every pole column alike
        self.pole_weights = [
            w * s**part.dc_zeros for w, s, part in zip(self.row_weights, self.s, self.parts, strict=True)
        ]
        # each entry of the pole derivatives' combinations (_combination): its row, its parameter
        # and the coefficient it takes; per mode, log ω̃ takes (u, v) of its stretched columns and
        # Δζ those of its turned ones; per real pole, its one column
        entries = [(m, 2 * m, 2 * m) for m in range(pairs)]
        entries += [(pairs + m, 2 * m, 2 * m + 1) for m in range(pairs)]
        entries += [(2 * pairs + m, 2 * m + 1, 2 * m) for m in range(pairs)]
        entries += [(3 * pairs + m, 2 * m + 1, 2 * m + 1) for m in range(pairs)]
        entries += [(4 * pairs + j, 2 * pairs + j, 2 * pairs + j) for j in range(reals)]
        self._combined = tuple(np.array([entry[i] for entry in entries], dtype=int) for i in range(3))
        # an undelayed channel's target does not move with z
        self.fixed_targets = {c: self._target(c, 0.0) for c in range(len(channels)) if c not in self.delayed}

    def _proportional(self, c: int) -> tuple[int, float]:
        """(k, α): the first channel k whose weighted basis is α times c's at every z (k = c, α = 1 if none)."""
        w = self.row_weights[c]
        if w.size < SHARED_FACTOR_ROWS:
            return c, 1.0
        for k in range(c):
            u = self.row_weights[k]
            if self.basis_of[k] == self.basis_of[c] and u.size and u[0] != 0:
                alpha = float(w[0] / u[0])
                if alpha > 0 and np.allclose(w, alpha * u, rtol=1e-12, atol=0.0):
                    return k, alpha
        return c, 1.0

    @property
    def n_pole_params(self) -> int:
        return 2 * self.pairs + self.reals

    def modes(self, z: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Natural frequencies (rad/s) and damping ratios of the modes, and the real poles' |p|, of
        z (P,), or of each row of z (K, P)."""
        pairs = self.pairs
        omega_n = self.omega_scale * np.exp(z[..., 0 : 2 * pairs : 2])
        if self.allow_out_of_band:
            zeta = OUT_OF_BAND_ZETA_FLOOR + z[..., 1 : 2 * pairs : 2]
        else:
            floor = minimum_damping(omega_n.ravel(), self.data_omega).reshape(omega_n.shape)  # each mode on its own
            zeta = floor + z[..., 1 : 2 * pairs : 2]
        reals = self.omega_scale * np.exp(z[..., 2 * pairs : self.n_pole_params])
        return omega_n, zeta, reals

    def delays(self, z: NDArray) -> list[float]:
        taus = [0.0] * len(self.channels)
        for k, index in enumerate(self.delayed):
            taus[index] = float(z[self.n_pole_params + k])
        return taus

    def _target(self, channel: int, tau: float) -> NDArray:
        y = _delayed_data(self._rows(channel), tau)
        return np.concatenate([y.real, y.imag])

    def _damping_slope(self, omega_n: NDArray) -> NDArray:
        """dζ/d(log ωn) of the damping floor, by central differences (it is piecewise linear)."""
        if self.allow_out_of_band:
            return np.zeros_like(omega_n)
        h = 1e-6
        # one call for both sides: each mode's floor is its own, and a call costs more than a mode
        sides = np.concatenate([omega_n.ravel() * (1 + h), omega_n.ravel() * (1 - h)])
        floors = minimum_damping(sides, self.data_omega)
        up, down = floors[: omega_n.size], floors[omega_n.size :]
        return ((up - down) / (2 * h)).reshape(omega_n.shape)

    @cached_property
    def _alone(self) -> ProblemStack:
        """This problem's points evaluated one at a time, with the arithmetic of a stack's
        (:class:`ProblemStack`): the searches' own, so a lone point is the same bytes as in a stack."""
        return ProblemStack([self])

    def _evaluated(self, z: NDArray) -> tuple[NDArray, Evaluated]:
        """:meth:`residual` at z, with what :meth:`jacobian` needs there."""
        return self._alone.residuals(z[None, :], [0])[0]

    def residual(self, z: NDArray) -> NDArray:
        """The projected residual: each channel's weighted Ax − b, stacked, then the scatter
        between amplitudes that the merge of a frequency's rows took out (a constant) and a zero
        for each delay's turn of it (:func:`per_frequency`)."""
        return self._evaluated(z)[0]

    def _residual_of(self, solved: list[Solved]) -> NDArray:
        """:meth:`residual` from the channels' solves at a z."""
        turns = np.zeros(len(self.delayed))
        return np.concatenate([*(r for *_, r in solved), [self.scatter], turns])

    def _rows(self, c: int) -> _Rows:
        """Channel c's rows (:class:`_Rows`)."""
        channel = self.channels[c]
        return _Rows(self.s[c], self.row_weights[c], self.pole_weights[c], channel.omega, channel.response)

    @property
    def layout(self) -> tuple:
        """What problems must share for their points to be evaluated as one stack (:class:`ProblemStack`):
        the structure, the number of rows of each channel, and which channels share a factorisation."""
        return (
            self.pairs,
            self.reals,
            self.parts,
            tuple(self.delayed),
            tuple(self.basis_of),
            tuple(s.size for s in self.s),
            tuple(lead for lead, _ in self.solver_of),
        )

    def jacobian(self, z: NDArray) -> NDArray:
        """The projected residual's Jacobian, in Kaufman's approximation.

        With :math:`A` a channel's weighted basis, :math:`x = A^+ b` and
        :math:`P^\\perp = I - AA^+`, the residual is :math:`r = Ax - b`; its derivative is taken
        as :math:`P^\\perp (\\partial A/\\partial z)\\,x` for a pole parameter and
        :math:`-P^\\perp\\,\\partial b/\\partial\\tau` for the channel's delay (Kaufman 1975,
        doi:10.1007/BF01931232). The dropped term vanishes at a zero-residual fit.
        """
        _, state = self._evaluated(z)
        return self._alone.jacobians(z[None, :], [state], [0])[0]

    def _own_derivatives(
        self,
        c: int,
        rows: _Rows,
        x: NDArray,
        y: NDArray | None,
        factors: dict[int, tuple[NDArray, NDArray, NDArray]],
        wn: NDArray,
        p: NDArray,
        size: int,
    ) -> NDArray:
        """Channel c's derivatives of its weighted model B x in the ``size`` parameters, complex,
        before the projection (:meth:`jacobian`), from its basis's :func:`_mode_factors`, at each of
        K points (rows of shape (K, N), x (K, 1, P), y (K, N), ω̃ and p̃ (K, 1, ·)): K × N × parameters."""
        part, pairs, n_pole = self.parts[c], self.pairs, self.n_pole_params
        s, w = rows.s[..., None], rows.pole_weights[..., None]
        derivatives = np.zeros((*x.shape[:-2], rows.s.shape[-1], size), dtype=complex)
        if part.dynamic:
            q, stretch, real_square = factors[self.basis_of[c]]
            term = w * (x[..., 0 : 2 * pairs : 2] * s + x[..., 1 : 2 * pairs : 2]) / q
            derivatives[..., 0 : 2 * pairs : 2] = -term * stretch / q
            derivatives[..., 1 : 2 * pairs : 2] = -term * 2 * wn * s / q
            if self.reals:
                real_x = x[..., 2 * pairs : 2 * pairs + self.reals]
                derivatives[..., 2 * pairs : n_pole] = -w * real_x * p / real_square
        if part.delay:
            derivatives[..., n_pole + self.delayed.index(c)] = -1j * rows.omega * y
        return derivatives

    @property
    def has_gradient(self) -> bool:
        """Whether :meth:`gradient` applies: every channel shares a factorisation (dense, unweighted data)."""
        return all(self.solver_of[c][0] in self.shared_leads for c in range(len(self.parts)))

    def gradients(self, points: NDArray) -> NDArray:
        """:math:`g = J^T r` at each row of ``points`` (K, P), the points of the Newton stage's
        Hessian: :meth:`gradient` at each where it applies (:attr:`has_gradient`), else
        ``jacobian(z).T @ residual(z)``, the same numbers, all at once (:meth:`ProblemStack.gradients`)."""
        return self._alone.gradients(points, [0] * len(points))

    def gradient(self, z: NDArray) -> NDArray:
        r"""The exact gradient :math:`g = J^T r` of the cost, without the projection.

        r is orthogonal to the span of every channel's basis (:math:`P^\perp r = r`), so
        :math:`J^T r = x^T(\partial A/\partial z)^T r` for a pole parameter and
        :math:`-(\partial b/\partial\tau)^T r` for a delay: the derivative columns of each shared
        factorisation (:func:`_derivative_columns`), unprojected, against each channel's residual.
        The Newton stage's Hessian takes 2P gradients; on a dense sweep this skips the projection of
        80 000-row columns and the Jacobian's assembly in each. Where not :attr:`has_gradient`,
        ``jacobian(z).T @ residual(z)``, as :meth:`gradients`.
        """
        return self.gradients(z[None, :])[0]

    def _combined_derivatives(
        self, c: int, projected: NDArray, combine: NDArray, y: NDArray | None, solver: ScaledSolver
    ) -> NDArray:
        """Channel c's projected Jacobian block from its factorisation's projected columns
        (:func:`_derivative_columns`) and the :meth:`_combination` of its coefficients scaled by α:
        one projection serves every channel of a dense, unweighted group."""
        block = projected @ combine
        if c in self.delayed:
            block[:, self.n_pole_params + self.delayed.index(c)] = solver.project_out(self._delay_derivative(c, y))
        return block

    def _delay_derivative(self, c: int, y: NDArray) -> NDArray:
        r""":math:`-\partial b/\partial\tau` of delayed channel c, whose weighted data at its delay
        are y (complex), real and imaginary parts stacked."""
        d = -1j * self.channels[c].omega * y
        return np.concatenate([d.real, d.imag])

    def _combination(self, x: NDArray, n_columns: int, size: int) -> NDArray:
        """The matrix that makes each pole derivative a combination of :func:`_derivative_columns`
        (``n_columns`` of them), for a channel with coefficients ``x`` (scaled by α); ``size``
        parameters: (n_columns, size), or, for x of shape (K, ·), one per row (K, n_columns, size).
        Mode m's log ω̃ takes −u_m, −v_m of its stretched columns, its Δζ the same of its turned
        ones, real pole j −x_j of its column."""
        rows, columns, taken = self._combined
        combine = np.zeros((*x.shape[:-1], n_columns, size))
        combine[..., rows, columns] = -x[..., taken]
        return combine

    def start_points(self, effort: int = 1) -> list[NDArray]:
        """The global search's deterministic starting grid over the modes and real poles
        (:data:`START_FREQUENCIES` × ``effort`` frequencies per mode)."""
        pairs, reals = self.pairs, self.reals
        log_lo, log_hi = self.lower[0] if pairs else 0.0, self.upper[0] if pairs else 0.0
        data_lo = np.log(self.data_omega.min() / self.omega_scale)
        data_hi = np.log(self.data_omega.max() / self.omega_scale)
        mode_grid = np.linspace(max(log_lo, data_lo - 0.2), min(log_hi, data_hi + 0.2), START_FREQUENCIES * effort)
        real_grid = np.linspace(data_lo - 1.0, data_hi + 1.0, 4 * effort)
        mode_choices = [(f, d) for f in mode_grid for d in START_DAMPINGS]
        starts: list[list[float]] = [[]]
        for _ in range(pairs):  # modes in increasing frequency: each combination once
            starts = [[*s, f, d] for s in starts for f, d in mode_choices if not s or f > s[-2]]
        for _ in range(reals):
            starts = [[*s, r] for s in starts for r in real_grid if len(s) == 2 * pairs or r > s[-1]]
        tail = [0.0] * len(self.delayed)
        return [np.array(s + tail, dtype=float) for s in starts]

    def score_starts(self, starts: Sequence[NDArray]) -> list[tuple[float, NDArray]]:
        """Each start projected onto the box, each free delay set to the best on
        :func:`delay_grid` for the start's poles, with its cost (:meth:`cost`), all starts at once.

        The global search scores tens to hundreds of starts of a handful of rows each, where a
        call per start costs more in Python than in arithmetic, so the starts are stacked: one
        batched QR per channel (per shared factorisation, :meth:`_proportional`), and
        :math:`r = b - QQ^Tb` for every start and every τ of the grid. Starts go in chunks of
        at most :data:`SCORING_CHUNK` numbers per channel basis, so that dense data take no
        more memory than one start of them.
        """
        if not starts:
            return []
        z = np.clip(np.array(starts, dtype=float), self.lower, self.upper)
        rows = max(
            2 * s.size * max(p.n_linear(self.pairs, self.reals), 1) for s, p in zip(self.s, self.parts, strict=True)
        )
        chunk = max(1, SCORING_CHUNK // rows)
        costs = np.concatenate([self._score_chunk(z[k : k + chunk]) for k in range(0, len(z), chunk)])
        return [(float(c), point) for c, point in zip(costs, z, strict=True)]

    def _score_chunk(self, z: NDArray) -> NDArray:
        """Costs of the starts ``z`` (rows, inside the box); sets their delays in place."""
        omega_n, zeta, reals = self.modes(z)
        squares = np.full(len(z), self.scatter**2)
        grid = delay_grid(self.max_delay_s, self.data_omega.max()) if self.delayed else np.zeros(1)
        orthonormal: dict[int, NDArray] = {}  # Q of each factorisation (:meth:`_proportional`)
        for c in range(len(self.parts)):
            k = self.solver_of[c][0]
            if k not in orthonormal:
                basis = channel_bases(self.s[k], self.parts[k], omega_n, zeta, reals, self.omega_scale)
                a = _weighted_stack(basis, self.row_weights[k])
                scale = np.linalg.norm(a, axis=1, keepdims=True)
                scale[scale == 0] = 1.0
                orthonormal[k] = _orthonormal(a / scale) if a.shape[2] else a
            q = orthonormal[k]
            taus = grid if c in self.delayed else np.zeros(1)
            targets = np.stack([self._target(c, tau) for tau in taus], axis=1)
            if q.shape[2] and self.s[k].size >= SHARED_FACTOR_ROWS:
                # dense rows: ‖b − QQᵀb‖² = ‖b‖² − ‖Qᵀb‖², one product where the residuals took two
                # and a start × row × delay array (sparse data keep the arithmetic they were validated with)
                sums = np.sum(targets**2, axis=0) - np.sum((np.swapaxes(q, 1, 2) @ targets) ** 2, axis=1)
            else:
                if q.shape[2]:
                    left = targets[None] - q @ (np.swapaxes(q, 1, 2) @ targets)
                else:
                    left = np.broadcast_to(targets, (len(z), *targets.shape))
                sums = np.sum(left**2, axis=1)
            best = np.argmin(sums, axis=1)
            squares += sums[np.arange(len(z)), best]
            if c in self.delayed:
                z[:, self.n_pole_params + self.delayed.index(c)] = taus[best]
        return 0.5 * squares

    def cost(self, z: NDArray) -> float:
        return 0.5 * float(np.sum(self.residual(z) ** 2))


def _orthonormal(a: NDArray) -> NDArray:
    """Q of the thin QR of each matrix of a stack (K, M, P), M ≥ P, the same numbers either way:
    :func:`numpy.linalg.qr` of the stack where the matrices are short (sparse data: 1.9 µs a
    matrix of 12 × 5, against 4.0 µs), LAPACK's ``dgeqrf`` and ``dorgqr`` on each from
    :data:`SHARED_FACTOR_ROWS` rows (a dense fold's 384 × 6: 14 µs against numpy's 46 µs)."""
    if a.shape[-2] < SHARED_FACTOR_ROWS:
        return np.linalg.qr(a)[0]
    q = np.empty(a.shape)
    for k, matrix in enumerate(a):
        factors, tau, _, _ = lapack.dgeqrf(matrix)
        q[k] = lapack.dorgqr(factors, tau)[0]
    return q


def _weighted_stack(basis: NDArray, weights: NDArray) -> NDArray:
    """A channel's ``basis`` (:func:`channel_basis`, N × columns, or K × N × columns from
    :func:`~ident.fit.group.model.channel_bases`) times its row ``weights`` (N, or K × N), the real
    parts stacked over the imaginary ones."""
    if basis.size < LARGE_STACK:
        weighted = basis * weights[..., None]
        return np.concatenate([weighted.real, weighted.imag], axis=-2)
    # each part weighted into its half of the result, without a complex temporary twice its size:
    # the complex product's own arithmetic, (a + jb)(w + j0) = (aw − b·0) + j(a·0 + bw), whose
    # zero terms keep its signs of zero
    rows, w = basis.shape[-2], weights[..., None]
    stacked = np.empty((*basis.shape[:-2], 2 * rows, basis.shape[-1]))
    real, imag = stacked[..., :rows, :], stacked[..., rows:, :]
    np.multiply(basis.real, w, out=real)
    real -= basis.imag * 0.0
    np.multiply(basis.imag, w, out=imag)
    imag += basis.real * 0.0
    return stacked


def _delayed_data(rows: _Rows, tau: float | NDArray) -> NDArray:
    """A channel's weighted data with the delay τ (s) moved onto them: |e^{-jωτ} B x − y| =
    |B x − e^{jωτ} y|, as |e^{-jωτ}| = 1; of one problem's rows, or of a stack's (τ of shape (K, 1))."""
    return rows.weights * rows.response * np.exp(1j * rows.omega * tau)


def _mode_factors(
    s: NDArray, wn: NDArray, zeta: NDArray, slope: NDArray, p: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    r"""Per mode at a channel's frequencies (s̃ a column, N × 1), :math:`q = \tilde s^2 +
    2\zeta\tilde\omega\tilde s + \tilde\omega^2` and the factor of its derivative in log ω̃ (the
    damping floor's ``slope`` included), and :math:`(\tilde s + \tilde p)^2` per real pole: rows ×
    modes, or, for ω̃, ζ, the slope and p̃ of shape (K, 1, ·) (and s̃ of (K, N, 1) or (1, N, 1)),
    K × rows × modes."""
    q = s * s + 2 * zeta * wn * s + wn * wn
    return q, 2 * s * wn * (slope + zeta) + 2 * wn * wn, (s + p) ** 2 if p.size else p


def _derivative_columns(s: NDArray, w: NDArray, wn: NDArray, zeta: NDArray, slope: NDArray, p: NDArray) -> NDArray:
    r"""The columns whose real combinations are the pole derivatives of every channel that
    shares a factorisation, stacked: per mode, the weighted basis columns
    :math:`u = w\tilde s/q` and :math:`v = w/q` times the factor of ∂/∂(log ω̃) (the damping
    floor's ``slope`` included, :func:`_mode_factors`), then the same times that of ∂/∂Δζ,
    :math:`2\tilde\omega\tilde s/q`, then :math:`w\tilde p/(\tilde s + \tilde p)^2` per real pole;
    for the channel c = α·lead with coefficients x the derivative is −α Σ x times them
    (:meth:`GroupProblem._combined_derivatives`). ``s`` and ``w`` are the lead's s̃ and pole
    weights (N,), ω̃, ζ, the slope (modes,) and p̃ (reals,): rows × columns; or each of K points,
    (K, N) and (K, ·): K × rows × columns, each element the same expression.

    Only dense data share a factorisation (:data:`SHARED_FACTOR_ROWS`), so the arithmetic is
    laid out for them: a row per column, 1/q found once. Broadcast as (rows, modes), the
    innermost loop of each product runs over one or two modes, which made these columns a
    third of a dense search's evaluation of the gradient."""
    s, w = s[..., None, :], w[..., None, :]
    wn, zeta, slope, p = wn[..., None], zeta[..., None], slope[..., None], p[..., None]
    inverse = 1.0 / (s * s + 2 * zeta * wn * s + wn * wn)
    down = w * inverse
    up = down * s
    stretch = (2 * s * wn * (slope + zeta) + 2 * wn * wn) * inverse
    turn = 2 * wn * s * inverse
    columns = np.concatenate([up * stretch, down * stretch, up * turn, down * turn, w * p / (s + p) ** 2], axis=-2)
    return np.swapaxes(np.concatenate([columns.real, columns.imag], axis=-1), -1, -2)


class ProblemStack:
    """The points of several :class:`GroupProblem` searches evaluated at once: the
    :class:`ident.fit.search.Evaluator` of :func:`ident.fit.search.searches_in_lockstep`.

    ``problems[k]`` is the problem of search k; the folds of a cross-validation are the same
    structure fitted to nearly the same data. A point's residual and Jacobian are some sixty numpy
    calls, on arrays of a few rows (sparse data) or a few hundred (a dense choice's folds), which
    cost more in dispatch than in arithmetic. The points of problems that share a
    :attr:`GroupProblem.layout` are evaluated as one :class:`_Stack`: the calls that work element
    by element (the modes, the bases, the weighting, the delayed data, the derivative columns)
    are made once for all of them; what reduces or factors (the QR, the solves, the projections)
    is done point by point, so that a point's numbers are the same to the last bit in a stack of
    any size, one alone included (:meth:`GroupProblem.residual`, :meth:`GroupProblem.jacobian`).
    """

    def __init__(self, problems: Sequence[GroupProblem]) -> None:
        distinct: dict[int, GroupProblem] = {}
        for problem in problems:
            distinct.setdefault(id(problem), problem)
        self.distinct = list(distinct.values())
        self.owner = np.array([list(distinct).index(id(problem)) for problem in problems], dtype=int)
        layouts: dict[tuple, list[int]] = {}
        for index, problem in enumerate(self.distinct):
            layouts.setdefault(problem.layout, []).append(index)
        self.stacks = [_Stack([self.distinct[i] for i in members]) for members in layouts.values()]
        # each distinct problem's stack, and its index there
        self._stack_of = np.zeros(len(self.distinct), dtype=int)
        self._within = np.zeros(len(self.distinct), dtype=int)
        for s, members in enumerate(layouts.values()):
            self._stack_of[members] = s
            self._within[members] = np.arange(len(members))
        self._split: dict[bytes, list[tuple[_Stack, NDArray, NDArray]]] = {}

    def _by_stack(self, searches: Sequence[int]) -> list[tuple[_Stack, NDArray, NDArray]]:
        """The points of ``searches`` by stack, at most :data:`STACK_ROWS` rows at once: each stack,
        the indices of its points, and each point's problem in the stack; found once per set of
        searches, which repeats from round to round."""
        owners = self.owner[np.asarray(searches, dtype=int)]
        key = owners.tobytes()
        if key not in self._split:
            stack_of = self._stack_of[owners]
            self._split[key] = []
            for s in dict.fromkeys(stack_of.tolist()):
                index = np.flatnonzero(stack_of == s)
                chunk = max(1, STACK_ROWS // self.stacks[s].rows_per_point)
                for start in range(0, index.size, chunk):
                    part = index[start : start + chunk]
                    self._split[key].append((self.stacks[s], part, self._within[owners[part]]))
        return self._split[key]

    def residuals(self, points: NDArray, searches: Sequence[int]) -> list[tuple[NDArray, Evaluated]]:
        """:meth:`GroupProblem.residual` at each row of ``points``, that of search ``searches[k]``,
        with what :meth:`jacobians` needs at the same point."""
        results: list = [None] * len(points)
        for stack, index, owners in self._by_stack(searches):
            (omega_n, zeta, reals), solved = stack.solved(points[index], owners)
            for k, (i, o) in enumerate(zip(index.tolist(), owners.tolist(), strict=True)):
                modes = (omega_n[k], zeta[k], reals[k])
                results[i] = (stack.problems[o]._residual_of(solved[k]), (modes, solved[k]))
        return results

    def jacobians(self, points: NDArray, states: Sequence[Evaluated], searches: Sequence[int]) -> list[NDArray]:
        """:meth:`GroupProblem.jacobian` at each row of ``points``, where :meth:`residuals` gave ``states``."""
        results: list = [None] * len(points)
        for stack, index, owners in self._by_stack(searches):
            own = [states[i] for i in index.tolist()]
            modes = tuple(np.array([state[0][m] for state in own]) for m in range(3))
            jacobians = stack.jacobians(points[index], owners, modes, [solved for _, solved in own])
            for i, jacobian in zip(index.tolist(), jacobians, strict=True):
                results[i] = jacobian
        return results

    def gradients(self, points: NDArray, searches: Sequence[int]) -> NDArray:
        """:meth:`GroupProblem.gradients` at each row of ``points``."""
        gradients = np.empty(points.shape)
        for stack, index, owners in self._by_stack(searches):
            gradients[index] = stack.gradients(points[index], owners)
        return gradients


class _Stack:
    """The points of problems of one :attr:`GroupProblem.layout`, evaluated at once (:class:`ProblemStack`)."""

    def __init__(self, problems: Sequence[GroupProblem]) -> None:
        self.problems = list(problems)
        self.first = first = self.problems[0]
        # each channel's rows of every problem, (problems, N), for the points to pick theirs
        self.rows = [
            _Rows(*(np.stack(arrays) for arrays in zip(*(p._rows(c) for p in self.problems), strict=True)))
            for c in range(len(first.parts))
        ]
        self.scales = np.array([p.omega_scale for p in self.problems])
        self.rows_per_point = sum(s.size for s in first.s)
        self._picked: dict[bytes, _Picked] = {}

    def _picked_for(self, owners: NDArray) -> _Picked:
        """What the points of ``owners`` take from their problems: picked once per set of owners,
        which repeats from round to round while the same searches run."""
        key = owners.tobytes()
        if key not in self._picked:
            rows = [_Rows(*(array[owners] for array in channel)) for channel in self.rows]
            groups = [(self.problems[o], np.flatnonzero(owners == o)) for o in dict.fromkeys(owners.tolist())]
            self._picked[key] = _Picked(rows, self.scales[owners][:, None], groups)
        return self._picked[key]

    @staticmethod
    def _by_problem(
        picked: _Picked, values: NDArray, of: Callable[[GroupProblem, NDArray], tuple[NDArray, ...]]
    ) -> tuple[NDArray, ...]:
        """``of(problem, rows)`` for each point's row of ``values``, by its own problem (its band, its
        damping floor), the results put back in the points' order."""
        if len(picked.groups) == 1:
            return of(picked.groups[0][0], values)
        results = None
        for problem, index in picked.groups:
            own = of(problem, values[index])
            if results is None:
                results = tuple(np.empty((len(values), *array.shape[1:])) for array in own)
            for result, array in zip(results, own, strict=True):
                result[index] = array
        return results

    def _pole_terms(self, picked: _Picked, modes: tuple[NDArray, NDArray, NDArray]) -> tuple[NDArray, ...]:
        """What the derivatives take of each point's modes: ω̃ = ωn/ω₀, ζ, the damping floor's slope
        (:meth:`GroupProblem._damping_slope`, by the point's own problem) and p̃ = p/ω₀, each (K, ·)."""
        omega_n, zeta, reals = modes
        if self.first.pairs:
            (slope,) = self._by_problem(picked, omega_n, lambda problem, omega: (problem._damping_slope(omega),))
        else:
            slope = np.zeros((len(omega_n), 0))
        return omega_n / picked.scale, zeta, slope, reals / picked.scale

    @staticmethod
    def _lead_columns(picked: _Picked, lead: int, terms: tuple[NDArray, ...]) -> NDArray:
        """:func:`_derivative_columns` of the factorisation ``lead`` at every point, (K, rows, columns)."""
        own = picked.rows[lead]
        return _derivative_columns(own.s, own.pole_weights, *terms)

    def solved(self, points: NDArray, owners: NDArray) -> tuple[tuple[NDArray, NDArray, NDArray], list[list[Solved]]]:
        """The :meth:`GroupProblem.modes` of every point (each (K, ·)), and per point its channels'
        solves: its weighted stacked basis factored (:class:`ScaledSolver`), its weighted data y (complex;
        None without a delay), x = A⁺b and r = Ax − b; ``owners`` are the points' problems."""
        first = self.first
        n_pole = first.n_pole_params
        picked = self._picked_for(owners)
        modes = omega_n, zeta, reals = self._by_problem(picked, points, GroupProblem.modes)
        bases: dict[int, NDArray] = {}
        factored: dict[int, tuple[NDArray, list[ScaledSolver]]] = {}
        solved: list[list[Solved]] = [[] for _ in range(len(points))]
        solver_of = [self.problems[o].solver_of for o in owners.tolist()]  # each point's (lead, α) per channel
        for c, rows in enumerate(picked.rows):
            lead = first.solver_of[c][0]
            if lead not in factored:
                shared = first.basis_of[lead]
                if shared not in bases:
                    own = picked.rows[shared]
                    bases[shared] = channel_bases(own.s, first.parts[shared], omega_n, zeta, reals, picked.scale)
                stacked = _weighted_stack(bases[shared], picked.rows[lead].weights)
                factored[lead] = (stacked, ScaledSolver.stacked(stacked))
            stacked, solvers = factored[lead]
            y = None
            if c in first.delayed:
                tau = points[:, n_pole + first.delayed.index(c), None]
                y = _delayed_data(rows, tau)
                targets = np.concatenate([y.real, y.imag], axis=1)
            for k, solver in enumerate(solvers):
                b = self.problems[owners[k]].fixed_targets[c] if y is None else targets[k]
                x = solver.solve(b)  # c's basis is α times its lead's: the same residual, x/α its coefficients
                solved[k].append((solver, None if y is None else y[k], x / solver_of[k][c][1], stacked[k] @ x - b))
        return modes, solved

    def jacobians(
        self,
        points: NDArray,
        owners: NDArray,
        modes: tuple[NDArray, NDArray, NDArray],
        solved: Sequence[list[Solved]],
    ) -> list[NDArray]:
        """:meth:`GroupProblem.jacobian` at each point from its :meth:`solved`, the same numbers: the
        mode factors and the derivative columns of all the points at once (:func:`_mode_factors`,
        :meth:`GroupProblem._own_derivatives`, :func:`_derivative_columns`), the projections point by point."""
        first = self.first
        size = points.shape[1]
        picked = self._picked_for(owners)
        terms = wn, zeta, slope, p = self._pole_terms(picked, modes)
        factors: dict[int, tuple[NDArray, NDArray, NDArray]] = {}
        projected: dict[int, list[NDArray]] = {}  # per shared factorisation: each point's P⊥ of its columns
        blocks: list[list[NDArray]] = []
        for c, (part, rows) in enumerate(zip(first.parts, picked.rows, strict=True)):
            lead = first.solver_of[c][0]
            # a shared factorisation projects its derivative columns once for all its channels; a
            # channel of its own keeps the arithmetic that sparse data were validated with
            # (SHARED_FACTOR_ROWS says why its round-off must not move)
            if part.dynamic and lead in first.shared_leads:
                if lead not in projected:
                    columns = self._lead_columns(picked, lead, terms)
                    projected[lead] = [point[c][0].project_out(columns[k]) for k, point in enumerate(solved)]
                combine = self._combinations(c, owners, solved, size)
                blocks.append(
                    [
                        self.problems[o]._combined_derivatives(
                            c, projected[lead][k], combine[k], point[c][1], point[c][0]
                        )
                        for k, (point, o) in enumerate(zip(solved, owners.tolist(), strict=True))
                    ]
                )
                continue
            if part.dynamic and first.basis_of[c] not in factors:
                factors[first.basis_of[c]] = _mode_factors(
                    rows.s[..., None], wn[:, None, :], zeta[:, None, :], slope[:, None, :], p[:, None, :]
                )
            x = np.array([point[c][2] for point in solved])[:, None, :]
            y = np.array([point[c][1] for point in solved]) if c in first.delayed else None
            derivatives = first._own_derivatives(c, rows, x, y, factors, wn[:, None, :], p[:, None, :], size)
            stacked = np.concatenate([derivatives.real, derivatives.imag], axis=1)
            blocks.append([point[c][0].project_out(stacked[k]) for k, point in enumerate(solved)])
        return [
            np.concatenate([*(block[k] for block in blocks), self.problems[o].turn_rows])
            for k, o in enumerate(owners.tolist())
        ]

    def _combinations(self, c: int, owners: NDArray, solved: Sequence[list[Solved]], size: int) -> NDArray:
        """:meth:`GroupProblem._combination` of channel c's coefficients times its α at each point, (K, ·, size)."""
        alphas = np.array([self.problems[o].solver_of[c][1] for o in owners.tolist()])
        x = alphas[:, None] * np.array([point[c][2] for point in solved])
        return self.first._combination(x, 4 * self.first.pairs + self.first.reals, size)

    def gradients(self, points: NDArray, owners: NDArray) -> NDArray:
        """:meth:`GroupProblem.gradients` at each point: :meth:`GroupProblem.gradient`'s arithmetic
        where the problems have it (:attr:`GroupProblem.has_gradient`), else ``jacobian(z).T @ residual(z)``."""
        modes, solved = self.solved(points, owners)
        if not self.first.has_gradient:
            jacobians = self.jacobians(points, owners, modes, solved)
            return np.array(
                [
                    j.T @ self.problems[o]._residual_of(s)
                    for j, o, s in zip(jacobians, owners.tolist(), solved, strict=True)
                ]
            )
        first = self.first
        picked = self._picked_for(owners)
        terms = self._pole_terms(picked, modes)
        columns: dict[int, NDArray] = {}
        gradients = np.zeros(points.shape)
        for c in range(len(first.parts)):
            lead = first.solver_of[c][0]
            if lead not in columns:
                columns[lead] = self._lead_columns(picked, lead, terms)
            combine = self._combinations(c, owners, solved, points.shape[1])
            for k, (point, o) in enumerate(zip(solved, owners.tolist(), strict=True)):
                problem, (_, y, _, r) = self.problems[o], point[c]
                gradients[k] += combine[k].T @ (columns[lead][k].T @ r)
                if c in first.delayed:
                    gradients[k, first.n_pole_params + first.delayed.index(c)] += problem._delay_derivative(c, y) @ r
        return gradients
