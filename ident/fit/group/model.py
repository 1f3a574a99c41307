"""The shared-mode model: its structure, its data, its fitted poles, and the basis of a channel.

Channel *c* of a group is modelled in partial fractions over the group's sections,

.. math:: G_c(s) = e^{-\\tau_c s}\\,\\tilde s^{\\,n_c}\\Big[\\sum_k \\frac{u_{ck}\\,s + v_{ck}}
          {s^2 + 2\\zeta_k\\omega_k s + \\omega_k^2}
          + \\sum_j \\frac{w_{cj}}{s + p_j} + \\sum_{i=0}^{m_c} e_{ci}\\,s^i\\Big],

where the modes :math:`(\\omega_k, \\zeta_k)` and the real poles :math:`p_j` are common to the
channels that carry them (a channel may carry none: a quasi-static load is the polynomial
alone, e.g. Fsz = m x s² + …), and each channel has its own residues, polynomial part of
order :math:`m_c` (−1 for none) and delay :math:`\\tau_c \\ge 0` where it needs one. A load that
has no static part carries :math:`n_c` zeros at s = 0 (:math:`\\tilde s = s/\\omega_0`): the
slosh force, with the weight excluded from the loads, vanishes at DC like s²
(:data:`ident.models.mechanical.RIGID_POWERS`), and a free constant there would be an artefact
of where the data stop. See
:mod:`ident.fit.group` for how it is fitted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from ident.errors import ModelSpecError
from ident.fit.credible import Mode
from ident.models.transfer_function import TransferFunction

#: Rows are merged only where a frequency has this many on average: the merge leaves the search's
#: steps as they were, but not their round-off, and a fold at the edge of convergence can then end
#: on the other side of the bound on one CPU's BLAS kernel and not on another's (a 16-parameter
#: lox-roll candidate did). Sparse data (Appendix B: 3 amplitudes) keep the rows' problem as it
#: was validated; a dense sweep, where the merge pays, is merged.
MERGE_ROWS_PER_FREQUENCY = 8


@dataclass(frozen=True)
class ChannelPart:
    """A channel's share of a group model.

    ``dynamic``: the channel carries the group's poles (else it is the polynomial alone);
    ``poly_order``: order of the polynomial part, −1 for none (a dynamic channel only);
    ``delay``: a delay τ ≥ 0 is fitted;
    ``dc_zeros``: the whole part is multiplied by s̃ⁿ, n zeros at DC (a load with no static part).
    """

    dynamic: bool
    poly_order: int
    delay: bool = False
    dc_zeros: int = 0

    def __post_init__(self) -> None:
        if self.poly_order < (-1 if self.dynamic else 0):
            raise ModelSpecError(
                f"a {'dynamic' if self.dynamic else 'quasi-static'} channel needs a polynomial "
                f"order >= {-1 if self.dynamic else 0}, got {self.poly_order}"
            )
        if self.dc_zeros < 0:
            raise ModelSpecError(f"the zeros at DC must be >= 0, got {self.dc_zeros}")

    def n_linear(self, pairs: int, reals: int) -> int:
        return (2 * pairs + reals if self.dynamic else 0) + self.poly_order + 1

    def describe(self) -> str:
        kind = "modes + " if self.dynamic else ""
        poly = "no polynomial" if self.poly_order < 0 else f"polynomial order {self.poly_order}"
        zeros = f", times s^{self.dc_zeros}" if self.dc_zeros else ""
        return kind + poly + zeros + (" + τ" if self.delay else "")

    def grounded(self, dc_zeros: int) -> ChannelPart | None:
        """This part with ``dc_zeros`` zeros at DC and the same total polynomial order (the
        polynomial in brackets n lower), or None where that leaves too small a polynomial."""
        order = self.poly_order - dc_zeros
        if order < (-1 if self.dynamic else 0):
            return None
        return ChannelPart(self.dynamic, order, self.delay, dc_zeros)


@dataclass(frozen=True)
class GroupStructure:
    """The shape of a group model, in two stages.

    ``pole_parts``: the part each channel takes in estimating the shared poles (stage 1: the
    channels whose part there is dynamic are fitted jointly); ``parts``: each channel's part in
    the final model, fitted to those poles (stage 2). Both in channel order.
    """

    pairs: int
    reals: int
    parts: tuple[ChannelPart, ...]
    pole_parts: tuple[ChannelPart, ...]

    def __post_init__(self) -> None:
        if len(self.parts) != len(self.pole_parts):
            raise ModelSpecError(f"{len(self.parts)} channel parts but {len(self.pole_parts)} pole-estimation parts")
        if self.pairs < 0 or self.reals < 0:
            raise ModelSpecError("the numbers of modes and of real poles must be >= 0")
        if self.pairs + self.reals and not any(p.dynamic for p in self.pole_parts):
            raise ModelSpecError("a group with poles needs at least one channel that carries them")

    @property
    def n_poles(self) -> int:
        return 2 * self.pairs + self.reals

    def n_parameters(self) -> int:
        """Real parameters of the final model: 2 per mode, 1 per real pole, and each channel's
        linear ones and delay."""
        return self.n_poles + sum(p.n_linear(self.pairs, self.reals) + int(p.delay) for p in self.parts)


@dataclass(frozen=True)
class ChannelData:
    """One channel's rows: frequencies (rad/s), complex responses and weights, shape (N,); and
    σ of the phase grid they were printed on (rad, :func:`ident.data.resolution.phase_sigma_rad`),
    which the covariance carries as a measurement error (:mod:`ident.fit.band`).

    A row may stand for several rows of one frequency (:func:`ident.fit.group.problem.
    per_frequency`): ``scatter_sq`` then holds what the merge took out of the least-squares
    cost, :math:`\\sum_i w_i^2 |y_i - \\bar y|^2`, and ``row_mean`` the plain mean of the rows'
    responses, which a held-out frequency is scored against. None: the rows are the CFD's own.
    """

    omega: NDArray[np.float64]
    response: NDArray[np.complex128]
    weights: NDArray[np.float64]
    phase_sigma_rad: float | None = None
    scatter_sq: NDArray[np.float64] | None = None
    row_mean: NDArray[np.complex128] | None = None

    def select(self, keep: NDArray[np.bool_]) -> ChannelData:
        """The rows where ``keep``, with what they stand for."""
        return ChannelData(
            self.omega[keep],
            self.response[keep],
            self.weights[keep],
            self.phase_sigma_rad,
            None if self.scatter_sq is None else self.scatter_sq[keep],
            None if self.row_mean is None else self.row_mean[keep],
        )

    def mean_at(self, omega: float) -> complex:
        """The plain mean of the responses of the rows at ``omega``: what a fold predicts."""
        at = self.omega == omega
        return complex(np.mean((self.response if self.row_mean is None else self.row_mean)[at]))

    def means_at(self, omegas: NDArray) -> list[complex]:
        """``[mean_at(w) for w in omegas]``: where every frequency has one row, its mean is that
        row's value, taken for all of them at once (a dense choice's 254 means per channel and candidate)."""
        distinct, inverse, counts = self.frequencies
        if counts.size != self.omega.size or not np.all(np.isin(omegas, distinct)):
            return [self.mean_at(w) for w in omegas]
        row = np.empty(inverse.size, dtype=int)
        row[inverse] = np.arange(inverse.size)  # each frequency's one row
        values = self.response if self.row_mean is None else self.row_mean
        return values[row[np.searchsorted(distinct, omegas)]].tolist()

    @cached_property
    def frequencies(self) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.intp]]:
        """The distinct frequencies (ascending), each row's index into them, and each one's rows
        (:func:`numpy.unique`): found once (a dense sweep sorts 4·10⁶ rows for them)."""
        return np.unique(self.omega, return_inverse=True, return_counts=True)

    @property
    def repeats_frequencies(self) -> bool:
        """Whether a frequency has :data:`MERGE_ROWS_PER_FREQUENCY` rows or more on average (a
        dense amplitude sweep): the work is then done once per frequency, not per row."""
        return self.omega.size >= MERGE_ROWS_PER_FREQUENCY * self.frequencies[0].size

    @cached_property
    def merged(self) -> ChannelData:
        """The rows of each frequency merged into one (:func:`ident.fit.group.problem.per_frequency`,
        where the merge is explained), or the channel itself where its rows do not repeat their
        frequencies (:attr:`repeats_frequencies`)."""
        if not self.repeats_frequencies:
            return self
        omega, inverse, counts = self.frequencies
        squared = self.weights**2
        total = np.bincount(inverse, squared)
        mean = (
            np.bincount(inverse, squared * self.response.real) + 1j * np.bincount(inverse, squared * self.response.imag)
        ) / np.where(total > 0, total, 1.0)
        scatter_sq = np.bincount(inverse, squared * np.abs(self.response - mean[inverse]) ** 2)
        if self.scatter_sq is not None:
            scatter_sq = scatter_sq + np.bincount(inverse, self.scatter_sq)
        plain = self.response if self.row_mean is None else self.row_mean
        row_mean = (np.bincount(inverse, plain.real) + 1j * np.bincount(inverse, plain.imag)) / counts
        return ChannelData(omega, mean, np.sqrt(total), self.phase_sigma_rad, scatter_sq, row_mean)

    def norm(self) -> float:
        """‖w y‖ over the rows that the rows stand for."""
        norm = float(np.linalg.norm(self.weights * self.response))
        return norm if self.scatter_sq is None else float(np.sqrt(norm**2 + np.sum(self.scatter_sq)))


@dataclass(frozen=True)
class PoleFit:
    """The shared poles found in stage 1, what the search spent, and whether it converged
    (:mod:`ident.fit.search`; False: it stopped where no step improves, short of its tolerance)."""

    modes: tuple[Mode, ...]
    real_poles: tuple[float, ...]
    cost: float
    nfev: int
    starts: int
    converged: bool = True


@dataclass(frozen=True)
class GroupFit:
    """A fitted group: one model per channel (in channel order), the shared poles, and each
    channel's relative error ‖w(G − Ĝ)‖/‖wG‖ over its rows."""

    structure: GroupStructure
    models: tuple[TransferFunction, ...]
    poles: PoleFit
    rel_errors: tuple[float, ...]

    @property
    def modes(self) -> tuple[Mode, ...]:
        return self.poles.modes

    @property
    def real_poles(self) -> tuple[float, ...]:
        return self.poles.real_poles


