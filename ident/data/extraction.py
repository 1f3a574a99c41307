"""Amplitude and phase at ω from a CFD history, with the figures that say whether to trust them.

Model and convention
--------------------
With the tank rocked as :math:`\\theta(t) = A\\sin\\omega(t - t_0)` (time origin :math:`t_0`), the
load over a window of whole periods is fitted by weighted least squares,

.. math:: F(t) \\approx c_0 + \\sum_{k=1}^{K} a_k \\sin k\\omega(t - t_0) + b_k \\cos k\\omega(t - t_0),

with each sample weighted by the time it stands for (trapezoid weights), so that an adaptive,
non-uniform time step counts as the integral it samples. The fundamental is
:math:`A_F\\sin(\\omega(t - t_0) + \\varphi)` with :math:`A_F = \\sqrt{a_1^2 + b_1^2}` and
:math:`\\varphi = \\operatorname{atan2}(b_1, a_1)`: the paper's convention (Equation 5), phase
lead positive. :math:`c_0`, the stationary part, is reported and removed. When the motion is
read from a column instead, its own fundamental gives A and a phase that is subtracted.

Window
------
The window ends at the last sample and holds a whole number of periods. Unless the user sets
the transient, it is detected: single-period fits are made backwards from the end, and the
window keeps the trailing periods whose amplitude is within 2 % and phase within 2° of the last
one (at least 3 periods when the record has them).

Quality figures (each warns past its threshold, :class:`Thresholds`)
-------------------------------------------------------------------
* periods used;
* drift: the change of amplitude (%) and phase (°) between the two halves of the window;
* THD: :math:`\\sqrt{\\sum_{k=2}^{5} A_k^2}/A_1` from a 5-harmonic fit over the last 20 periods
  of the window (fewer harmonics where the sampling cannot resolve 5); with ``harmonics > 1``
  the higher harmonics are fitted over those periods too;
* residual RMS of the fit, relative to :math:`A_F`;
* samples per period at the coarsest time step in the window;
* a level step: the RMS of whole periods, compared over every split of the record (the
  median of up to 3 periods on each side); a step past 4× is a quantity or unit that switches
  within the run (a monitor re-pointed, a restart segment of another quantity), which a slosh
  load's start-up (≈ linear growth) and beats (a dip, not a step) do not make.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import DataError

STEADY_AMPLITUDE = 0.02
STEADY_PHASE_DEG = 2.0
THD_HARMONICS = 5
SHAPE_PERIODS = 20


@dataclass(frozen=True)
class Thresholds:
    """Limits past which a quality figure produces a warning."""

    min_periods: int = 3
    max_amplitude_drift_pct: float = 1.0
    max_phase_drift_deg: float = 1.0
    max_thd_pct: float = 10.0
    max_residual_rms_pct: float = 5.0
    min_samples_per_period: float = 20.0
    max_level_step: float = 4.0


@dataclass(frozen=True)
class HarmonicEstimate:
    """The fundamental of a history at ω, its stationary part, and the quality figures."""

    amplitude: float
    phase_deg: float
    mean: float
    window_s: tuple[float, float]
    periods: int
    amplitude_drift_pct: float
    phase_drift_deg: float
    thd_pct: float
    residual_rms_pct: float
    samples_per_period: float
    harmonics: tuple[tuple[int, float, float], ...] = ()
    warnings: tuple[str, ...] = field(default=())
    #: The largest step of the level over the record (see the module docstring), and where.
    level_step: float = 1.0
    level_step_at_s: float | None = None


def _weights(time: NDArray) -> NDArray:
    steps = np.diff(time)
    weights = np.zeros(time.size)
    weights[:-1] += steps / 2
    weights[1:] += steps / 2
    return weights


def _fit(time: NDArray, value: NDArray, omega: float, origin: float, harmonics: int) -> tuple[NDArray, float]:
    r"""Least-squares ``[c0, a1, b1, a2, b2, …]`` over the samples, and the weighted residual RMS.

    Over whole periods the basis is nearly orthogonal, so the weighted normal equations are
    well conditioned and much cheaper than an SVD on long records. The harmonics come from
    powers of :math:`e^{j\omega(t - t_0)}` rather than from new sines.
    """
    unit = np.exp(1j * omega * (time - origin))
    design = np.empty((time.size, 2 * harmonics + 1))
    design[:, 0] = 1.0
    power = np.ones(time.size, dtype=complex)
    for k in range(1, harmonics + 1):
        power = power * unit
        design[:, 2 * k - 1] = power.imag
        design[:, 2 * k] = power.real
    weights = _weights(time)
    weighted = design * weights[:, None]
    coefficients = np.linalg.solve(weighted.T @ design, weighted.T @ value)
    residual = value - design @ coefficients
    rms = float(np.sqrt(np.dot(weights, residual**2) / (time[-1] - time[0])))
    return coefficients, rms


def _polar(a: float, b: float) -> tuple[float, float]:
    return float(np.hypot(a, b)), float(np.degrees(np.arctan2(b, a)))


def wrap_degrees(degrees: float) -> float:
    """An angle in (−180°, 180°]."""
    wrapped = (degrees + 180.0) % 360.0 - 180.0
    return 180.0 if wrapped == -180.0 else wrapped


#: Fewer samples per period than this cannot determine a mean, a sine and a cosine in every
#: period (the fits' normal equations are singular); 20 and more is what the quality check asks.
MIN_SAMPLES_PER_PERIOD = 4


class _WindowFits:
    """Single-harmonic fits over windows between fixed edges, from per-segment weighted sums.

    The symmetric 3×3 normal equations of a window need 6 sums, the right-hand side 3 and the
    residual one more. They are summed once per segment between consecutive edges, one term at a
    time, and a window's sums are sums of its segments: memory per edge, not per sample (a
    cumulative sum of the 10 terms took 10 × 8 bytes per sample, 0.8 GB at 10⁷ samples).
    """

    def __init__(self, time: NDArray, value: NDArray, omega: float, origin: float, edges: NDArray) -> None:
        self.time = time
        self.tolerance = 1e-12 * max(abs(time[-1]), 1.0)
        bounds = [0, time.size, *self._first(edges), *self._last(edges)]
        self.points = np.unique(np.asarray(bounds, dtype=np.int64))
        weights = _weights(time)
        unit = np.exp(1j * omega * (time - origin))
        sine, cosine = unit.imag.copy(), unit.real.copy()
        del unit
        terms = (
            lambda: weights, lambda: weights * sine, lambda: weights * cosine, lambda: weights * sine * sine,
            lambda: weights * sine * cosine, lambda: weights * cosine * cosine, lambda: weights * value,
            lambda: weights * sine * value, lambda: weights * cosine * value, lambda: weights * value * value,
        )  # fmt: skip
        self.sums = np.zeros((len(terms), self.points.size))
        for row, term in zip(self.sums, terms, strict=True):  # one sample-length term at a time
            np.cumsum(np.add.reduceat(term(), self.points[:-1]), out=row[1:])

    def _first(self, starts: ArrayLike) -> NDArray:
        return np.searchsorted(self.time, np.asarray(starts) - self.tolerance, side="left")

    def _last(self, ends: ArrayLike) -> NDArray:
        return np.searchsorted(self.time, np.asarray(ends), side="right")

    def rms(self, starts: NDArray, ends: NDArray) -> NDArray:
        """The RMS of the signal over each window [start, end] (edges given to the constructor)."""
        first, last = np.searchsorted(self.points, self._first(starts)), np.searchsorted(self.points, self._last(ends))
        w, yy = self.sums[[0, 9]][:, last] - self.sums[[0, 9]][:, first]
        return np.sqrt(np.maximum(yy, 0.0) / w)

    def fit(self, starts: NDArray, ends: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Mean, amplitude, phase (deg) and residual RMS of each window [start, end]; starts and
        ends must be among the edges given to the constructor."""
        first, last = self._first(starts), self._last(ends)
        # the trapezoid weights of a sub-window's end samples include half a step outside it:
        # negligible for the many samples a period holds
        w, s, c, ss, sc, cc, y, ys, yc, yy = (
            self.sums[:, np.searchsorted(self.points, last)] - self.sums[:, np.searchsorted(self.points, first)]
        )
        normal = np.stack([np.stack([w, s, c], -1), np.stack([s, ss, sc], -1), np.stack([c, sc, cc], -1)], -2)
        rhs = np.stack([y, ys, yc], -1)
        solution = np.linalg.solve(normal, rhs[..., None])[..., 0]
        squared = yy - np.einsum("ij,ij->i", solution, rhs)
        duration = self.time[last - 1] - self.time[first]
        rms = np.sqrt(np.maximum(squared, 0.0) / duration)
        amplitude = np.hypot(solution[:, 1], solution[:, 2])
        return solution[:, 0], amplitude, np.degrees(np.arctan2(solution[:, 2], solution[:, 1])), rms


