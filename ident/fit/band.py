"""Uncertainty of a fit: the parameters' covariance, and the confidence band of the response.

Every fit, whatever its engine, reports the Gauss–Newton covariance of the weighted residual
it minimised,

.. math:: \\mathrm{cov}(x) = s^2 (J^T J)^{+}, \\qquad s^2 = \\lVert r\\rVert^2/(n - k),

with J the residual's Jacobian at the optimum, n the real residuals and k the parameters. It is
computed from the singular values of J, not from JᵀJ, which would square their spread; the
directions whose singular values fall below :data:`RCOND` of the largest, which the data do not
determine, are left out (a pseudo-inverse).

Where the data's phases lie on a grid (:mod:`ident.data.resolution`), the rounding is a
measurement error of its own: the rows of one frequency (its amplitudes) that print the same
phase were rounded from nearly the same phase, so they share one error δ, uniform on ±Δ/2. It
moves a weighted response y by :math:`j y \\delta`; with M the columns of those moves
(:func:`phase_error_columns`, one per channel, frequency and printed phase, times σ = Δ/√12),
the residual's covariance is :math:`s^2 I + M M^T` and the parameters'

.. math:: \\mathrm{cov}(x) = s^2 (J^T J)^{+} + J^{+} M M^T J^{+T}

(the sandwich form of a known error covariance). s² is then the scatter that the rounding does
not explain, estimated by restricted maximum likelihood (:func:`scatter_beside_rounding`): the
residual has variance s² + λ along each direction of :math:`(I - JJ^{+})M` (λ its eigenvalues)
and s² across them. Subtracting the rounding's mean share :math:`\\mathrm{tr}((I - JJ^{+}) M M^T)`
from ‖r‖², as this module did before, is unbiased until it is clipped at 0, and it was clipped
in 88 of the 200 fits of ``tests/test_rounding.py``: the rounding's share of ‖r‖² varies more
than the scatter. The clipped estimate averaged 6.0 times the restricted-likelihood one, and
widened the band of |G| to cover 98 % (``python benchmarks/diagnose_rounding_band.py``).

The band of :math:`|\\hat G|` and :math:`\\angle\\hat G` follows by the delta method: with
:math:`\\partial\\hat G/\\partial x` from the model,
:math:`\\partial|G| = \\mathrm{Re}(\\bar G\\,\\partial G)/|G|` and
:math:`\\partial\\angle G = \\mathrm{Im}(\\partial G/G)`, each variance :math:`g^T\\mathrm{cov}(x)\\,g`
for its gradient g. The written band is the 95 % interval: ± 1.96 standard errors of a normal
error, and narrower where one printed phase's rounding, uniform and not normal, dominates the
error (:func:`half_width_multipliers`; a uniform error's 95 % interval is ± 1.65 of its
standard deviations).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.models.document import ConfidenceBand

__all__ = [
    "ParameterCovariance",
    "ResponseBand",
    "band_from_derivatives",
    "band_grid",
    "confidence_band_block",
    "covariance_from_moments",
    "half_width_multipliers",
    "parameter_covariance",
    "phase_error_columns",
    "printed_points",
    "scatter_beside_rounding",
]

#: Singular values of J below this fraction of the largest are directions the data do not
#: determine, left out of the covariance (as ``pinv`` of JᵀJ leaves out its eigenvalues below
#: 10⁻¹⁵ of the largest).
RCOND = float(np.sqrt(1e-15))
#: The confidence of the written band, and its two-sided normal quantile.
CONFIDENCE = 0.95
Z_95 = 1.959963984540054
#: Newton steps for the 95 % half-width of a rounding plus a normal rest (:func:`half_width_multipliers`).
NEWTON_STEPS = 10


@dataclass(frozen=True)
class ParameterCovariance:
    """The covariance of a fitted parameter vector x, and the part of it that the phase grid makes.

    ``matrix`` is cov(x) of the module docstring. ``rounding`` is :math:`J^{+}M`, a column per
    printed phase: x's move by one standard deviation of that phase's rounding error, which is
    uniform, not normal (None without a grid). The band takes its shape from them.
    """

    matrix: NDArray
    rounding: NDArray | None = None

    def reordered(self, order: NDArray) -> ParameterCovariance:
        """The same covariance with x's entries permuted to ``x[order]``."""
        moved = None if self.rounding is None else self.rounding[order]
        return ParameterCovariance(self.matrix[np.ix_(order, order)], moved)