def data_frequencies(channels: Sequence[ChannelData]) -> NDArray[np.float64]:
    """The distinct frequencies (rad/s) of a group's rows, ascending: where its data can place poles."""
    return np.unique(np.concatenate([c.frequencies[0] for c in channels]))


def channel_basis(
    s: NDArray, part: ChannelPart, omega_n: NDArray, zeta: NDArray, reals: NDArray, omega_scale: float
) -> NDArray:
    """Columns (N, linear parameters) of which a channel's response is a real combination:
    s̃/q_k and 1/q_k per mode (q_k = s̃² + 2ζ_k ω̃_k s̃ + ω̃_k²), 1/(s̃ + p̃_j) per real pole
    (a dynamic channel only), then s̃^m … s̃^0, all times s̃ⁿ for a part with n zeros at DC;
    s̃ = s/ω₀ and ω̃ = ω/ω₀."""
    return channel_bases(s, part, omega_n.reshape(1, -1), zeta.reshape(1, -1), reals.reshape(1, -1), omega_scale)[0]


def channel_bases(
    s: NDArray, part: ChannelPart, omega_n: NDArray, zeta: NDArray, reals: NDArray, omega_scale: float | NDArray
) -> NDArray:
    """:func:`channel_basis` for K sets of poles at once, shape (K, N, linear parameters):
    ``omega_n``, ``zeta`` of shape (K, modes), ``reals`` (K, real poles); s̃ of shape (N,), or
    (K, N) with ``omega_scale`` of shape (K, 1) where each set has frequencies of its own."""
    count, pairs = omega_n.shape
    n_columns = part.n_linear(pairs, reals.shape[1])
    basis = np.empty((count, s.shape[-1], n_columns), dtype=complex)
    k = 0
    if part.dynamic:
        # every mode at once, (K, N, modes): a call per mode cost more in numpy's dispatch than
        # in arithmetic on a few rows; each element is the same expression, in the same order
        wn, ze = (omega_n / omega_scale)[:, None, :], zeta[:, None, :]
        column = np.atleast_2d(s)[:, :, None]
        inverse = 1.0 / (column * column + 2 * ze * wn * column + wn * wn)
        basis[:, :, 0 : 2 * pairs : 2] = column * inverse
        basis[:, :, 1 : 2 * pairs : 2] = inverse
        k = 2 * pairs
        if reals.shape[1]:
            basis[:, :, k : k + reals.shape[1]] = 1.0 / (column + (reals / omega_scale)[:, None, :])
            k += reals.shape[1]
    for i in range(part.poly_order, -1, -1):
        basis[:, :, k] = s**i
        k += 1
    return basis * np.atleast_2d(s**part.dc_zeros)[:, :, None] if part.dc_zeros else basis
