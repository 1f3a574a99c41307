"""Uncertainty of a fit: the parameters' covariance, and the confidence band of the response.

Every fit, whatever its engine, reports the Gauss–Newton covariance of the weighted residual
it minimised,

.. math:: \\mathrm{cov}(x) = s^2 (J^T J)^{+}, \\qquad s^2 = \\lVert r\\rVert^2/(n - k),

with J the residual's Jacobian at the optimum, n the real residuals and k the parameters. It is
computed from the singular values of J, not from JᵀJ, which would square their spread; the
directions whose singular values fall below :data:`RCOND` of the largest, which the data do not
determine, are left out (a pseudo-inverse). The band of :math:`|\\hat G|` and :math:`\\angle\\hat G`
follows by the delta method: with :math:`\\partial\\hat G/\\partial x` from the model,
:math:`\\partial|G| = \\mathrm{Re}(\\bar G\\,\\partial G)/|G|` and
:math:`\\partial\\angle G = \\mathrm{Im}(\\partial G/G)`, each variance :math:`g^T\\mathrm{cov}(x)\\,g`
for its gradient g. The written band is the 95 % normal interval, ± 1.96 standard errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.models.document import ConfidenceBand

__all__ = ["ResponseBand", "band_from_derivatives", "band_grid", "confidence_band_block", "parameter_covariance"]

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


def parameter_covariance(jacobian: NDArray, residual: NDArray) -> NDArray | None:
    """:math:`s^2 (J^T J)^+` from the singular values of J (not from JᵀJ, which squares their
    spread); those below :data:`RCOND` times the largest are left out."""
    dof = residual.size - jacobian.shape[1]
    if dof <= 0:
        return None
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    keep = singular > RCOND * singular[0]
    inverse = np.zeros_like(singular)
    inverse[keep] = 1.0 / singular[keep] ** 2
    return float(residual @ residual / dof) * (vt.T * inverse) @ vt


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