@dataclass(frozen=True)
class ResponseBand:
    """Model response on a frequency grid with its delta-method standard errors, and the
    multiplier of each standard error that gives its 95 % half-width (1.96 for a normal error)."""

    omega: NDArray[np.float64]
    magnitude: NDArray[np.float64]
    magnitude_stderr: NDArray[np.float64]
    phase_deg: NDArray[np.float64]
    phase_stderr_deg: NDArray[np.float64]
    magnitude_multiplier: NDArray[np.float64]
    phase_multiplier: NDArray[np.float64]


def parameter_covariance(
    jacobian: NDArray, residual: NDArray, measurement: NDArray | None = None
) -> ParameterCovariance | None:
    """:math:`s^2 (J^T J)^+` from the singular values of J (not from JᵀJ, which squares their
    spread); those below :data:`RCOND` times the largest are left out. With ``measurement``
    columns M (:func:`phase_error_columns`), plus :math:`J^+ M (J^+ M)^T`, and s² the scatter
    beside the rounding (:func:`scatter_beside_rounding`). None without a degree of freedom."""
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
    # the columns have disjoint rows (a row prints one point), so MᵀM is diagonal
    return _with_rounding(
        squares, dof, keep, inverse, vt, projected, np.sum(measurement**2, axis=0), measurement.T @ residual
    )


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
    projected: NDArray | None = None,
    column_sq: NDArray | None = None,
    column_residual: NDArray | None = None,
) -> ParameterCovariance:
    """s²(JᵀJ)⁺ from ‖r‖², plus J⁺M(J⁺M)ᵀ where ``projected`` = UᵀM over the kept directions,
    ``column_sq`` the diagonal of MᵀM and ``column_residual`` Mᵀr; s² is then the scatter
    beside the rounding (:func:`scatter_beside_rounding`)."""
    unscaled = (vt.T * inverse**2) @ vt  # (JᵀJ)⁺
    if projected is None:
        return ParameterCovariance(squares / dof * unscaled)
    # (I − H)M, H = UUᵀ, has the Gram matrix MᵀM − (UᵀM)ᵀ(UᵀM), and ((I − H)M)ᵀr = Mᵀr at the
    # optimum, where the residual is orthogonal to J's columns
    gram = np.diag(column_sq) - projected.T @ projected
    spread, directions = np.linalg.eigh(gram)
    spans = spread > RCOND**2 * max(float(spread.max()), 0.0)
    spread = spread[spans]
    along = (directions[:, spans].T @ column_residual) / np.sqrt(spread)
    scatter = scatter_beside_rounding(squares, dof, along, spread)
    moved = (vt[keep].T * inverse[keep]) @ projected  # J⁺ M
    return ParameterCovariance(scatter * unscaled + moved @ moved.T, moved)


def scatter_beside_rounding(squares: float, dof: int, along: NDArray, spread: NDArray) -> float:
    r"""The residual's scatter s² where part of it is a known rounding, by restricted maximum
    likelihood.

    The residual r (``squares`` = ‖r‖², ``dof`` degrees of freedom) has covariance
    :math:`s^2 (I - H) + F F^T`, F = (I − H)M. Along the orthonormal directions of F, with
    eigenvalues λ_i of FᵀF (``spread``), its coordinates z_i (``along``) have variance
    :math:`s^2 + \lambda_i`; across them, q = ‖r‖² − Σz_i² spreads over m = dof − len(z)
    degrees of freedom of variance s². s² minimises

    .. math:: m \log s^2 + q/s^2 + \sum_i \left[\log(s^2 + \lambda_i) + z_i^2/(s^2 + \lambda_i)\right].

    Where λ_i ≫ s², as for a rounding of 3° against 1 % of scatter, the z_i say little about s²
    and it is close to q/m. A lack of fit along the rounding's directions that exceeds λ_i
    raises it. The search covers e⁻⁴⁰ … e⁵ times ‖r‖²/dof: the least deviance on a grid of
    steps of e^½, then the deviance's slope bisected to the last bit between its neighbours,
    so that the same residual gives the same s² to round-off on any machine (Brent's method
    stops within √ε, and its stopping point moves with the inputs' last bits).
    """
    rest = max(squares - float(along @ along), 0.0)
    others = max(dof - along.size, 0)
    scale = squares / dof
    if scale <= 0.0:
        return 0.0

    def deviance(log_ratio: NDArray) -> NDArray:
        s2 = scale * np.exp(log_ratio)[:, None]
        terms = np.log(s2 + spread) + along**2 / (s2 + spread)
        return others * np.log(s2[:, 0]) + rest / s2[:, 0] + terms.sum(axis=1)

    def slope(log_ratio: float) -> float:  # d deviance / d log s²
        s2 = scale * np.exp(log_ratio)
        return others - rest / s2 + float(np.sum(s2 / (s2 + spread) - s2 * along**2 / (s2 + spread) ** 2))

    grid = np.arange(-40.0, 5.25, 0.5)
    best = int(np.argmin(deviance(grid)))
    if best in (0, grid.size - 1):
        return float(scale * np.exp(grid[best]))
    low, high = grid[best - 1], grid[best + 1]
    for _ in range(60):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if slope(middle) < 0.0 else (low, middle)
    return float(scale * np.exp(0.5 * (low + high)))


