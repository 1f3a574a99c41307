r"""The resolution of harmonic data: the grids their phases and amplitudes were printed on.

CFD post-processing often reports phases on a grid: Appendix B's lie on multiples of 11.25°
(1/32 of a period; 192 of its 198 rows) or of 5.625°. A phase on a grid of step Δ is only
known to within ±Δ/2, a uniform error of standard deviation :math:`\Delta/\sqrt{12}`. That is
part of what the data say, and of what they cannot: a sign that flips within ±Δ/2 is not
resolved by them (:func:`imaginary_part_interval`).

Output amplitudes are printed on a grid too: Appendix B's are whole newtons (N·m), 84 % of them
multiples of 5 (:func:`amplitude_step`). Their rounding is not shared the way the phases' is:
the amplitudes of one frequency print different values (the load grows with the input), so
each row has its own error, which the scatter between amplitudes contains.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["PHASE_STEPS_DEG", "amplitude_step", "imaginary_part_interval", "phase_sigma_rad", "phase_step_deg"]

#: Grid steps tried, coarsest first: a period divided by 8, 16, … 256.
PHASE_STEPS_DEG = tuple(360.0 / 2**k for k in range(3, 9))
#: A step is the data's when at least this share of the phases lie on it.
SHARE = 0.9
#: A phase printed to two decimals lies within this of its grid point (39.375° prints as 39.38).
PRINTED = 0.0051
#: An amplitude grid finer than this share of the amplitudes' median is no grid: the file then
#: carries the amplitudes to 7 significant figures or more, as a CFD post-processor writes them.
FINEST_AMPLITUDE_STEP = 1e-6


def phase_step_deg(phases_deg: ArrayLike) -> float | None:
    """The coarsest step of :data:`PHASE_STEPS_DEG` that at least :data:`SHARE` of the phases
    lie on (to their printed precision), or None: the phases are not quantised.

    Examples
    --------
    >>> phase_step_deg([0.0, 11.25, -56.25, 135.0, 39.38, 180.0, -90.0, 22.5, 33.75, 45.0])
    11.25
    >>> phase_step_deg([0.1, 13.7, -51.2, 101.9]) is None
    True
    """
    phases = np.asarray(phases_deg, dtype=float)
    if phases.size == 0:
        return None

    def on_grid(step: float) -> bool:
        off = np.abs(phases / step - np.round(phases / step)) * step
        return bool(np.mean(off <= PRINTED) >= SHARE)

    # a point of a coarser grid is one of the finest's too: phases that miss the finest grid
    # miss every grid, and are known in one pass (4·10⁶ unrounded phases: 0.1 s, not 0.7 s)
    if not on_grid(PHASE_STEPS_DEG[-1]):
        return None
    return next(step for step in PHASE_STEPS_DEG if on_grid(step))


def amplitude_step(amplitudes: ArrayLike) -> float | None:
    """The coarsest step of the form 1, 2 or 5 × 10ᵏ that at least :data:`SHARE` of the nonzero
    amplitudes are multiples of (to 10⁻⁶ of a step), or None: none coarser than
    :data:`FINEST_AMPLITUDE_STEP` of their median.

    Examples
    --------
    >>> amplitude_step([230.0, 320.0, 625.0, 15.0, 3075.0, 1850.0])
    5.0
    >>> amplitude_step([0.12, 3.45, 10.07])
    0.01
    >>> amplitude_step([1234.5678901, 17.36528193]) is None
    True
    """
    values = np.abs(np.asarray(amplitudes, dtype=float))
    values = values[np.isfinite(values) & (values > 0)]
    if values.size == 0:
        return None
    finest = FINEST_AMPLITUDE_STEP * float(np.median(values))
    for power in range(int(np.ceil(np.log10(values.max()))), int(np.floor(np.log10(finest))) - 1, -1):
        for mantissa in (5, 2, 1):
            step = mantissa * 10.0**power
            if step < finest:
                return None
            multiples = values / step
            if np.mean(np.abs(multiples - np.round(multiples)) <= 1e-6) >= SHARE:
                return float(f"{step:.0e}")  # 0.01, not 0.010000000000000002
    return None


def phase_sigma_rad(step_deg: float | None) -> float | None:
    r"""The standard deviation of a phase rounded to a grid of step Δ (deg): uniform over
    ±Δ/2, :math:`\sigma = \Delta/\sqrt{12}`, in rad; None without a grid.

    >>> round(float(np.degrees(phase_sigma_rad(11.25))), 4)
    3.2476
    """
    return None if step_deg is None else float(np.radians(step_deg) / np.sqrt(12.0))


def _sine_range(amplitude: float, phase: float, half_width: float) -> tuple[float, float]:
    """min and max of amplitude·sin(phase + δ) over |δ| ≤ half_width (rad)."""
    points = [phase - half_width, phase + half_width]
    first = np.ceil((phase - half_width - np.pi / 2) / np.pi)
    for k in np.arange(first, np.floor((phase + half_width - np.pi / 2) / np.pi) + 1):
        points.append(np.pi / 2 + k * np.pi)  # the extrema of sin inside the interval
    values = amplitude * np.sin(np.array(points))
    return float(values.min()), float(values.max())


def imaginary_part_interval(terms: Sequence[tuple[float, complex]], half_width_rad: float) -> tuple[float, float]:
    r"""The range of :math:`\mathrm{Im}\sum_i k_i G_i` when each :math:`G_i` has a phase error
    :math:`|\delta_i| \le` ``half_width_rad``, independently, and exact gain: the worst case,
    the sum of each term's range. ``terms`` are (k_i, G_i), k real."""
    low = high = 0.0
    for weight, response in terms:
        a, b = _sine_range(weight * abs(response), float(np.angle(response)), half_width_rad)
        low, high = low + a, high + b
    return low, high
