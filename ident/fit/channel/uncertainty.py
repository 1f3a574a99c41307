"""What a channel's fit reports besides its model: standard errors, a confidence band, and the
delay's warnings.

The covariance of the fitted parameter vector (:mod:`ident.fit.band`) is carried to the
reported parameters and to the response by the delta method,
:math:`\\Sigma_y = J\\,\\Sigma_x J^T` with :math:`J = \\partial y/\\partial x`. The warnings say
what the data cannot determine: a delay that trades with the phase of the rational part (the
poles the data cannot place: :mod:`ident.fit.credible`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ident.fit.band import ParameterCovariance, ResponseBand, band_from_derivatives, band_grid
from ident.fit.channel.problem import FitProblem
from ident.fit.channel.stable import product

#: A delay whose multiple correlation with the rational parameters exceeds this is reported as
#: not separable from the phase of the rational part.
CONFOUNDED_DELAY_R2 = 0.99
#: A correlation this small is round-off, written as 0.
ROUND_OFF_CORRELATION = 1e-12


@dataclass(frozen=True)
class FittedParameter:
    """A physical coefficient of the result with its standard error (None if unavailable)."""

    name: str
    value: float
    stderr: float | None


def reported_parameters(problem: FitProblem, x: NDArray) -> tuple[list[str], NDArray, NDArray]:
    """Names and values of the reported parameters, and their Jacobian with respect to x.

    In coefficient form they are the coefficients of N and D; in the parallel form the section
    coefficients (``sections[k].num[i]``, ``sections[k].den[i]``, as in the JSON) and the
    polynomial. τ comes last when it is fitted.
    """
    structure = problem.structure
    tail = ["delay_s"] if structure.delay_is_free else []
    tau = [problem.split(x)[2]] if structure.delay_is_free else []
    if not problem.parallel:
        num, den, _ = problem.physical(x)
        names = [f"num[{k}]" for k in range(structure.num_order + 1)]
        names += [f"den[{k}]" for k in range(1, structure.den_order + 1)]
        return names + tail, np.concatenate([num, den[1:], tau]), _coefficient_jacobian(problem, x)
    pieces, polynomial = problem.unscaled_sections(x)
    names = [f"sections[{k}].num[{i}]" for k, (b, _) in enumerate(pieces) for i in range(b.size)]
    names += [f"polynomial[{i}]" for i in range(polynomial.size)]
    names += [f"sections[{k}].den[{i}]" for k, (_, a) in enumerate(pieces) for i in range(1, a.size)]
    den_values = np.concatenate([a[1:] for _, a in pieces])
    values = np.concatenate([b for b, _ in pieces] + [polynomial, den_values, tau])
    linear_scale, section_scale = problem.parallel_scales()
    den_slope = section_scale if problem.allow_unstable else den_values  # d(a ω₀ⁱ e^θ)/dθ = a ω₀ⁱ e^θ
    return names + tail, values, np.diag(np.concatenate([linear_scale, den_slope, np.ones(len(tau))]))


def _coefficient_jacobian(problem: FitProblem, x: NDArray) -> NDArray:
    r"""∂(num, den[1:], τ)/∂x in coefficient form.

    :math:`n_p = g_0 \tilde n_p \omega_0^{n-p}` is linear in x. :math:`\tilde D = \prod_k q_k`, so
    a coefficient c of :math:`s^j` in the factor :math:`q_k` has
    :math:`\partial\tilde D/\partial c = s^j \prod_{i\ne k} q_i`; the coefficient of
    :math:`s^{n-i}` in D carries :math:`\omega_0^i`, and a log-parameter adds the chain factor c.
    """
    _, den_params, _ = problem.split(x)
    m1, n = problem.m1, problem.n
    jacobian = np.zeros((x.size, x.size))
    num_powers, den_powers = problem.coefficient_powers()
    jacobian[:m1, :m1] = np.diag(problem.gain_scale * num_powers)
    den_scale = den_powers[1:]
    factors = problem.sections(den_params)
    chain = np.ones(n) if problem.allow_unstable else problem.section_values(den_params)
    k = 0
    for index, factor in enumerate(factors):
        others = product(factors[:index] + factors[index + 1 :])
        degree = factor.size - 1
        for j in range(degree):  # factor[j + 1] multiplies s^(degree − 1 − j)
            partial = np.concatenate([others, np.zeros(degree - 1 - j)])  # of degree n − 1 − j
            jacobian[m1 + n - partial.size : m1 + n, m1 + k + j] = (
                partial * den_scale[n - partial.size :] * chain[k + j]
            )
        k += degree
    if problem.structure.delay_is_free:
        jacobian[-1, -1] = 1.0
    return jacobian


def standard_errors(
    problem: FitProblem, x: NDArray, covariance: NDArray | None
) -> tuple[tuple[FittedParameter, ...], NDArray | None]:
    """The reported parameters with their standard errors, and their correlation matrix.

    Parameters
    ----------
    problem, x
        The fit and its parameter vector.
    covariance
        Covariance of x (lmfit's, scaled by the reduced χ²), or None: then no errors.

    Returns
    -------
    The parameters, and :math:`\\rho_{ij} = \\Sigma_{ij}/(\\sigma_i\\sigma_j)` of
    :math:`\\Sigma = J\\,\\mathrm{cov}(x)\\,J^T` (None without a covariance).
    """
    names, values, jacobian = reported_parameters(problem, x)
    if covariance is None:
        return tuple(FittedParameter(n, float(v), None) for n, v in zip(names, values, strict=True)), None
    physical = jacobian @ covariance @ jacobian.T  # the delta method
    stderr = np.sqrt(np.maximum(np.diag(physical), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        correlation = physical / np.outer(stderr, stderr)
    # a correlation the data make exactly 0 (even and odd powers of jω on real data) comes out of
    # the arithmetic at 1e-16, and its digits would differ from one CPU to another
    correlation = np.where(np.isfinite(correlation) & (np.abs(correlation) > ROUND_OFF_CORRELATION), correlation, 0.0)
    parameters = tuple(FittedParameter(n, float(v), float(e)) for n, v, e in zip(names, values, stderr, strict=True))
    return parameters, np.clip(correlation, -1.0, 1.0)


def response_band(problem: FitProblem, x: NDArray, covariance: ParameterCovariance) -> ResponseBand:
    """|G| and ∠G on :func:`band_grid` with their delta-method standard errors.

    With :math:`\\partial H/\\partial x` from the model, :math:`\\partial|H| = \\mathrm{Re}(\\bar H\\,\\partial H)/|H|`
    and :math:`\\partial\\angle H = \\mathrm{Im}(\\partial H/H)`; each variance is
    :math:`g^T\\,\\mathrm{cov}(x)\\,g` for its gradient g.
    """
    omega = band_grid(problem.omega)
    h, derivatives = problem.model_derivatives(x, omega)
    return band_from_derivatives(omega, h, derivatives, covariance, problem.gain_scale)


def delay_warnings(problem: FitProblem, covariance: NDArray | None, tau: float) -> list[str]:
    """Say when τ cannot be told apart from the phase of the rational part (see module doc)."""
    if not problem.structure.delay_is_free or covariance is None:
        return []
    index = covariance.shape[0] - 1
    try:
        precision = np.linalg.inv(covariance)
    except np.linalg.LinAlgError:
        return ["the delay is not identifiable: the covariance is singular"]
    with np.errstate(divide="ignore", invalid="ignore"):  # a degenerate covariance gives 0 or inf here
        r_squared = 1.0 - 1.0 / (covariance[index, index] * precision[index, index])
    messages = []
    if not np.isfinite(r_squared) or r_squared > 1.0:
        messages.append("the delay is not identifiable: its covariance is degenerate")
    elif r_squared > CONFOUNDED_DELAY_R2:
        messages.append(
            f"the delay ({tau:.3g} s) and the phase of the rational part cannot be told apart on these data: "
            f"τ is {100 * r_squared:.2f} % explained by the other parameters (multiple correlation R² > "
            f"{CONFOUNDED_DELAY_R2}); treat τ and the poles as one phase model, not separately"
        )
    if tau == 0.0:
        messages.append("the best delay is 0, the lower end of its search range: these data show no delay")
    elif tau >= problem.max_delay_s * (1 - 1e-9):
        messages.append(
            f"the delay sits at the upper end of its search range ({problem.max_delay_s:.3g} s); "
            "a larger --max-delay may fit better"
        )
    return messages