def covariance_from_moments(
    jacobian: NDArray,
    squares: float,
    dof: int,
    moved_by_rounding: NDArray | None = None,
    column_sq: NDArray | None = None,
    column_residual: NDArray | None = None,
) -> ParameterCovariance | None:
    r""":func:`parameter_covariance` from what it needs of J, r and M, for rows that repeat (a
    dense amplitude sweep: 4·10⁶ rows at six frequencies, where J itself would be 8·10⁶ × k).

    ``jacobian`` is any J̃ with :math:`\tilde J^T\tilde J = J^TJ` (the rows of one frequency merged,
    each √(Σ w²) times their common row), ``squares`` :math:`\lVert r\rVert^2` and ``dof`` n − k
    of the rows. The rounding enters as :math:`J^TM` (``moved_by_rounding``, k × columns), the
    diagonal of :math:`M^TM` (``column_sq``) and :math:`M^Tr` (``column_residual``): with
    J = UΣVᵀ, :math:`U^TM = \Sigma^{-1}V^TJ^TM` over the directions kept, so U, which has a row
    per row, is never formed. The same covariance as :func:`parameter_covariance` in exact
    arithmetic; not the same round-off."""
    if dof <= 0:
        return None
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    keep, inverse = _pseudo_inverse(singular)
    if moved_by_rounding is None or not moved_by_rounding.size:
        return _with_rounding(squares, dof, keep, inverse, vt)
    projected = inverse[keep][:, None] * (vt[keep] @ moved_by_rounding)  # Uᵀ M
    return _with_rounding(squares, dof, keep, inverse, vt, projected, column_sq, column_residual)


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
    omega: NDArray, h: NDArray, derivatives: NDArray, covariance: ParameterCovariance, gain: float = 1.0
) -> ResponseBand:
    """The band of a response ``h`` (len ω) whose derivatives (len ω, len x) are known, for a
    parameter covariance ``covariance``; ``gain`` rescales h to physical units."""
    magnitude = np.abs(h)
    d_magnitude = (np.conj(h)[:, None] * derivatives).real / magnitude[:, None]
    d_phase = (derivatives / h[:, None]).imag
    magnitude_var = np.maximum(np.einsum("ij,jk,ik->i", d_magnitude, covariance.matrix, d_magnitude), 0.0)
    phase_var = np.maximum(np.einsum("ij,jk,ik->i", d_phase, covariance.matrix, d_phase), 0.0)
    moved = covariance.rounding
    return ResponseBand(
        omega=omega,
        magnitude=gain * magnitude,
        magnitude_stderr=gain * np.sqrt(magnitude_var),
        phase_deg=np.degrees(np.unwrap(np.angle(h))),
        phase_stderr_deg=np.degrees(np.sqrt(phase_var)),
        magnitude_multiplier=half_width_multipliers(magnitude_var, None if moved is None else d_magnitude @ moved),
        phase_multiplier=half_width_multipliers(phase_var, None if moved is None else d_phase @ moved),
    )


