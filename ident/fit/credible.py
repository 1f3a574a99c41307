"""Where the data can place a pole, and what a fit says of one they cannot: the credible poles.

A pole is credible when the data can place it. Both engines hold to the same rules:

- a mode with :math:`\\zeta < 0.5` has its :math:`\\omega_n` within
  :math:`[\\omega_{min}/1.5,\\ 1.25\\,\\omega_{max}]` of the data (:data:`MODE_BAND`);
- a mode with :math:`\\zeta < 0.3` has a data frequency within :math:`\\max(2\\zeta, 0.1)\\,\\omega_n`
  of its :math:`\\omega_n`: its damping is at least :func:`minimum_damping`;
- any pole, a mode or real, lies within a decade of the data band (:data:`OUT_OF_BAND`): beyond,
  its phase in the band is a tenth of a radian or less, and it trades with the gain and the delay.

The shared-mode search keeps its poles credible by construction (its bounds,
:func:`search_bands`, and its damping floor); a pole held on one of those bounds is named
(:func:`poles_on_bounds`), as is a mode held on its damping floor
(:func:`modes_on_damping_floor`): their place is the rule's, not the data's. A single
channel's search may go anywhere stable; its fits are checked against the rules afterwards
(:func:`forbidden_poles`, :func:`pole_warnings`), and an automatic structure refuses a
candidate that breaks them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.models.formatting import format_root, natural_frequencies
from ident.models.transfer_function import TransferFunction

__all__ = [
    "Mode",
    "forbidden_pole_warnings",
    "forbidden_poles",
    "minimum_damping",
    "modes_on_damping_floor",
    "pole_warnings",
    "poles_on_bounds",
    "search_bands",
]

#: Least damping ratio of any mode the search may take.
ZETA_FLOOR = 0.005
#: Largest damping ratio above the floor (ζ ≤ 2: an overdamped pair is two real poles).
ZETA_EXCESS_MAX = 2.0
#: The band of a mode's natural frequency, relative to the lowest and highest data frequency.
MODE_BAND = (1 / 1.5, 1.25)
#: Real poles lie within this factor of the data band.
REAL_POLE_BAND = 10.0
#: Without the credibility limits (``allow_out_of_band``) poles may go this far outside the band,
#: and a mode's damping as low as OUT_OF_BAND_ZETA_FLOOR.
OUT_OF_BAND_FACTOR = 100.0
OUT_OF_BAND_ZETA_FLOOR = 1e-3
#: A mode is "lightly damped" below this ζ, and then needs a data frequency near its ωn.
RESONANCE_ZETA = 0.3
#: Where the floors of the two nearest data frequencies are within this of each other, the
#: damping floor blends them (:func:`minimum_damping`).
FLOOR_BLEND = 0.01
#: Above this many data frequencies, :func:`minimum_damping` looks only at a mode's neighbours.
DENSE_DATA = 16
#: Modes with ζ below this and ωn outside the band are not credible.
OUT_OF_BAND_ZETA = 0.5
#: A pole within this fraction of a bound of the search sits on it (the search holds a
#: parameter exactly on its bound; this also names one that stops just inside).
BOUND_TOLERANCE = 1e-3
#: A mode's ζ within this of its floor ζ_min sits on it (the search holds Δζ = 0 exactly).
FLOOR_TOLERANCE = 1e-3
#: A pole whose natural frequency is this many times above the highest data frequency (or below
#: the lowest) is reported as not located by the data: a decade out, its phase is ≤ 0.1 rad.
OUT_OF_BAND = 10.0


@dataclass(frozen=True)
class Mode:
    """A shared slosh mode: natural frequency (rad/s) and damping ratio."""

    omega_n: float
    zeta: float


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
    data = np.asarray(data_omega, dtype=float)
    omega = np.atleast_1d(np.asarray(omega_n, dtype=float))
    # the floor grows with the distance, so the two least floors are those of the two nearest frequencies
    if data.size > DENSE_DATA:
        # which lie among the two on either side: dense data cost no more than sparse
        data = data if np.all(data[1:] >= data[:-1]) else np.sort(data)  # the searches pass them sorted
        modes = omega.tolist()  # a mode or two: plain floats are faster
        sides = np.searchsorted(data, modes).tolist()
        distances = [
            [abs(w - wn) / wn for w in data[max(side - 2, 0) : side + 2].tolist()]
            for wn, side in zip(modes, sides, strict=True)
        ]
    else:
        # every mode's distance to every frequency at once (the same IEEE operations as one at a
        # time: a search's stacked points ask for tens of modes), then the two least of each
        distances = np.sort(np.abs(data[None, :] - omega[:, None]) / omega[:, None], axis=1)[:, :2].tolist()
    floors = []
    for near in distances:
        if len(near) == 2:  # sparse data's two nearest: their floors in order, without a sort
            a, b = _floor_at_distance(near[0]), _floor_at_distance(near[1])
            nearest = (a, b) if a <= b else (b, a)
        else:
            nearest = sorted([_floor_at_distance(d) for d in near])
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


def forbidden_pole_warnings(poles: ArrayLike, data_omega: ArrayLike) -> list[str]:
    """One warning per pole of :func:`forbidden_poles`, saying which rule it breaks."""
    return [
        f"pole {format_root(p)} lies where the data cannot place it (ζ < 0.5 outside [ω_min/1.5, 1.25 ω_max], "
        "or ζ < 0.3 with no data frequency within max(2ζ, 10 %) of ωn)"
        for p in forbidden_poles(poles, data_omega)
    ]


def search_bands(data_omega: ArrayLike, allow_out_of_band: bool) -> tuple[tuple[float, float], tuple[float, float]]:
    """The ranges (rad/s) in which the search keeps the modes' ωn and the real poles."""
    w = np.asarray(data_omega, dtype=float)
    lo, hi = float(w.min()), float(w.max())
    if allow_out_of_band:
        return (lo / OUT_OF_BAND_FACTOR, hi * OUT_OF_BAND_FACTOR), (lo / OUT_OF_BAND_FACTOR, hi * OUT_OF_BAND_FACTOR)
    return (lo * MODE_BAND[0], hi * MODE_BAND[1]), (lo / REAL_POLE_BAND, hi * REAL_POLE_BAND)