def _window(time: NDArray, value: NDArray, start: float, end: float) -> tuple[NDArray, NDArray]:
    first = int(np.searchsorted(time, start - 1e-12 * max(abs(start), 1.0), side="left"))
    last = int(np.searchsorted(time, end, side="right"))
    return time[first:last], value[first:last]


def _level_step(fits: _WindowFits, edges: NDArray, available: int) -> tuple[float, float | None]:
    """The largest ratio of the median period RMS on the two sides of a split, and its time.

    Splits with at least 2 periods on each side; the medians are of up to 3 periods, so that
    one period's dip (a beat node) cannot make a step.
    """
    if available < 4:
        return 1.0, None
    level = fits.rms(edges[available:0:-1], edges[available - 1 :: -1])  # oldest period first
    best, at = 1.0, None
    for split in range(2, available - 1):
        before, after = np.median(level[max(split - 3, 0) : split]), np.median(level[split : split + 3])
        low, high = sorted((before, after))
        ratio = high / low if low > 0 else (np.inf if high > 0 else 1.0)
        if ratio > best:
            best, at = float(ratio), float(edges[available - split])
    return best, at


def _steady_periods(fits: _WindowFits, edges: NDArray, available: int) -> int:
    """Whole periods, counted back from the end, whose fits agree with the last one."""
    _, amplitude, phase, _ = fits.fit(edges[1 : available + 1], edges[:available])
    steady = (np.abs(amplitude / amplitude[0] - 1) <= STEADY_AMPLITUDE) & (
        np.abs((phase - phase[0] + 180.0) % 360.0 - 180.0) <= STEADY_PHASE_DEG
    )
    broken = np.flatnonzero(~steady)
    run = int(broken[0]) if broken.size else available
    return max(run, min(3, available))


