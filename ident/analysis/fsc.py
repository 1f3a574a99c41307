"""Low-order models for Frequency Shaping Compensation (Section 4.2 of the paper).

FSC needs the sloshing response only around the short-period band, from 3–4 frequency points,
as a transfer function of order 2 or below. :func:`fit_fsc` tries every structure with
numerator and denominator orders ≤ ``max_order`` (and, if allowed, a fitted delay) that the
points can determine (real parameters ≤ 2 × points), and keeps the one closest to the points,
the fewest parameters breaking ties within 1 %, among those whose every pole is damped at least
:data:`MIN_POLE_DAMPING`. It reports how well the model matches inside the band and how far it
departs from a reference response (the full model) outside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import FitError, ModelSpecError
from ident.fit.channel.optimize import FitResult, fit_rational
from ident.fit.channel.structure import Structure
from ident.fit.delay import FREE, NONE
from ident.fit.settings import FitOptions
from ident.fit.validation import parameter_budget
from ident.metrics import relative_error

TIE = 0.01


@dataclass(frozen=True)
class FscPlan:
    """Where and how an FSC model is fitted: its frequency points (rad/s), its highest order,
    and whether a delay is fitted."""

    points_rad_s: tuple[float, ...]
    max_order: int = 2
    allow_delay: bool = True


#: The report's FSC model of the resultant pitch moment: four points about evenly spaced in log ω
#: over 1.5–3 rad/s, around the closed-loop dominant modes of the paper (2.1–2.6 rad/s, Tables 4
#: and 6), as Section 4.2 takes "3~4 frequency points around the typical short-period flight
#: modes"; order ≤ 2, with a delay. All within the pitch data (1.05–3.14 rad/s): an FSC model
#: fitted beyond them would rest on the full models' extrapolation.
REPORT_PITCH_FSC = FscPlan((1.5, 1.89, 2.38, 3.0))
#: No FSC model may have a pole damped less than this: an undamped pole, which a fit through
#: 3–4 points can place anywhere beyond them, would ring in a compensated loop.
MIN_POLE_DAMPING = 0.01


@dataclass(frozen=True)
class FscFit:
    """The chosen low-order model and how it does in and out of the band."""

    result: FitResult
    points_rad_s: NDArray[np.float64]
    in_band_rel_err: float
    out_of_band_max_rel_dev: float | None
    candidates: list[tuple[Structure, float]]
    unseen_rel_err: float | None = None

    @property
    def interpolates(self) -> bool:
        """As many real parameters as points or more: the model (nearly) interpolates them, and its
        in-band error then checks little."""
        return self.result.structure.n_real_parameters >= self.points_rad_s.size


def parse_points(text: str, option: str = "points", least: int = 2) -> NDArray[np.float64]:
    """``"1.57,2.09,2.51"`` → sorted frequencies in rad/s (at least ``least`` of them); ``option``
    is the parameter's name in errors."""
    try:
        points = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ModelSpecError(f"{{o}} must be comma-separated frequencies in rad/s, got {text!r}", o=option) from None
    if points.size < least or np.any(~np.isfinite(points)) or np.any(points <= 0):
        raise ModelSpecError(f"{{o}} needs {least} or more frequencies > 0 rad/s, got {text!r}", o=option)
    return np.sort(points)


def parse_band(text: str) -> tuple[float, float]:
    """``"1.5:3.2"`` → (1.5, 3.2) rad/s."""
    try:
        low, high = (float(v) for v in text.split(":"))
    except ValueError:
        raise ModelSpecError(f"{{b}} must be LOW:HIGH in rad/s, got {text!r}", b="band") from None
    if not (0 < low < high and np.isfinite(high)):
        raise ModelSpecError(f"{{b}} needs 0 < LOW < HIGH, got {text!r}", b="band")
    return low, high


def fit_fsc(
    omega: ArrayLike,
    response: ArrayLike,
    max_order: int = 2,
    allow_delay: bool = True,
    reference: tuple[ArrayLike, ArrayLike] | None = None,
    unseen: tuple[ArrayLike, ArrayLike] | None = None,
) -> FscFit:
    """The best model of order ≤ ``max_order`` through the points (see the module docstring).

    ``reference`` is ``(omega, response)`` of the full model over a wider range; the departure
    outside the points' band is measured against it. ``unseen`` is ``(omega, response)`` of data
    the fit did not see; its relative error there is the score that means something when the
    model interpolates its points.
    """
    w = np.asarray(omega, dtype=float)
    g = np.asarray(response, dtype=complex)
    if not 0 <= max_order <= 4:
        raise ModelSpecError(f"{{m}} must be 0…4, got {max_order}", m="max_order")
    delays = (NONE, FREE) if allow_delay else (NONE,)
    tried: list[tuple[Structure, float, FitResult]] = []
    for n in range(max_order + 1):
        for m in range(max_order + 1):
            for delay in delays:
                structure = Structure(m, n, delay)
                if structure.n_real_parameters > parameter_budget(np.unique(w).size):
                    continue
                try:
                    result = fit_rational(w, g, structure, FitOptions(uncertainty=False, polish=False))
                except FitError:
                    continue
                poles = result.model.poles
                if poles.size and np.min(-poles.real / np.abs(poles)) < MIN_POLE_DAMPING:
                    continue  # a (nearly) undamped pole placed where no point checks it
                error = relative_error(g, result.model.freqresp(w))
                tried.append((structure, error, result))
    if not tried:
        raise ModelSpecError(
            f"no structure of order ≤ {max_order} can be fitted to {w.size} points with every pole damped "
            f"ζ ≥ {MIN_POLE_DAMPING:g}"
        )
    best = min(error for _, error, _ in tried)
    close = [t for t in tried if t[1] <= best * (1 + TIE) + 1e-12]
    structure, error, result = min(close, key=lambda t: (t[0].n_real_parameters, t[1]))
    departure = None
    if reference is not None:
        w_ref, g_ref = np.asarray(reference[0], dtype=float), np.asarray(reference[1], dtype=complex)
        outside = (w_ref < w.min()) | (w_ref > w.max())
        if outside.any():
            fitted = result.model.freqresp(w_ref[outside])
            departure = float(np.max(np.abs(fitted - g_ref[outside]) / np.abs(g_ref[outside])))
    unseen_error = None
    if unseen is not None and np.size(unseen[0]):
        w_new, g_new = np.asarray(unseen[0], dtype=float), np.asarray(unseen[1], dtype=complex)
        unseen_error = relative_error(g_new, result.model.freqresp(w_new))
    return FscFit(result, np.unique(w), error, departure, [(s, e) for s, e, _ in tried], unseen_error)
