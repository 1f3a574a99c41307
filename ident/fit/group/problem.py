"""One shared-mode pole fit as a least-squares problem: the search vector, the projected residual and
its Jacobian (variable projection, Golub & Pereyra 1973, doi:10.1137/0710036)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ident.fit.credible import OUT_OF_BAND_ZETA_FLOOR, ZETA_EXCESS_MAX, minimum_damping, search_bands
from ident.fit.delay import delay_grid
from ident.fit.group.model import ChannelData, ChannelPart, channel_basis
from ident.fit.least_squares import solve_scaled

#: Starting grid of the global search: natural frequencies per mode, damping excesses.
START_FREQUENCIES = 7
START_DAMPINGS = (0.03, 0.15, 0.5)


#: Rows are merged only where a frequency has this many on average: the merge leaves the search's
#: steps as they were, but not their round-off, and a fold at the edge of convergence can then end
#: on the other side of the bound on one CPU's BLAS kernel and not on another's (a 16-parameter
#: lox-roll candidate did). Sparse data (Appendix B: 3 amplitudes) keep the rows' problem as it
#: was validated; a dense sweep, where the merge pays, is merged.
MERGE_ROWS_PER_FREQUENCY = 8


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
    fewer than :data:`MERGE_ROWS_PER_FREQUENCY` rows per frequency are returned as they are.
    """
    omega, inverse, counts = np.unique(channel.omega, return_inverse=True, return_counts=True)
    if channel.omega.size < MERGE_ROWS_PER_FREQUENCY * omega.size:
        return channel
    squared = channel.weights**2
    total = np.bincount(inverse, squared)
    mean = (
        np.bincount(inverse, squared * channel.response.real)
        + 1j * np.bincount(inverse, squared * channel.response.imag)
    ) / np.where(total > 0, total, 1.0)
    scatter_sq = np.bincount(inverse, squared * np.abs(channel.response - mean[inverse]) ** 2)
    if channel.scatter_sq is not None:
        scatter_sq = scatter_sq + np.bincount(inverse, channel.scatter_sq)
    plain = channel.response if channel.row_mean is None else channel.row_mean
    row_mean = (np.bincount(inverse, plain.real) + 1j * np.bincount(inverse, plain.imag)) / counts
    return ChannelData(omega, mean, np.sqrt(total), channel.phase_sigma_rad, scatter_sq, row_mean)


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
        self._cache: tuple[bytes, list[tuple[NDArray, NDArray, NDArray, NDArray]]] | None = None

    @property
    def n_pole_params(self) -> int:
        return 2 * self.pairs + self.reals

    def modes(self, z: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Natural frequencies (rad/s) and damping ratios of the modes, and the real poles' |p|."""
        pairs = self.pairs
        omega_n = self.omega_scale * np.exp(z[0 : 2 * pairs : 2])
        if self.allow_out_of_band:
            zeta = OUT_OF_BAND_ZETA_FLOOR + z[1 : 2 * pairs : 2]
        else:
            zeta = minimum_damping(omega_n, self.data_omega) + z[1 : 2 * pairs : 2]
        reals = self.omega_scale * np.exp(z[2 * pairs : self.n_pole_params])
        return omega_n, zeta, reals

    def delays(self, z: NDArray) -> list[float]:
        taus = [0.0] * len(self.channels)
        for k, index in enumerate(self.delayed):
            taus[index] = float(z[self.n_pole_params + k])
        return taus

    def _weighted_stack(self, channel: int, modes: tuple[NDArray, NDArray, NDArray]) -> NDArray:
        """The channel's basis (:func:`channel_basis`) for ``modes`` = :meth:`modes`, weighted,
        its real and imaginary parts stacked."""
        basis = channel_basis(self.s[channel], self.parts[channel], *modes, self.omega_scale)
        basis = basis * self.row_weights[channel][:, None]
        return np.vstack([basis.real, basis.imag])

    def _weighted_data(self, channel: int, tau: float) -> NDArray:
        c = self.channels[channel]
        # the delay is moved onto the data: |e^{-jωτ} B x − y| = |B x − e^{jωτ} y|, as |e^{-jωτ}| = 1
        return self.row_weights[channel] * c.response * np.exp(1j * c.omega * tau)

    def _target(self, channel: int, tau: float) -> NDArray:
        y = self._weighted_data(channel, tau)
        return np.concatenate([y.real, y.imag])

    def _damping_slope(self, omega_n: NDArray) -> NDArray:
        """dζ/d(log ωn) of the damping floor, by central differences (it is piecewise linear)."""
        if self.allow_out_of_band:
            return np.zeros_like(omega_n)
        h = 1e-6
        up = minimum_damping(omega_n * (1 + h), self.data_omega)
        down = minimum_damping(omega_n * (1 - h), self.data_omega)
        return (up - down) / (2 * h)

    def _solved(self, z: NDArray) -> list[tuple[NDArray, NDArray, NDArray, NDArray]]:
        """Per channel: the weighted stacked basis A, the weighted data y (complex), x = A⁺b and
        r = Ax − b; the last z's are kept, since the search asks for the Jacobian at the same z."""
        key = z.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        modes = self.modes(z)
        taus = self.delays(z)
        solved = []
        for c in range(len(self.parts)):
            a = self._weighted_stack(c, modes)
            y = self._weighted_data(c, taus[c])
            b = np.concatenate([y.real, y.imag])
            x = solve_scaled(a, b)
            r = a @ x - b
            solved.append((a, y, x, r))
        self._cache = (key, solved)
        return solved

    def residual(self, z: NDArray) -> NDArray:
        """The projected residual: each channel's weighted Ax − b, stacked, then the scatter
        between amplitudes that the merge of a frequency's rows took out (a constant) and a zero
        for each delay's turn of it (:func:`per_frequency`)."""
        turns = np.zeros(len(self.delayed))
        return np.concatenate([*(r for *_, r in self._solved(z)), [self.scatter], turns])

    def jacobian(self, z: NDArray) -> NDArray:
        """The projected residual's Jacobian, in Kaufman's approximation.

        With :math:`A` a channel's weighted basis, :math:`x = A^+ b` and
        :math:`P^\\perp = I - AA^+`, the residual is :math:`r = Ax - b`; its derivative is taken
        as :math:`P^\\perp (\\partial A/\\partial z)\\,x` for a pole parameter and
        :math:`-P^\\perp\\,\\partial b/\\partial\\tau` for the channel's delay (Kaufman 1975,
        doi:10.1007/BF01931232). The dropped term vanishes at a zero-residual fit.
        """
        omega_n, zeta, reals = self.modes(z)
        slope = self._damping_slope(omega_n) if self.pairs else np.zeros(0)
        blocks = []
        for c, (part, (a, y, x, _)) in enumerate(zip(self.parts, self._solved(z), strict=True)):
            s, w = self.s[c], self.row_weights[c]
            w = w * s**part.dc_zeros  # the zeros at DC scale every pole column alike
            derivatives = np.zeros((s.size, z.size), dtype=complex)
            if part.dynamic:
                k = 0
                for m, (wn, ze) in enumerate(zip(omega_n / self.omega_scale, zeta, strict=True)):
                    q = s * s + 2 * ze * wn * s + wn * wn
                    term = w * (x[k] * s + x[k + 1]) / q
                    derivatives[:, 2 * m] = -term * (2 * s * wn * (slope[m] + ze) + 2 * wn * wn) / q
                    derivatives[:, 2 * m + 1] = -term * 2 * wn * s / q
                    k += 2
                for j, p in enumerate(reals / self.omega_scale):
                    derivatives[:, 2 * self.pairs + j] = -w * x[k] * p / (s + p) ** 2
                    k += 1
            if part.delay:
                derivatives[:, self.n_pole_params + self.delayed.index(c)] = -1j * self.channels[c].omega * y
            d = np.vstack([derivatives.real, derivatives.imag])
            if a.shape[1]:
                q_basis, _ = np.linalg.qr(a)
                d = d - q_basis @ (q_basis.T @ d)
            blocks.append(d)
        # the scatter does not depend on z; each delay turns its channel's scatter
        turns = np.zeros((1 + len(self.delayed), z.size))
        for k, c in enumerate(self.delayed):
            turns[1 + k, self.n_pole_params + k] = self.scatter_turns[c]
        return np.vstack([*blocks, turns])

    def profile_delays(self, z: NDArray) -> NDArray:
        """z with each free delay set to the best on a grid for z's poles (one QR per channel)."""
        z = z.copy()
        if not self.delayed:
            return z
        grid = delay_grid(self.max_delay_s, self.data_omega.max())
        modes = self.modes(z)
        for k, channel in enumerate(self.delayed):
            a = self._weighted_stack(channel, modes)
            targets = np.stack([self._target(channel, tau) for tau in grid], axis=1)
            if a.shape[1]:
                q, _ = np.linalg.qr(a)
                targets = targets - q @ (q.T @ targets)
            z[self.n_pole_params + k] = grid[int(np.argmin(np.sum(targets**2, axis=0)))]
        return z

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

    def cost(self, z: NDArray) -> float:
        return 0.5 * float(np.sum(self.residual(z) ** 2))