def extract_harmonic(
    time: ArrayLike,
    value: ArrayLike,
    omega: float,
    time_origin: float = 0.0,
    transient_s: float | None = None,
    harmonics: int = 1,
    thresholds: Thresholds | None = None,
) -> HarmonicEstimate:
    """Fundamental amplitude and phase of ``value(time)`` at ``omega`` (see the module docstring).

    Parameters
    ----------
    time, value
        Samples, shape (N,), time strictly increasing in s (any, non-uniform, step).
    omega
        Excitation frequency, rad/s.
    time_origin
        :math:`t_0` of the motion :math:`\\theta = A\\sin\\omega(t - t_0)`.
    transient_s
        Length of the start-up transient to discard (s from the first sample); None detects it.
    harmonics
        Harmonics fitted with the fundamental (≥ 1); the higher ones are reported.

    Raises
    ------
    DataError
        for fewer than one whole period after the transient, or a bad ω.
    """
    thresholds = thresholds or Thresholds()
    t = np.asarray(time, dtype=float)
    v = np.asarray(value, dtype=float)
    if not (np.isfinite(omega) and omega > 0):
        raise DataError(f"omega must be a finite number > 0 rad/s, got {omega}")
    if harmonics < 1:
        raise DataError(f"harmonics must be >= 1, got {harmonics}")
    period = 2 * np.pi / omega
    start = t[0] + (transient_s or 0.0)
    available = int(np.floor((t[-1] - start) / period + 1e-9))
    if available < 1:
        raise DataError(
            f"too few periods: {(t[-1] - start) / period:.2f} periods of {period:.4g} s after the transient; "
            "need at least one whole period"
        )
    coarsest = float(np.max(np.diff(t))) if t.size > 1 else np.inf
    if coarsest > period / MIN_SAMPLES_PER_PERIOD:
        raise DataError(
            f"the history is sampled every {coarsest:.4g} s at its coarsest, but a period at ω = {omega:g} rad/s "
            f"is {period:.4g} s: at least {MIN_SAMPLES_PER_PERIOD} samples per period are needed to fit it"
        )
    edges = t[-1] - period * np.arange(available + 1)  # whole periods back from the end; all windows end on them
    fits = _WindowFits(t, v, omega, time_origin, edges)
    periods = available if transient_s is not None else _steady_periods(fits, edges, available)
    window = (edges[periods], edges[0])
    halves = max(periods // 2, 1)
    means, amplitudes1, phases1, rms1 = fits.fit(edges[[periods, periods, halves]], edges[[0, periods - halves, 0]])
    tw, _ = _window(t, v, *window)
    samples_per_period = float(period / np.max(np.diff(tw))) if tw.size > 1 else 0.0
    # the waveform's shape (THD, higher harmonics) is settled by its last few periods
    ts, vs = _window(t, v, window[1] - min(periods, SHAPE_PERIODS) * period, window[1])
    mean, amplitude, phase, rms = float(means[0]), float(amplitudes1[0]), float(phases1[0]), float(rms1[0])
    coefficients = np.zeros(3)
    if harmonics > 1:  # the fundamental stays the whole window's; over whole periods they are orthogonal
        coefficients, rms = _fit(ts, vs, omega, time_origin, harmonics)
    amplitude_drift = 100.0 * abs(amplitudes1[2] / amplitudes1[1] - 1) if amplitudes1[1] else 0.0
    phase_drift = abs(wrap_degrees(phases1[2] - phases1[1]))
    below_nyquist = max(1, min(THD_HARMONICS, int(np.floor(samples_per_period / 2)) - 1))
    thd_fit, _ = _fit(ts, vs, omega, time_origin, below_nyquist)
    levels = [np.hypot(thd_fit[2 * k - 1], thd_fit[2 * k]) for k in range(1, below_nyquist + 1)]
    thd = 100.0 * float(np.sqrt(np.sum(np.square(levels[1:])))) / levels[0] if levels[0] else np.inf
    level_step, level_step_at = _level_step(fits, edges, available)
    estimate = HarmonicEstimate(
        amplitude=amplitude,
        phase_deg=wrap_degrees(phase),
        mean=mean,
        window_s=(float(window[0]), float(window[1])),
        periods=periods,
        amplitude_drift_pct=float(amplitude_drift),
        phase_drift_deg=float(phase_drift),
        thd_pct=float(thd),
        residual_rms_pct=100.0 * rms / amplitude if amplitude else np.inf,
        samples_per_period=samples_per_period,
        harmonics=tuple((k, *_polar(coefficients[2 * k - 1], coefficients[2 * k])) for k in range(2, harmonics + 1)),
        level_step=level_step,
        level_step_at_s=level_step_at,
    )
    return replace(estimate, warnings=tuple(quality_warnings(estimate, thresholds)))


def quality_warnings(estimate: HarmonicEstimate, thresholds: Thresholds) -> list[str]:
    """One message per quality figure past its threshold, naming the problem."""
    messages = []
    if estimate.periods < thresholds.min_periods:
        messages.append(f"only {estimate.periods} period(s) used (< {thresholds.min_periods}): run longer")
    if estimate.amplitude_drift_pct > thresholds.max_amplitude_drift_pct:
        messages.append(
            f"not yet periodic: the amplitude changes by {estimate.amplitude_drift_pct:.2f} % between the halves of "
            f"the window (> {thresholds.max_amplitude_drift_pct} %)"
        )
    if estimate.phase_drift_deg > thresholds.max_phase_drift_deg:
        messages.append(
            f"not yet periodic: the phase changes by {estimate.phase_drift_deg:.2f}° between the halves of the "
            f"window (> {thresholds.max_phase_drift_deg}°)"
        )
    if estimate.thd_pct > thresholds.max_thd_pct:
        messages.append(f"strong higher harmonics: THD {estimate.thd_pct:.1f} % (> {thresholds.max_thd_pct} %)")
    if estimate.residual_rms_pct > thresholds.max_residual_rms_pct:
        messages.append(
            f"large residual: RMS {estimate.residual_rms_pct:.1f} % of the amplitude "
            f"(> {thresholds.max_residual_rms_pct} %)"
        )
    if estimate.samples_per_period < thresholds.min_samples_per_period:
        messages.append(
            f"time step too coarse: {estimate.samples_per_period:.1f} samples per period at the largest step "
            f"(< {thresholds.min_samples_per_period:g})"
        )
    if estimate.level_step > thresholds.max_level_step:
        messages.append(
            f"the signal's level steps {estimate.level_step:.3g}× at t = {estimate.level_step_at_s:.6g} s "
            f"(> {thresholds.max_level_step:g}×): a quantity or unit that switches within the run?"
        )
    return messages
