"""Shared-mode fits: the loads of one tank under one motion, fitted with common poles.

For one tank rocked in one motion, the force and moment channels are outputs of one linear
system driven by the attitude, so their transfer functions share the poles (the slosh modes).
Channel *c* of a group is modelled in partial fractions over the group's sections,

.. math:: G_c(s) = e^{-\\tau_c s}\\Big[\\sum_k \\frac{u_{ck}\\,s + v_{ck}}{s^2 + 2\\zeta_k\\omega_k s + \\omega_k^2}
          + \\sum_j \\frac{w_{cj}}{s + p_j} + \\sum_{i=0}^{m_c} e_{ci}\\,s^i\\Big],

where the modes :math:`(\\omega_k, \\zeta_k)` and the real poles :math:`p_j` are common to the
channels that carry them (a channel may carry none: a quasi-static load is the polynomial
alone, e.g. Fsz = m x s² + …), and each channel has its own residues, polynomial part of
order :math:`m_c` (−1 for none) and delay :math:`\\tau_c \\ge 0` where it needs one.

The fit has two stages, as multi-output vector fitting has. Stage 1 (:func:`fit_poles`) fits
the poles jointly to the channels that carry them, minimising
:math:`\\sum_c \\lVert w (G_c - \\hat G_c)\\rVert^2 / \\lVert w G_c\\rVert^2`: each channel
normalised by its own norm, so channels in N and N·m weigh alike and the cost is the sum of the
channels' squared relative errors. The residues and polynomial coefficients enter linearly and
are solved for at every step (variable projection, Golub & Pereyra 1973, doi:10.1137/0710036);
the search moves only the poles and the delays. Stage 2 (:func:`fit_to_poles`) fits each
channel's own part to those poles: its residues and polynomial by least squares, its delay by
a one-dimensional search.

Credible poles are built into the parametrisation (unless ``allow_out_of_band``):

- a mode's :math:`\\omega_k` lies in :math:`[\\omega_{min}/1.5,\\ 1.25\\,\\omega_{max}]` of the data;
- a mode with :math:`\\zeta < 0.3` has a data frequency within :math:`\\max(2\\zeta, 0.1)\\,\\omega_k`
  of its :math:`\\omega_k`: with *d* the relative distance to the nearest data frequency, its
  damping is :math:`\\zeta = \\zeta_{min} + \\Delta\\zeta`, :math:`\\Delta\\zeta \\ge 0`, where
  :math:`\\zeta_{min}` is :data:`ZETA_FLOOR` up to d = 0.08, rises to 0.05 at d = 0.1 and is
  d/2 from there to d = 0.5, and 0.3 from d = 0.6 (:func:`minimum_damping`: never below the rule,
  and continuously differentiable in ωn, so that the search converges on a gradient);
- a real pole lies within a decade of the data band.

So the data can place every pole a fit reports: no lightly damped mode sits past the last data
point, where a closed loop would take it for physics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import ModelSpecError
from ident.fit.search import SearchResult, least_squares_in_box
from ident.models.transfer_function import ParallelForm, TransferFunction

#: Least damping ratio of any mode the search may take.
ZETA_FLOOR = 0.005
#: Largest damping ratio above the floor (ζ ≤ 2: an overdamped pair is two real poles).
ZETA_EXCESS_MAX = 2.0
#: The band of a mode's natural frequency, relative to the lowest and highest data frequency.
MODE_BAND = (1 / 1.5, 1.25)
#: Real poles lie within this factor of the data band.
REAL_POLE_BAND = 10.0
#: Without the credibility limits (``allow_out_of_band``) poles may go this far outside the band.
OUT_OF_BAND_FACTOR = 100.0
#: A mode is "lightly damped" below this ζ, and then needs a data frequency near its ωn.
RESONANCE_ZETA = 0.3
#: Where the floors of the two nearest data frequencies are within this of each other, the
#: damping floor blends them (:func:`minimum_damping`).
FLOOR_BLEND = 0.01
#: Modes with ζ below this and ωn outside the band are not credible.
OUT_OF_BAND_ZETA = 0.5
#: A pole within this fraction of a bound of the search sits on it (the sin² map of the bounds
#: approaches them without reaching them: 1e-6 to 1e-4 on the paper's groups).
BOUND_TOLERANCE = 1e-3
#: A mode's ζ within this of its floor ζ_min sits on it (on the paper's data the modes held
#: there are within 1e-9 of it, and the next closest is 0.011 above).
FLOOR_TOLERANCE = 1e-3
#: Starting grid of the global search: natural frequencies per mode, damping excesses.
START_FREQUENCIES = 7
START_DAMPINGS = (0.03, 0.15, 0.5)
#: Starts refined by a short screening search (of SCREENING_NFEV evaluations), best first; the
#: best of them is then converged (:mod:`ident.fit.search`).
LOCAL_SEARCHES = 3
SCREENING_NFEV = 20


@dataclass(frozen=True)
class ChannelPart:
    """A channel's share of a group model.

    ``dynamic``: the channel carries the group's poles (else it is the polynomial alone);
    ``poly_order``: order of the polynomial part, −1 for none (a dynamic channel only);
    ``delay``: a delay τ ≥ 0 is fitted.
    """

    dynamic: bool
    poly_order: int
    delay: bool = False

    def __post_init__(self) -> None:
        if self.poly_order < (-1 if self.dynamic else 0):
            raise ModelSpecError(
                f"a {'dynamic' if self.dynamic else 'quasi-static'} channel needs a polynomial "
                f"order >= {-1 if self.dynamic else 0}, got {self.poly_order}"
            )

    def n_linear(self, pairs: int, reals: int) -> int:
        return (2 * pairs + reals if self.dynamic else 0) + self.poly_order + 1

    def describe(self) -> str:
        kind = "modes + " if self.dynamic else ""
        poly = "no polynomial" if self.poly_order < 0 else f"polynomial order {self.poly_order}"
        return kind + poly + (" + τ" if self.delay else "")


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
    """One channel's rows: frequencies (rad/s), complex responses and weights, shape (N,)."""

    omega: NDArray[np.float64]
    response: NDArray[np.complex128]
    weights: NDArray[np.float64]


