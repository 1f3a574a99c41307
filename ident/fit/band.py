"""Uncertainty of a fit: the parameters' covariance, and the confidence band of the response.

Every fit, whatever its engine, reports the Gauss–Newton covariance of the weighted residual
it minimised,

.. math:: \\mathrm{cov}(x) = s^2 (J^T J)^{+}, \\qquad s^2 = \\lVert r\\rVert^2/(n - k),

with J the residual's Jacobian at the optimum, n the real residuals and k the parameters. Where
the data's phases lie on a grid (:mod:`ident.data.resolution`), the rounding is a measurement
error of its own, which the residual cannot see: the rows of one frequency (its amplitudes)
that print the same phase were rounded from nearly the same phase, so they share one error δ,
uniform on ±Δ/2. It moves a weighted response y by :math:`j y \\delta`; with M the columns of
those moves (:func:`phase_error_columns`, one per channel, frequency and printed phase, times
σ = Δ/√12) it adds :math:`J^{+} M M^T J^{+T}` to the covariance (the sandwich form of a known
error covariance :math:`M M^T`), and the share of :math:`\\lVert r\\rVert^2` that it explains on
average, :math:`\\mathrm{tr}((I - JJ^{+}) M M^T)`, is taken out of :math:`s^2`. It is
computed from the singular values of J, not from JᵀJ, which would square their spread; the
directions whose singular values fall below :data:`RCOND` of the largest, which the data do not
determine, are left out (a pseudo-inverse). The band of :math:`|\\hat G|` and :math:`\\angle\\hat G`
follows by the delta method: with :math:`\\partial\\hat G/\\partial x` from the model,
:math:`\\partial|G| = \\mathrm{Re}(\\bar G\\,\\partial G)/|G|` and
:math:`\\partial\\angle G = \\mathrm{Im}(\\partial G/G)`, each variance :math:`g^T\\mathrm{cov}(x)\\,g`
for its gradient g. The written band is the 95 % normal interval, ± 1.96 standard errors.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.models.document import ConfidenceBand

__all__ = [
    "ResponseBand",
    "band_from_derivatives",
    "band_grid",
    "confidence_band_block",
    "covariance_from_moments",
    "parameter_covariance",
    "phase_error_columns",
    "printed_points",
]

#: Singular values of J below this fraction of the largest are directions the data do not
#: determine, left out of the covariance (as ``pinv`` of JᵀJ leaves out its eigenvalues below
#: 10⁻¹⁵ of the largest).
RCOND = float(np.sqrt(1e-15))
#: The confidence of the written band, and its two-sided normal quantile.
CONFIDENCE = 0.95
Z_95 = 1.959963984540054


@dataclass(frozen=True)
class ResponseBand:
    """Model response on a frequency grid with its delta-method standard errors."""

    omega: NDArray[np.float64]
    magnitude: NDArray[np.float64]
    magnitude_stderr: NDArray[np.float64]
    phase_deg: NDArray[np.float64]
    phase_stderr_deg: NDArray[np.float64]


def parameter_covariance(jacobian: NDArray, residual: NDArray, measurement: NDArray | None = None) -> NDArray | None:
    """:math:`s^2 (J^T J)^+` from the singular values of J (not from JᵀJ, which squares their
    spread); those below :data:`RCOND` times the largest are left out. With ``measurement``
    columns M (:func:`phase_error_columns`), plus :math:`J^+ M (J^+ M)^T`."""
    dof = residual.size - jacobian.shape[1]
    if dof <= 0:
        return None
    squares = float(residual @ residual)
    if measurement is None or not measurement.size:
        # no left singular vectors needed: R of J = QR has J's singular values and right vectors,
        # without an N × P matrix (a dense sweep of 8·10⁶ residuals: 1.7 s → 0.7 s)
        return covariance_from_moments(np.linalg.qr(jacobian, mode="r"), squares, dof)
    u, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    keep, inverse = _pseudo_inverse(singular)
    projected = u[:, keep].T @ measurement
    return _with_rounding(squares, dof, keep, inverse, vt, projected, float(np.sum(measurement**2)))


def _pseudo_inverse(singular: NDArray) -> tuple[NDArray[np.bool_], NDArray]:
    """The singular values kept (above :data:`RCOND` of the largest), and 1/s for them, 0 else."""
    keep = singular > RCOND * singular[0]
    inverse = np.zeros_like(singular)
    inverse[keep] = 1.0 / singular[keep]
    return keep, inverse


def _with_rounding(
    squares: float,
    dof: int,
    keep: NDArray,
    inverse: NDArray,
    vt: NDArray,
    projected: NDArray | None,
    rounding_sq: float,
) -> NDArray:
    """s²(JᵀJ)⁺ from ‖r‖², plus J⁺M(J⁺M)ᵀ where ``projected`` = UᵀM over the kept directions;
    the share of ‖r‖² that the rounding explains on average, tr((I − H) M Mᵀ), is not scatter."""
    moved = None
    if projected is not None:
        squares = max(squares - (rounding_sq - float(np.sum(projected**2))), 0.0)
        moved = (vt[keep].T * inverse[keep]) @ projected  # J⁺ M
    covariance = squares / dof * (vt.T * inverse**2) @ vt
    return covariance if moved is None else covariance + moved @ moved.T


def covariance_from_moments(
    jacobian: NDArray,
    squares: float,
    dof: int,
    moved_by_rounding: NDArray | None = None,
    rounding_sq: float = 0.0,
) -> NDArray | None:
    r""":func:`parameter_covariance` from what it needs of J, r and M, for rows that repeat (a
    dense amplitude sweep: 4·10⁶ rows at six frequencies, where J itself would be 8·10⁶ × k).

    ``jacobian`` is any J̃ with :math:`\tilde J^T\tilde J = J^TJ` (the rows of one frequency merged,
    each √(Σ w²) times their common row), ``squares`` :math:`\lVert r\rVert^2` and ``dof`` n − k
    of the rows. The rounding enters as :math:`J^TM` (``moved_by_rounding``, k × columns) and
    :math:`\lVert M\rVert_F^2` (``rounding_sq``): with J = UΣVᵀ, :math:`U^TM = \Sigma^{-1}V^TJ^TM`
    over the directions kept, so U, which has a row per row, is never formed. The same
    covariance as :func:`parameter_covariance` in exact arithmetic; not the same round-off."""
    if dof <= 0:
        return None
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    keep, inverse = _pseudo_inverse(singular)
    projected = None
    if moved_by_rounding is not None and moved_by_rounding.size:
        projected = inverse[keep][:, None] * (vt[keep] @ moved_by_rounding)  # Uᵀ M
    return _with_rounding(squares, dof, keep, inverse, vt, projected, rounding_sq)


def phase_error_columns(channels: Sequence[tuple[NDArray, NDArray]], sigma_rad: float | None) -> NDArray | None:
    """The columns M of the phase grid's error on a stacked residual (see the module docstring).

    ``channels`` are, in the residual's order, each channel's (ω per row, y per row): y the
    weighted response in the residual's own units, whose block of the residual is [Re; Im].
    A phase error δ moves y by j y δ (Re by −Im y δ, Im by Re y δ); the rows of one frequency
    that print the same grid point share it. One column per channel, frequency and printed
    point, scaled by ``sigma_rad``; None without a grid.
    """
    if not sigma_rad:
        return None
    total = sum(2 * omega.size for omega, _ in channels)
    columns, start = [], 0
    for omega, y in channels:
        printed, _ = printed_points(y, sigma_rad)
        for w, point in sorted(set(zip(omega.tolist(), printed.tolist(), strict=True))):
            rows = np.flatnonzero((omega == w) & (printed == point))
            column = np.zeros(total)
            column[start + rows] = -sigma_rad * y[rows].imag
            column[start + omega.size + rows] = sigma_rad * y[rows].real
            columns.append(column)
        start += 2 * omega.size
    return np.column_stack(columns)


def printed_points(y: NDArray, sigma_rad: float) -> tuple[NDArray[np.float64], int]:
    """The point of the phase grid (σ = step/√12) that each response in ``y`` printed, counted
    0 … points − 1 from 0°, and the grid's number of points."""
    step = sigma_rad * np.sqrt(12.0)
    points = round(2 * np.pi / step)
    return np.round(np.angle(y) / step) % points, points