def half_width_multipliers(variance: NDArray, rounding_terms: NDArray | None) -> NDArray[np.float64]:
    r"""The 95 % half-width of an error, in its standard deviations, where part of the error is
    a printed phase's rounding.

    An error e of variance v (``variance``, one per point) is a sum of rounding terms
    :math:`c_j U_j` (``rounding_terms``, points × columns: :math:`U_j` uniform, of unit
    variance) and a normal rest. The largest term, of half-width :math:`a = \sqrt{3}\,c`, is
    kept uniform; the rest, many smaller terms and the scatter, is normal with
    :math:`s^2 = v - c^2`. Then

    .. math:: P(|e| \le q) = \frac{s}{a}\left[\Psi\!\left(\frac{q + a}{s}\right)
              - \Psi\!\left(\frac{q - a}{s}\right)\right] - 1, \qquad \Psi(u) = u\,\Phi(u) + \varphi(u),

    and q solves P = 0.95 by Newton's method from the larger of 0.95a and 1.96s, the quantiles
    of each part alone, both below q (a sum of independent symmetric unimodal errors is less
    peaked than either). P is concave in q (the density falls away from 0), so from below the
    steps rise to q without passing it; :data:`NEWTON_STEPS` of them, a fixed number, reach it
    to 10⁻¹² (5 do on the tests' cases). It is 1.96√v with no rounding
    term (exactly :data:`Z_95`) and 0.95a = 1.65√v with no normal rest. Treating the smaller
    terms as normal keeps the interval a little wide: a sum of uniforms has lighter tails.
    """
    multipliers = np.full(variance.shape, Z_95)
    if rounding_terms is None or not rounding_terms.size:
        return multipliers
    c = np.max(np.abs(rounding_terms), axis=1)
    # a rounding term below 10⁻⁴ of the rest leaves the error normal to (10⁻⁴)⁴, its 4th cumulant;
    # the formula would take the difference of two nearly equal Ψ, and the machine's last bits
    shaped = (variance > 0.0) & (np.sqrt(3.0) * c > 1e-4 * np.sqrt(np.maximum(variance - c**2, 0.0)))
    v, c = variance[shaped], np.minimum(c[shaped], np.sqrt(variance[shaped]))
    half, rest = np.sqrt(3.0) * c, np.sqrt(np.maximum(v - c**2, 0.0))
    normal = rest > 1e-12 * half  # else the error is the uniform term alone, and q = 0.95a
    half_n, rest_n = half[normal], rest[normal]
    # each part alone is more peaked than the sum (Birnbaum 1948): both quantiles are below q
    q = np.maximum(CONFIDENCE * half_n, Z_95 * rest_n)
    for _ in range(NEWTON_STEPS):
        upper, lower = (q + half_n) / rest_n, (q - half_n) / rest_n
        cdf_upper, cdf_lower = _phi(upper), _phi(lower)  # Φ once: Ψ and the density both take it
        coverage = rest_n / half_n * (_psi(upper, cdf_upper) - _psi(lower, cdf_lower)) - 1.0
        density = (cdf_upper - cdf_lower) / half_n  # d coverage / dq
        q = q - (coverage - CONFIDENCE) / density
    quantile = CONFIDENCE * half
    quantile[normal] = q
    multipliers[shaped] = quantile / np.sqrt(v)
    return multipliers


def _psi(u: NDArray, cdf: NDArray) -> NDArray:
    """:math:`\\int_{-\\infty}^u \\Phi(t)\\,dt = u\\Phi(u) + \\varphi(u)`, with ``cdf`` = Φ(u) (:func:`_phi`)."""
    return u * cdf + np.exp(-0.5 * u * u) / np.sqrt(2.0 * np.pi)


_erfc = np.frompyfunc(math.erfc, 1, 1)


def _phi(u: NDArray) -> NDArray:
    """The standard normal's distribution function, :math:`\\Phi(u) = \\mathrm{erfc}(-u/\\sqrt 2)/2`.

    From :func:`math.erfc`, not scipy.special, whose import costs 0.1 s of CPU in each worker
    process of ``ident fit --all`` (the parent does not load it) and 0.2 s in ``ident table``."""
    return 0.5 * _erfc(-np.asarray(u) / np.sqrt(2.0)).astype(float)


def confidence_band_block(band: ResponseBand | None) -> ConfidenceBand | None:
    """The band as a model document writes it: the 95 % interval of |G| (not below 0) and of ∠G,
    ± each standard error times its multiplier (:func:`half_width_multipliers`)."""
    if band is None:
        return None
    magnitude_half = band.magnitude_multiplier * band.magnitude_stderr
    phase_half = band.phase_multiplier * band.phase_stderr_deg
    return ConfidenceBand(
        confidence=CONFIDENCE,
        omega_rad_s=band.omega.tolist(),
        magnitude=band.magnitude.tolist(),
        magnitude_lower=np.maximum(band.magnitude - magnitude_half, 0.0).tolist(),
        magnitude_upper=(band.magnitude + magnitude_half).tolist(),
        phase_deg=band.phase_deg.tolist(),
        phase_lower_deg=(band.phase_deg - phase_half).tolist(),
        phase_upper_deg=(band.phase_deg + phase_half).tolist(),
    )