@dataclass(frozen=True)
class Mode:
    """A shared slosh mode: natural frequency (rad/s) and damping ratio."""

    omega_n: float
    zeta: float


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
    return np.unique(np.concatenate([c.omega for c in channels]))


def minimum_damping(omega_n: ArrayLike, data_omega: ArrayLike) -> NDArray:
    """ζ_min of a mode at ``omega_n`` given the data frequencies (see the module docstring).

    The rule's floor at relative distance d from a data frequency is piecewise linear in d
    (ZETA_FLOOR up to d = 0.1, then min(d/2, 0.3)), and the nearest data frequency changes
    between two of them: both make corners in ωn, where a search stalls (its gradient does not
    vanish at a corner). So the corners are rounded, each from above, never below the rule: cubic
    Hermite pieces over d ∈ [0.08, 0.1] and [0.5, 0.6], and, with a and b the floors of the two
    nearest frequencies (a ≤ b), :math:`\\zeta_{min} = a + \\tfrac{u}{2}(1 - u/k)^2` for
    u = b − a < k = :data:`FLOOR_BLEND` (else a), which is continuously differentiable where the
    two swap.

    Examples
    --------
    >>> omega = [1.57, 2.09, 3.14, 6.28]
    >>> minimum_damping([1.57, 4.11], omega).round(4).tolist()  # on a data frequency; 23.6 % from 3.14
    [0.005, 0.118]
    """
    data = np.asarray(data_omega, dtype=float).tolist()
    floors = []
    for wn in np.atleast_1d(np.asarray(omega_n, dtype=float)).tolist():  # a mode or two: plain floats are faster
        nearest = sorted(_floor_at_distance(abs(w - wn) / wn) for w in data)
        u = nearest[1] - nearest[0] if len(nearest) > 1 else FLOOR_BLEND
        floors.append(nearest[0] + (0.5 * u * (1 - u / FLOOR_BLEND) ** 2 if u < FLOOR_BLEND else 0.0))
    return np.array(floors)