def band_grid(omega: ArrayLike, points: int = 80) -> NDArray[np.float64]:
    """Log-spaced frequencies from half the lowest to twice the highest data frequency."""
    w = np.asarray(omega, dtype=float)
    w = w[w > 0]
    return np.geomspace(w.min() / 2.0, w.max() * 2.0, points)


def band_from_derivatives(
    omega: NDArray, h: NDArray, derivatives: NDArray, covariance: NDArray, gain: float = 1.0
) -> ResponseBand:
    """The band of a response ``h`` (len ω) whose derivatives (len ω, len x) are known, for a
    parameter covariance ``covariance``; ``gain`` rescales h to physical units."""
    magnitude = np.abs(h)
    d_magnitude = (np.conj(h)[:, None] * derivatives).real / magnitude[:, None]
    d_phase = (derivatives / h[:, None]).imag
    magnitude_var = np.einsum("ij,jk,ik->i", d_magnitude, covariance, d_magnitude)
    phase_var = np.einsum("ij,jk,ik->i", d_phase, covariance, d_phase)
    return ResponseBand(
        omega=omega,
        magnitude=gain * magnitude,
        magnitude_stderr=gain * np.sqrt(np.maximum(magnitude_var, 0.0)),
        phase_deg=np.degrees(np.unwrap(np.angle(h))),
        phase_stderr_deg=np.degrees(np.sqrt(np.maximum(phase_var, 0.0))),
    )


def confidence_band_block(band: ResponseBand | None) -> ConfidenceBand | None:
    """The band as a model document writes it: the 95 % interval of |G| (not below 0) and of ∠G."""
    if band is None:
        return None
    return ConfidenceBand(
        confidence=CONFIDENCE,
        omega_rad_s=band.omega.tolist(),
        magnitude=band.magnitude.tolist(),
        magnitude_lower=np.maximum(band.magnitude - Z_95 * band.magnitude_stderr, 0.0).tolist(),
        magnitude_upper=(band.magnitude + Z_95 * band.magnitude_stderr).tolist(),
        phase_deg=band.phase_deg.tolist(),
        phase_lower_deg=(band.phase_deg - Z_95 * band.phase_stderr_deg).tolist(),
        phase_upper_deg=(band.phase_deg + Z_95 * band.phase_stderr_deg).tolist(),
    )