def poles_on_bounds(
    modes: Sequence[Mode], real_poles: Sequence[float], data_omega: ArrayLike, allow_out_of_band: bool = False
) -> list[str]:
    """One note per pole that sits on a bound of the shared-mode search (:func:`search_bands`, a
    damping excess of :data:`ZETA_EXCESS_MAX`): the data do not place it there, and a pole held
    by a bound is a roll-off the data barely see, not a finding. ``real_poles`` are |p| (rad/s).

    Examples
    --------
    >>> omega = [1.05, 1.26, 1.57, 2.09, 2.51, 3.14]
    >>> len(poles_on_bounds([Mode(1.94, 0.3), Mode(3.925, 2.1)], [31.4], omega))  # 1.25·3.14 and 10·3.14
    2
    """
    mode_band, real_band = search_bands(data_omega, allow_out_of_band)

    def on(value: float, bounds: Sequence[float]) -> bool:
        return any(abs(value - bound) <= BOUND_TOLERANCE * abs(bound) for bound in bounds)

    notes = []
    for mode in modes:
        floor = OUT_OF_BAND_ZETA_FLOOR if allow_out_of_band else float(minimum_damping(mode.omega_n, data_omega)[0])
        held = [f"ωn = {mode.omega_n:.4g} rad/s"] if on(mode.omega_n, mode_band) else []
        held += [f"ζ = {mode.zeta:.3g}"] if on(mode.zeta - floor, [ZETA_EXCESS_MAX]) else []
        if held:
            notes.append(
                f"the mode at ωn {mode.omega_n:.4g} rad/s, ζ {mode.zeta:.3g} sits on a bound of the search "
                f"({', '.join(held)}): the data do not place it there"
            )
    for p in real_poles:
        if on(p, real_band):
            notes.append(
                f"the real pole at −{p:.4g} rad/s sits on a bound of the search: the data do not place it there"
            )
    return notes


def modes_on_damping_floor(modes: Sequence[Mode], data_omega: ArrayLike) -> list[Mode]:
    """The modes whose damping sits on the credibility floor :math:`\\zeta_{min}` (to within
    :data:`FLOOR_TOLERANCE`): the fit wanted them lighter than the nearest data frequency can
    confirm, so their damping is the rule's, not the data's."""
    return [
        mode for mode in modes if mode.zeta - float(minimum_damping(mode.omega_n, data_omega)[0]) <= FLOOR_TOLERANCE
    ]


def pole_warnings(omega: NDArray, model: TransferFunction) -> list[str]:
    """Say which poles lie more than :data:`OUT_OF_BAND` times outside the data's frequencies.

    Above the band such a pole only adds a small phase lag (≈ ω/|p|), which trades with the delay
    and the gain; below it, the data see only its asymptote. Either way the data cannot place it.
    """
    low, high = float(omega.min()), float(omega.max())
    messages = []
    for pole, natural, _ in natural_frequencies(model.poles):
        if low / OUT_OF_BAND <= natural <= OUT_OF_BAND * high:
            continue
        above = natural > high
        where = f"{natural / high:.3g}× above the highest" if above else f"{low / natural:.3g}× below the lowest"
        messages.append(
            f"the pole {format_root(pole)} (ωn {natural:.4g} rad/s) lies {where} data frequency "
            f"({low:.3g}–{high:.3g} rad/s): the data cannot place it, and a structure with fewer poles may fit as well"
        )
    return messages