def _floor_at_distance(d: float) -> float:
    """The floor at relative distance d from one data frequency, with its corners rounded from above."""
    if d <= 0.08:
        return ZETA_FLOOR
    if d <= 0.1:
        return _hermite(d, (0.08, ZETA_FLOOR, 0.0), (0.1, 0.05, 0.5))
    if d <= 0.5:
        return d / 2
    if d <= 0.6:
        return _hermite(d, (0.5, 0.25, 0.5), (0.6, RESONANCE_ZETA, 0.0))
    return RESONANCE_ZETA


def _hermite(x: float, start: tuple[float, float, float], end: tuple[float, float, float]) -> float:
    """The cubic through (x0, y0) with slope m0 and (x1, y1) with slope m1, at x."""
    (x0, y0, m0), (x1, y1, m1) = start, end
    h = x1 - x0
    t = (x - x0) / h
    return (
        (2 * t**3 - 3 * t**2 + 1) * y0
        + (t**3 - 2 * t**2 + t) * h * m0
        + (-2 * t**3 + 3 * t**2) * y1
        + (t**3 - t**2) * h * m1
    )


def forbidden_poles(poles: ArrayLike, data_omega: ArrayLike) -> list[complex]:
    """The poles that the data cannot place: a mode with ζ < 0.5 outside
    [ω_min/1.5, 1.25 ω_max], or one with ζ < 0.3 and no data frequency within max(2ζ, 0.1)·ωn."""
    w = np.unique(np.asarray(data_omega, dtype=float))
    low, high = w.min() * MODE_BAND[0], w.max() * MODE_BAND[1]
    bad = []
    for p in np.asarray(poles, dtype=complex):
        omega_n = abs(p)
        if p.imag <= 0 or omega_n == 0:
            continue  # one of each pair; real poles have ζ = 1
        zeta = -p.real / omega_n
        outside = omega_n < low or omega_n > high
        distance = np.min(np.abs(w - omega_n)) / omega_n
        if (zeta < OUT_OF_BAND_ZETA and outside) or (zeta < RESONANCE_ZETA and distance > max(2 * zeta, 0.1)):
            bad.append(complex(p))
    return bad


def search_bands(data_omega: ArrayLike, allow_out_of_band: bool) -> tuple[tuple[float, float], tuple[float, float]]:
    """The ranges (rad/s) in which the search keeps the modes' ωn and the real poles."""
    w = np.asarray(data_omega, dtype=float)
    lo, hi = float(w.min()), float(w.max())
    if allow_out_of_band:
        return (lo / OUT_OF_BAND_FACTOR, hi * OUT_OF_BAND_FACTOR), (lo / OUT_OF_BAND_FACTOR, hi * OUT_OF_BAND_FACTOR)
    return (lo * MODE_BAND[0], hi * MODE_BAND[1]), (lo / REAL_POLE_BAND, hi * REAL_POLE_BAND)


def poles_on_bounds(poles: PoleFit, data_omega: ArrayLike, allow_out_of_band: bool = False) -> list[str]:
    """The shared poles that sit on a bound of the search: the data do not place them there, and
    a pole held by a bound is a roll-off the data barely see, not a finding."""
    mode_band, real_band = search_bands(data_omega, allow_out_of_band)

    def on(value: float, bounds: Sequence[float]) -> bool:
        return any(abs(value - bound) <= BOUND_TOLERANCE * abs(bound) for bound in bounds)

    notes = []
    for mode in poles.modes:
        floor = 1e-3 if allow_out_of_band else float(minimum_damping(mode.omega_n, data_omega)[0])
        held = [f"ωn = {mode.omega_n:.4g} rad/s"] if on(mode.omega_n, mode_band) else []
        held += [f"ζ = {mode.zeta:.3g}"] if on(mode.zeta - floor, [ZETA_EXCESS_MAX]) else []
        if held:
            notes.append(
                f"the mode at ωn {mode.omega_n:.4g} rad/s, ζ {mode.zeta:.3g} sits on a bound of the search "
                f"({', '.join(held)}): the data do not place it there"
            )
    for p in poles.real_poles:
        if on(p, real_band):
            notes.append(
                f"the real pole at −{p:.4g} rad/s sits on a bound of the search: the data do not place it there"
            )
    return notes


