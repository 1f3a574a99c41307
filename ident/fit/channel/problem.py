"""The fit's model and its parameters: scaled data, stable factors, the response and its Jacobian.

A :class:`FitProblem` holds one fit's data (in scaled units), weights and structure, and maps a
real parameter vector to the model's response, its derivatives and its physical coefficients.
The searches of :mod:`ident.fit.channel.optimize` move that vector; :mod:`ident.fit.channel.uncertainty` turns
its covariance into standard errors and a confidence band.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ident.errors import ModelSpecError
from ident.fit.channel.stable import (
    log_params_from_poles,
    parameter_names,
    product,
    section_params_from_poles,
    sections,
)
from ident.fit.channel.structure import Structure
from ident.fit.least_squares import solve_complex
from ident.models.transfer_function import ParallelForm, TransferFunction, expand_parallel

#: Bound on the log-parameters of the factors: their coefficients stay within 10^±8 (scaled units).
LOG_BOUND = float(np.log(1e8))
#: Above this denominator order the parallel form is fitted (when the numerator order allows it):
#: the coefficients of N and D of a high-order model over decades lose digits. Up to it the
#: coefficient form is exact to round-off on sloshing data, faster, and its searches from the same
#: starts reach the global optima of the paper's channels, where the parallel form's may not.
PARALLEL_MIN_ORDER = 6


def _product(factors: list[NDArray]) -> NDArray:
    """Element-wise product of equal-shaped arrays, in order: ``np.prod(factors, axis=0)``
    without stacking them first (the same numbers, at a fraction of the cost for 1–3 factors)."""
    result = factors[0]
    for factor in factors[1:]:
        result = result * factor
    return result


class FitProblem:
    """Scaled data, weights and structure of one fit, with the model and its Jacobian.

    The denominator is a product of sections :math:`\\tilde s^2 + a_k\\tilde s + b_k` (and
    :math:`\\tilde s + c`), parametrised by :func:`ident.fit.channel.stable.sections`. The model is linear
    in the remaining parameters. When the numerator order *m* is at least *n* − 1 and *n* exceeds
    :data:`PARALLEL_MIN_ORDER` they are those of the parallel form
    (:class:`ident.models.transfer_function.ParallelForm`),

    .. math:: \\tilde H = e^{-j\\omega\\tau}\\Big[\\sum_k \\frac{u_k\\tilde s + v_k}{\\tilde s^2 + a_k\\tilde s + b_k}
              + \\frac{w}{\\tilde s + c} + \\sum_{p=0}^{m-n} e_p \\tilde s^p\\Big],

    whose basis stays well conditioned at high orders; otherwise they are the coefficients of
    :math:`\\tilde N` in :math:`e^{-j\\omega\\tau}\\tilde N/\\tilde D`.
    """

    def __init__(
        self,
        omega: NDArray,
        response: NDArray,
        weights: NDArray,
        structure: Structure,
        max_delay_s: float,
        allow_unstable: bool,
    ) -> None:
        self.omega = omega
        self.structure = structure
        positive = omega[omega > 0]
        self.omega_scale = float(np.sqrt(positive.min() * positive.max()))
        self.gain_scale = float(np.sqrt(np.mean(np.abs(response) ** 2))) or 1.0
        self.target = response / self.gain_scale
        self.weights = weights
        self.uniform_weights = bool(np.all(weights == 1.0))
        self.s = 1j * omega / self.omega_scale
        self.max_delay_s = max_delay_s
        self.allow_unstable = allow_unstable
        self.m1 = structure.num_order + 1
        self.n = structure.den_order
        self.parallel = structure.num_order >= structure.den_order - 1 and structure.den_order > PARALLEL_MIN_ORDER
        low = structure.num_order - structure.den_order if self.parallel else structure.num_order
        self.powers = np.arange(low, -1, -1)  # of the polynomial part, or of the whole numerator
        self.section_degrees = [2] * (self.n // 2) + [1] * (self.n % 2)
        self._cached_factors: tuple[bytes, float, list[NDArray], NDArray | None] | None = None

    # -- parameter vector x = [linear (m+1), denominator sections (n), τ if free] ------------
    def split(self, x: NDArray) -> tuple[NDArray, NDArray, float]:
        tau = float(x[self.m1 + self.n]) if self.structure.delay_is_free else self.structure.fixed_delay_s
        return x[: self.m1], x[self.m1 : self.m1 + self.n], tau

    def section_values(self, den_params: NDArray) -> NDArray:
        """The factors' coefficients a_k, b_k (and c), in scaled units."""
        if self.allow_unstable:
            return np.asarray(den_params, dtype=float)
        # np.minimum/np.maximum, not np.clip: the same numbers at a third of the call overhead,
        # which counts in the ~10⁵ evaluations of an automatic structure
        return np.exp(np.minimum(np.maximum(den_params, -LOG_BOUND), LOG_BOUND))

    def sections(self, den_params: NDArray) -> list[NDArray]:
        """Scaled monic denominator factors."""
        return sections(self.section_values(den_params), self.n, log=False)

    def den(self, den_params: NDArray) -> NDArray:
        return product(self.sections(den_params))

    def den_params_from_poles(self, poles: NDArray) -> NDArray:
        if self.allow_unstable:
            return section_params_from_poles(poles)
        return np.clip(log_params_from_poles(poles), -LOG_BOUND, LOG_BOUND)

    def den_parameter_names(self) -> list[str]:
        return parameter_names(self.n, log=not self.allow_unstable)

    def bounds(self) -> tuple[NDArray, NDArray]:
        den_bound = np.inf if self.allow_unstable else LOG_BOUND
        lower = [-np.inf] * self.m1 + [-den_bound] * self.n
        upper = [np.inf] * self.m1 + [den_bound] * self.n
        if self.structure.delay_is_free:
            lower.append(0.0)
            upper.append(self.max_delay_s)
        return np.array(lower), np.array(upper)

    # -- model -------------------------------------------------------------------------------
    def inverse_factors(self, den_params: NDArray, s: NDArray) -> list[NDArray]:
        """:math:`1/q_k(\\tilde s)` for each factor of the denominator."""
        values = self.section_values(den_params)
        inverses, k = [], 0
        for degree in self.section_degrees:
            q = s * (s + values[k]) + values[k + 1] if degree == 2 else s + values[k]
            inverses.append(1.0 / q)
            k += degree
        return inverses

    def _factors_at_data(self, den_params: NDArray, tau: float) -> tuple[list[NDArray], NDArray | None]:
        """:meth:`inverse_factors` and the delay at the data's frequencies, kept for the last
        parameters: the search asks for the Jacobian at the point whose residual it has just had."""
        key = den_params.tobytes()
        cached = self._cached_factors
        if cached is None or cached[0] != key or cached[1] != tau:
            cached = (key, tau, self.inverse_factors(den_params, self.s), self._delay(tau, self.omega))
            self._cached_factors = cached
        return cached[2], cached[3]

    def _fill_basis(self, out: NDArray, inverses: list[NDArray], s: NDArray, delay: NDArray | None) -> None:
        """Write the m + 1 columns of which the scaled response is a real combination into ``out``."""
        k, common = 0, None
        if self.parallel:
            for degree, inverse in zip(self.section_degrees, inverses, strict=True):
                if degree == 2:
                    np.multiply(s, inverse, out=out[:, k])
                out[:, k + degree - 1] = inverse
                k += degree
        elif inverses:
            common = _product(inverses)  # 1/D̃
        for j, power in enumerate(self.powers):
            out[:, k + j] = s**power if common is None else s**power * common
        if delay is not None:
            out *= delay[:, None]

    def _delay(self, tau: float, omega: NDArray) -> NDArray | None:
        return np.exp(-1j * omega * tau) if tau else None

    def linear_basis(self, den_params: NDArray, tau: float, s: NDArray, omega: NDArray) -> NDArray:
        """Columns (len ω, m + 1) of which the scaled response is a real combination."""
        basis = np.empty((s.size, self.m1), dtype=complex, order="F")
        self._fill_basis(basis, self.inverse_factors(den_params, s), s, self._delay(tau, omega))
        return basis

    def projected(self, den_params: NDArray, tau: float) -> tuple[NDArray, float]:
        """Least-squares linear parameters for fixed poles and τ, and the cost ½‖w r‖²."""
        basis = self.linear_basis(den_params, tau, self.s, self.omega) * self.weights[:, None]
        linear = solve_complex(basis, self.target * self.weights)
        residual = basis @ linear - self.target * self.weights
        return linear, 0.5 * float(np.vdot(residual, residual).real)

    def response(self, x: NDArray) -> NDArray:
        """Scaled response :math:`\\tilde H` at the data's frequencies, without forming the basis."""
        linear, den_params, tau = self.split(x)
        inverses, delay = self._factors_at_data(den_params, tau)
        s = self.s
        if self.parallel:
            h = np.polyval(linear[self.n :], s) if self.powers.size else np.zeros(s.size, dtype=complex)
            k = 0
            for degree, inverse in zip(self.section_degrees, inverses, strict=True):
                numerator = linear[k] * s + linear[k + 1] if degree == 2 else linear[k]
                h = h + numerator * inverse
                k += degree
        else:
            h = np.polyval(linear, s) * (_product(inverses) if inverses else 1.0)
        return h if delay is None else h * delay

    def relative_error(self, cost: float) -> float:
        """The weighted relative error ‖w r‖/‖w G‖ of a cost ½‖w r‖² (0 for 0 on all-zero data)."""
        scale = float(np.sum(np.abs(self.weights * self.target) ** 2))
        if scale == 0.0:
            return 0.0 if cost == 0.0 else float("inf")
        return float(np.sqrt(2.0 * cost / scale))

    def residual(self, x: NDArray) -> NDArray:
        r = self.weights * (self.response(x) - self.target)
        return np.concatenate([r.real, r.imag])

    def cost(self, x: NDArray) -> float:
        """½‖w r‖², the quantity every search minimises (scaled units)."""
        return 0.5 * float(np.sum(self.residual(x) ** 2))

    def model_derivatives(self, x: NDArray, omega: NDArray) -> tuple[NDArray, NDArray]:
        """Scaled response :math:`\\tilde H(j\\omega)` and its derivatives (len ω, len x).

        A factor q of the denominator enters as y/q, where y is the whole response (coefficient
        form) or the section's own term (parallel form): ∂(y/q)/∂a = −y s/q per unit of a,
        ∂/∂b = −y/q; the chain rule adds a (or b) for a log-parameter.
        """
        linear, den_params, tau = self.split(x)
        if omega is self.omega:
            s = self.s
            inverses, delay = self._factors_at_data(den_params, tau)
        else:
            s = 1j * omega / self.omega_scale
            inverses, delay = self.inverse_factors(den_params, s), self._delay(tau, omega)
        derivatives = np.empty((s.size, x.size), dtype=complex, order="F")
        basis = derivatives[:, : self.m1]
        self._fill_basis(basis, inverses, s, delay)
        h = basis @ linear
        chain = np.ones(self.n) if self.allow_unstable else self.section_values(den_params)
        k = 0
        for degree, inverse in zip(self.section_degrees, inverses, strict=True):
            y = basis[:, k : k + degree] @ linear[k : k + degree] if self.parallel else h
            y_over_q = y * inverse
            column = self.m1 + k
            derivatives[:, column + degree - 1] = -chain[k + degree - 1] * y_over_q
            if degree == 2:
                derivatives[:, column] = -chain[k] * s * y_over_q
            k += degree
        if self.structure.delay_is_free:
            derivatives[:, -1] = -1j * omega * h
        return h, derivatives

    def jacobian(self, x: NDArray) -> NDArray:
        _, derivatives = self.model_derivatives(x, self.omega)
        if not self.uniform_weights:
            derivatives *= self.weights[:, None]
        stacked = np.empty((2 * derivatives.shape[0], derivatives.shape[1]), order="F")
        stacked[: derivatives.shape[0]] = derivatives.real
        stacked[derivatives.shape[0] :] = derivatives.imag
        return stacked

    def parallel_scales(self) -> tuple[NDArray, NDArray]:
        """Factors from scaled to physical units of the linear and the section parameters.

        A section of order d scales as :math:`a_i \\to a_i\\omega_0^i` and
        :math:`b_i \\to g_0 b_i \\omega_0^{i+1}`; the polynomial as :math:`e_p \\to g_0 e_p \\omega_0^{-p}`.
        """
        linear = [self.gain_scale * self.omega_scale ** np.arange(1.0, d + 1) for d in self.section_degrees]
        linear.append(self.gain_scale * self.omega_scale ** (-self.powers.astype(float)))
        sections = [self.omega_scale ** np.arange(1.0, d + 1) for d in self.section_degrees]
        return np.concatenate(linear), np.concatenate(sections) if sections else np.zeros(0)

    def unscaled_sections(self, x: NDArray) -> tuple[list[tuple[NDArray, NDArray]], NDArray]:
        """Sections ``(b_k, a_k)`` and polynomial in physical units, parallel parametrisation."""
        linear, den_params, _ = self.split(x)
        linear_scale, section_scale = self.parallel_scales()
        b_all = linear * linear_scale
        a_all = self.section_values(den_params) * section_scale
        pieces, k = [], 0
        for degree in self.section_degrees:
            pieces.append((b_all[k : k + degree], np.concatenate([[1.0], a_all[k : k + degree]])))
            k += degree
        return pieces, b_all[k:]

    def parallel_form(self, x: NDArray) -> ParallelForm | None:
        """The unscaled parallel form, in the parallel parametrisation (else None)."""
        return ParallelForm(*self.unscaled_sections(x)) if self.parallel else None

    def physical(self, x: NDArray) -> tuple[NDArray, NDArray, float]:
        """Unscaled ``(num, den, τ)``; in coefficient form the coefficient of :math:`s^p` is
        :math:`g_0 \\tilde n_p \\omega_0^{n-p}`."""
        linear, den_params, tau = self.split(x)
        if self.parallel:
            num, den = expand_parallel(*self.unscaled_sections(x))
            # exactly m + 1 coefficients: the expansion may drop or add exact leading zeros
            return np.pad(num, (max(self.m1 - num.size, 0), 0))[-self.m1 :], den, tau
        num_powers, den_powers = self.coefficient_powers()
        return self.gain_scale * linear * num_powers, self.den(den_params) * den_powers, tau

    def coefficient_powers(self) -> tuple[NDArray, NDArray]:
        """Powers of ω₀ that take N's and D's coefficients to physical units (coefficient form):
        the coefficient of :math:`s^p` carries :math:`\\omega_0^{n-p}` (times :math:`g_0` in N)."""
        return self.omega_scale ** (self.n - self.powers.astype(float)), self.omega_scale ** np.arange(self.n + 1.0)

    def from_physical(self, model: TransferFunction) -> NDArray:
        """A parameter vector with the poles and delay of ``model``, and the least-squares linear
        parameters for them; ``model``'s own numerator is not used, so only its denominator order
        must be the one fitted."""
        if model.den_order != self.n:
            raise ModelSpecError(f"a warm start must have denominator order {self.n}, not {model.den_order}")
        tau = min(model.delay_s, self.max_delay_s) if self.structure.delay_is_free else self.structure.fixed_delay_s
        den_params = self.den_params_from_poles(model.poles / self.omega_scale) if self.n else np.zeros(0)
        linear, _ = self.projected(den_params, tau)
        return self.pack(linear, den_params, tau)

    def section_order(self, x: NDArray) -> NDArray:
        """A permutation of x that puts the quadratic sections in order of natural frequency.

        Only the parallel form's parameters depend on the order (its sections are reported by
        index), so only there is it changed: the same fit then always reports its sections in
        the same order, whatever order the start gave them.
        """
        order = np.arange(x.size)
        pairs = self.n // 2
        if not self.parallel or pairs < 2:
            return order
        values = self.section_values(self.split(x)[1])
        ranked = np.lexsort((values[0 : 2 * pairs : 2], values[1 : 2 * pairs : 2]))  # by b = ωn², then a
        for offset in (0, self.m1):
            block = offset + 2 * ranked[:, None] + np.arange(2)[None, :]
            order[offset : offset + 2 * pairs] = block.ravel()
        return order

    def pack(self, linear: NDArray, den_params: NDArray, tau: float) -> NDArray:
        tail = [tau] if self.structure.delay_is_free else []
        return np.concatenate([linear, den_params, tail])