def modes_on_damping_floor(poles: PoleFit, data_omega: ArrayLike) -> list[Mode]:
    """The modes whose damping sits on the credibility floor :math:`\\zeta_{min}` (to within
    :data:`FLOOR_TOLERANCE`): the fit wanted them lighter than the nearest data frequency can
    confirm, so their damping is the rule's, not the data's."""
    return [
        mode
        for mode in poles.modes
        if mode.zeta - float(minimum_damping(mode.omega_n, data_omega)[0]) <= FLOOR_TOLERANCE
    ]


def forbidden_pole_warnings(poles: ArrayLike, data_omega: ArrayLike) -> list[str]:
    """One warning per pole of :func:`forbidden_poles`, saying which rule it breaks."""
    from ident.models.transfer_function import format_root

    return [
        f"pole {format_root(p)} lies where the data cannot place it (ζ < 0.5 outside [ω_min/1.5, 1.25 ω_max], "
        "or ζ < 0.3 with no data frequency within max(2ζ, 10 %) of ωn)"
        for p in forbidden_poles(poles, data_omega)
    ]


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
        self.channels = channels
        self.data_omega = data_omega
        self.omega_scale = float(np.sqrt(data_omega.min() * data_omega.max()))
        self.allow_out_of_band = allow_out_of_band
        self.max_delay_s = max_delay_s
        self.s = [1j * c.omega / self.omega_scale for c in channels]
        # each channel's weighted rows, normalised to unit norm: the cost is Σ rel_err²
        norms = [np.linalg.norm(c.weights * c.response) or 1.0 for c in channels]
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
            zeta = 1e-3 + z[1 : 2 * pairs : 2]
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
            x, r = solve_stacked(a, np.concatenate([y.real, y.imag]))
            solved.append((a, y, x, r))
        self._cache = (key, solved)
        return solved

    def residual(self, z: NDArray) -> NDArray:
        """The projected residual: each channel's weighted Ax − b, stacked."""
        return np.concatenate([r for *_, r in self._solved(z)])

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
        return np.vstack(blocks)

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

    def start_points(self) -> list[NDArray]:
        """The global search's deterministic starting grid over the modes and real poles."""
        pairs, reals = self.pairs, self.reals
        log_lo, log_hi = self.lower[0] if pairs else 0.0, self.upper[0] if pairs else 0.0
        data_lo = np.log(self.data_omega.min() / self.omega_scale)
        data_hi = np.log(self.data_omega.max() / self.omega_scale)
        mode_grid = np.linspace(max(log_lo, data_lo - 0.2), min(log_hi, data_hi + 0.2), START_FREQUENCIES)
        real_grid = np.linspace(data_lo - 1.0, data_hi + 1.0, 4)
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


def channel_basis(
    s: NDArray, part: ChannelPart, omega_n: NDArray, zeta: NDArray, reals: NDArray, omega_scale: float
) -> NDArray:
    """Columns (N, linear parameters) of which a channel's response is a real combination:
    s̃/q_k and 1/q_k per mode (q_k = s̃² + 2ζ_k ω̃_k s̃ + ω̃_k²), 1/(s̃ + p̃_j) per real pole
    (a dynamic channel only), then s̃^m … s̃^0; s̃ = s/ω₀ and ω̃ = ω/ω₀."""
    columns = []
    if part.dynamic:
        for wn, ze in zip(omega_n / omega_scale, zeta, strict=True):
            inverse = 1.0 / (s * s + 2 * ze * wn * s + wn * wn)
            columns += [s * inverse, inverse]
        columns += [1.0 / (s + p) for p in reals / omega_scale]
    columns += [s**i for i in range(part.poly_order, -1, -1)]
    return np.array(columns).T.reshape(s.size, len(columns))


def solve_stacked(a: NDArray, b: NDArray) -> tuple[NDArray, NDArray]:
    """Least-squares x of the real system a x ≈ b (columns scaled to unit norm first), and a x − b."""
    if a.shape[1] == 0:
        return np.zeros(0), -b
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0] = 1.0
    x, *_ = np.linalg.lstsq(a / scale, b, rcond=None)
    x = x / scale
    return x, a @ x - b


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
    return TransferFunction(num, den, delay_s)


def fit_to_poles(
    channel: ChannelData,
    part: ChannelPart,
    modes: Sequence[Mode],
    real_poles: Sequence[float],
    omega_scale: float,
    max_delay_s: float,
) -> TransferFunction:
    """One channel's part fitted with the poles held: its linear parameters by least squares and,
    for a delayed part, τ from the best point of :func:`delay_grid`, converged by the search of
    :mod:`ident.fit.search`."""
    omega_n = np.array([m.omega_n for m in modes])
    zeta = np.array([m.zeta for m in modes])
    reals = np.array(real_poles, dtype=float)
    basis = channel_basis(1j * channel.omega / omega_scale, part, omega_n, zeta, reals, omega_scale)
    basis = basis * channel.weights[:, None]
    a = np.vstack([basis.real, basis.imag])

    def delayed(tau: float) -> NDArray:
        return channel.weights * channel.response * np.exp(1j * channel.omega * tau)

    def residual(tau: float) -> tuple[NDArray, NDArray]:
        y = delayed(tau)
        return solve_stacked(a, np.concatenate([y.real, y.imag]))

    tau = 0.0
    if part.delay:
        grid = delay_grid(max_delay_s, channel.omega.max())
        best = int(np.argmin([float(r @ r) for r in (residual(t)[1] for t in grid)]))
        orthonormal = np.linalg.qr(a)[0] if a.shape[1] else np.zeros((a.shape[0], 0))

        def jacobian(t: NDArray) -> NDArray:
            # Kaufman: ∂r/∂τ = −P⊥ ∂b/∂τ, with b the delayed data
            d = 1j * channel.omega * delayed(float(t[0]))
            d = -np.concatenate([d.real, d.imag])[:, None]
            return d - orthonormal @ (orthonormal.T @ d)

        tau = float(
            least_squares_in_box(lambda t: residual(float(t[0]))[1], jacobian, [grid[best]], [0.0], [max_delay_s]).x[0]
        )
    return channel_model(residual(tau)[0], part, omega_n, zeta, reals, omega_scale, tau)


def delay_grid(max_delay_s: float, omega_max: float) -> NDArray:
    """τ from 0 to τ_max, an eighth of a period apart at ω_max."""
    step = (np.pi / 4) / omega_max
    return np.linspace(0.0, max_delay_s, max(2, int(np.ceil(max_delay_s / step)) + 1))


def _local_search(problem: GroupProblem, z0: NDArray, max_nfev: int | None = None) -> SearchResult:
    """The bounded Levenberg–Marquardt search (:mod:`ident.fit.search`) from ``z0``: a short
    screening search with ``max_nfev``, else converged."""
    return least_squares_in_box(problem.residual, problem.jacobian, z0, problem.lower, problem.upper, max_nfev)


def group_scale(channels: Sequence[ChannelData]) -> float:
    """ω₀, the geometric mean of a group's lowest and highest data frequency (rad/s)."""
    return float(np.sqrt(min(c.omega.min() for c in channels) * max(c.omega.max() for c in channels)))


def default_max_delay(channels: Sequence[ChannelData]) -> float:
    """Upper end of every delay: one period at the group's highest frequency, 2π/ω_max."""
    return float(2 * np.pi / max(c.omega.max() for c in channels))


def fit_poles(
    channels: Sequence[ChannelData],
    pairs: int,
    reals: int,
    parts: Sequence[ChannelPart],
    max_delay_s: float,
    allow_out_of_band: bool = False,
) -> PoleFit:
    """Stage 1: the shared poles, fitted jointly to the channels whose part is dynamic.

    The global search scores every point of a fixed grid over the poles (:meth:`GroupProblem.
    start_points`), with each delay set to its best on a grid, runs short Levenberg–Marquardt
    searches from the :data:`LOCAL_SEARCHES` best and converges the best of those. The grid
    depends only on the data band, so the fit is deterministic.
    """
    carriers = [k for k, part in enumerate(parts) if part.dynamic]
    if not pairs + reals or not carriers:
        return PoleFit((), (), 0.0, 0, 0)
    unknowns = 2 * pairs + reals + sum(parts[k].n_linear(pairs, reals) + int(parts[k].delay) for k in carriers)
    known = sum(2 * np.unique(channels[k].omega).size - 1 for k in carriers)
    if unknowns > known:
        raise ModelSpecError(
            f"too few points for {pairs} mode(s) and {reals} real pole(s): the channels that carry them have "
            f"{unknowns} parameters, but their frequencies determine at most {known}"
        )
    data_omega = data_frequencies(channels)
    problem = GroupProblem(
        [channels[k] for k in carriers],
        pairs,
        reals,
        [parts[k] for k in carriers],
        max_delay_s,
        allow_out_of_band,
        data_omega,
    )
    scored = []
    for z in problem.start_points():
        z = np.clip(problem.profile_delays(np.clip(z, problem.lower, problem.upper)), problem.lower, problem.upper)
        scored.append((problem.cost(z), z))
    scored.sort(key=lambda item: item[0])
    best_cost, best = scored[0]
    nfev = len(scored)
    # short searches from the best starts pick the basin; the best one is then converged
    for _, z0 in scored[:LOCAL_SEARCHES]:
        screened = _local_search(problem, z0, SCREENING_NFEV)
        nfev += screened.nfev
        if screened.cost < best_cost:
            best_cost, best = screened.cost, screened.x
    final = _local_search(problem, best)
    best, used = final.x, final.nfev
    omega_n, zeta, real_poles = problem.modes(best)
    order = np.argsort(omega_n)
    return PoleFit(
        modes=tuple(Mode(float(omega_n[k]), float(zeta[k])) for k in order),
        real_poles=tuple(float(p) for p in np.sort(real_poles)),
        cost=problem.cost(best),
        nfev=nfev + used,
        starts=len(scored),
        converged=final.converged,
    )


def check_determined(channels: Sequence[ChannelData], structure: GroupStructure) -> None:
    """Raise :class:`ModelSpecError` if a channel has more parameters of its own than its
    frequencies determine beside the poles (2 per frequency, less one)."""
    for c, part in [*zip(channels, structure.parts, strict=True), *zip(channels, structure.pole_parts, strict=True)]:
        distinct = np.unique(c.omega).size
        needed = part.n_linear(structure.pairs, structure.reals) + int(part.delay)
        if needed > 2 * distinct - 1:
            raise ModelSpecError(
                f"too few points for the group structure: a channel part with {part.describe()} has {needed} "
                f"parameters of its own, but {distinct} frequencies determine at most {2 * distinct - 1} beside "
                "the poles"
            )


def fit_group(
    channels: Sequence[ChannelData],
    structure: GroupStructure,
    max_delay_s: float | None = None,
    allow_out_of_band: bool = False,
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
    """
    if len(channels) != len(structure.parts):
        raise ModelSpecError(f"{len(channels)} channels but {len(structure.parts)} channel parts")
    check_determined(channels, structure)
    if max_delay_s is None:
        max_delay_s = default_max_delay(channels)
    poles = fit_poles(channels, structure.pairs, structure.reals, structure.pole_parts, max_delay_s, allow_out_of_band)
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
    return float(np.linalg.norm(channel.weights * (model.freqresp(channel.omega) - channel.response)) / scale)
