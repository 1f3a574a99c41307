"""Output-error fitting of :math:`e^{-\\tau s}N(s)/D(s)`, stable by construction.

The fit minimises the weighted complex output error over every data row,

.. math:: \\min_{N,\\,D,\\,\\tau\\in[0,\\tau_{max}]}\\;
          \\sum_i w_i^2 \\left| e^{-j\\omega_i\\tau}\\frac{N(j\\omega_i)}{D(j\\omega_i)} - G_i \\right|^2 .

Unweighted (:math:`w_i = 1`), this is the same as fitting the per-frequency complex means (see
:mod:`ident.data.harmonic`). The work is done in scaled units, :math:`\\tilde s = s/\\omega_0`
with :math:`\\omega_0 = \\sqrt{\\omega_{min}\\omega_{max}}`, and with the response divided by its
RMS magnitude, which keeps high orders well conditioned.

Stages
------
1. *Starts.* The chosen linear method (Levy, Sanathanan–Koerner or vector fitting) is run on
   :math:`G e^{j\\omega\\tau}` for every τ on a grid over :math:`[0, \\tau_{max}]` (or at the
   fixed τ); for low orders (≤ 6) on sparse data (≤ 50 frequencies), seeded random stable
   denominators spread over the band are added.
   Above order 6, with a method other than vector fitting, the vector-fitting start is added.
   Each start is scored by its output error with the numerator solved exactly by least squares
   for its poles and τ (variable projection, Golub & Pereyra 1973, doi:10.1137/0710036).
   A start that already fits the data to a relative error of :data:`EXACT_START_ERROR` is
   kept alone: no fit has a negative cost, so no other start can improve on it by more.
2. *Local searches* (the refinement): short Levenberg–Marquardt searches from the best few
   starts pick the basin, and the best of them is converged (a single start is converged
   directly). Every parameter (numerator, denominator, τ) moves, with an analytic Jacobian.
3. *lmfit* (scipy's trust-region least squares, with the same Jacobian) polishes that optimum
   and supplies the covariance behind the standard errors, the correlations and the confidence band.

With ``refine=False`` the result is the best start: the method's poles (reflected into the
left half-plane unless unstable poles are allowed) with its least-squares numerator.

Stability is enforced by the parametrisation of :mod:`ident.fit.stable`: every model tried has
its poles in the open left half-plane. ``allow_unstable=True`` lets the coefficients of the
denominator's factors take any sign.

High orders (denominator order above :data:`PARALLEL_MIN_ORDER`, numerator order at least the
denominator's − 1) are fitted and returned in parallel form (see :class:`_Problem`), because the
coefficients of N and D cannot hold them to round-off.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import lmfit
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from ident.errors import FitError, ModelSpecError
from ident.fit.linear import levy, sanathanan_koerner, solve_real
from ident.fit.stable import (
    log_params_from_poles,
    parameter_names,
    product,
    reflect_unstable,
    section_params_from_poles,
    sections,
)
from ident.fit.structure import Structure
from ident.fit.vector_fitting import vector_fitting
from ident.models.transfer_function import ParallelForm, TransferFunction, expand_parallel, natural_frequencies

Method = Literal["levy", "sk", "vf"]
METHODS: tuple[str, ...] = ("levy", "sk", "vf")
LOG_BOUND = float(np.log(1e8))
#: Random starts are added for low orders on sparse data, where the linear start can miss the
#: global optimum; dense data pin the linear start in the right basin.
RANDOM_START_MAX_ORDER = 6
SPARSE_MAX_FREQUENCIES = 50
SCREENING_NFEV = 40
#: Vector-fitting iterations: alone (or at high order), and as one start among the random ones of
#: the global search. On the paper's sparse, noisy channels the poles wander on through all 20
#: iterations without settling, and the global search does not need them settled; noise-free
#: data converge in 2–6 (Gustavsen's ex2: 6). Without random starts (above order 6) the basin is
#: the start's own: ex2 with 1 % noise needs more than 8 iterations to reach the right one.
VF_ITERATIONS = 20
VF_START_ITERATIONS = 8
#: A start whose weighted relative error is below this fits the data to round-off: the global
#: optimum (its cost is ≥ 0) can improve on it by no more, so the global search is skipped.
EXACT_START_ERROR = 1e-8
#: Relative step (xtol) at which the converging search stops. MINPACK's 1e-8 stops a noise-free
#: 18-pole fit at a relative error of 1e-13 instead of 2e-14; ftol and gtol keep their 1e-8, which
#: end the search in the flat valleys of a confounded delay.
CONVERGED_TOLERANCE = 1e-12
#: Above this denominator order the parallel form is fitted (when the numerator order allows it):
#: the coefficients of N and D of an 18-pole model over five decades keep only about 11 digits.
#: Up to it the coefficient form is exact to round-off on our data, about 1.5× faster here, and its
#: searches from the same starts reach the global optima of the paper channels (the parallel
#: form's land in a worse basin on LOX Msz).
PARALLEL_MIN_ORDER = 6
#: Least damping ratio of a start's poles: a start on the imaginary axis makes the fit singular.
START_MIN_DAMPING = 1e-3
#: A pole whose natural frequency is this many times above the highest data frequency (or below
#: the lowest) is reported as not located by the data: a decade out, its phase is ≤ 0.1 rad.
OUT_OF_BAND = 10.0
#: A delay whose multiple correlation with the rational parameters exceeds this is reported as
#: not separable from the phase of the rational part.
CONFOUNDED_DELAY_R2 = 0.99


@dataclass(frozen=True)
class FitOptions:
    """How to fit; every field is recorded in the model's JSON."""

    method: Method = "vf"
    refine: bool = True
    allow_unstable: bool = False
    random_starts: int = 8
    local_searches: int = 4
    seed: int = 0
    max_delay_s: float | None = None
    uncertainty: bool = True  # lmfit polish, covariance and confidence band

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ModelSpecError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.max_delay_s is not None and not (np.isfinite(self.max_delay_s) and self.max_delay_s > 0):
            raise ModelSpecError(f"max_delay_s must be a finite number > 0, got {self.max_delay_s!r}")

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class FittedParameter:
    """A physical coefficient of the result with its standard error (None if unavailable)."""

    name: str
    value: float
    stderr: float | None


@dataclass(frozen=True)
class ResponseBand:
    """Model response on a frequency grid with its delta-method standard errors."""

    omega: NDArray[np.float64]
    magnitude: NDArray[np.float64]
    magnitude_stderr: NDArray[np.float64]
    phase_deg: NDArray[np.float64]
    phase_stderr_deg: NDArray[np.float64]


@dataclass(frozen=True)
class FitResult:
    """What a fit returns: the model and how it was found. Nothing is stored on a fitter."""

    model: TransferFunction
    structure: Structure
    options: FitOptions
    parameters: tuple[FittedParameter, ...]
    correlation: NDArray[np.float64] | None
    band: ResponseBand | None
    success: bool
    nfev: int
    message: str
    starts: int
    delay_grid_s: NDArray[np.float64] | None
    cost: float
    warnings: tuple[str, ...]


class _Problem:
    """Scaled data, weights and structure of one fit, with the model and its Jacobian.

    The denominator is a product of sections :math:`\\tilde s^2 + a_k\\tilde s + b_k` (and
    :math:`\\tilde s + c`), parametrised by :func:`ident.fit.stable.sections`. The model is linear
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

    # -- parameter vector x = [linear (m+1), denominator sections (n), τ if free] ------------
    def split(self, x: NDArray) -> tuple[NDArray, NDArray, float]:
        tau = float(x[self.m1 + self.n]) if self.structure.delay_is_free else self.structure.fixed_delay_s
        return x[: self.m1], x[self.m1 : self.m1 + self.n], tau

    def section_values(self, den_params: NDArray) -> NDArray:
        """The factors' coefficients a_k, b_k (and c), in scaled units."""
        if self.allow_unstable:
            return np.asarray(den_params, dtype=float)
        return np.exp(np.clip(den_params, -LOG_BOUND, LOG_BOUND))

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
            common = np.prod(inverses, axis=0)  # 1/D̃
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
        linear = solve_real(basis, self.target * self.weights)
        residual = basis @ linear - self.target * self.weights
        return linear, 0.5 * float(np.vdot(residual, residual).real)

    def response(self, x: NDArray, s: NDArray, omega: NDArray) -> NDArray:
        """Scaled response :math:`\\tilde H` at ``s``, without forming the basis."""
        linear, den_params, tau = self.split(x)
        inverses = self.inverse_factors(den_params, s)
        if self.parallel:
            h = np.polyval(linear[self.n :], s) if self.powers.size else np.zeros(s.size, dtype=complex)
            k = 0
            for degree, inverse in zip(self.section_degrees, inverses, strict=True):
                numerator = linear[k] * s + linear[k + 1] if degree == 2 else linear[k]
                h = h + numerator * inverse
                k += degree
        else:
            h = np.polyval(linear, s) * (np.prod(inverses, axis=0) if inverses else 1.0)
        delay = self._delay(tau, omega)
        return h if delay is None else h * delay

    def is_exact(self, cost: float) -> bool:
        """Whether a cost ½‖w r‖² is within :data:`EXACT_START_ERROR` (relative) of the data."""
        return cost <= 0.5 * EXACT_START_ERROR**2 * float(np.sum(np.abs(self.weights * self.target) ** 2))

    def residual(self, x: NDArray) -> NDArray:
        r = self.weights * (self.response(x, self.s, self.omega) - self.target)
        return np.concatenate([r.real, r.imag])

    def model_derivatives(self, x: NDArray, omega: NDArray) -> tuple[NDArray, NDArray]:
        """Scaled response :math:`\\tilde H(j\\omega)` and its derivatives (len ω, len x).

        A factor q of the denominator enters as y/q, where y is the whole response (coefficient
        form) or the section's own term (parallel form): ∂(y/q)/∂a = −y s/q per unit of a,
        ∂/∂b = −y/q; the chain rule adds a (or b) for a log-parameter.
        """
        linear, den_params, tau = self.split(x)
        s = 1j * omega / self.omega_scale
        inverses = self.inverse_factors(den_params, s)
        derivatives = np.empty((s.size, x.size), dtype=complex, order="F")
        basis = derivatives[:, : self.m1]
        self._fill_basis(basis, inverses, s, self._delay(tau, omega))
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
        """A parameter vector with the poles and delay of ``model`` (of this structure), and the
        least-squares linear parameters for them."""
        if (model.num_order, model.den_order) != (self.m1 - 1, self.n):
            raise ModelSpecError("a warm start must have the structure being fitted")
        tau = min(model.delay_s, self.max_delay_s) if self.structure.delay_is_free else self.structure.fixed_delay_s
        den_params = self.den_params_from_poles(model.poles() / self.omega_scale) if self.n else np.zeros(0)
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


def _delay_grid(problem: _Problem) -> NDArray:
    """τ values a quarter period apart at ω_max, from 0 to τ_max (or the fixed τ)."""
    structure = problem.structure
    if not structure.delay_is_free:
        return np.array([structure.fixed_delay_s])
    step = (np.pi / 2) / problem.omega.max()
    return np.linspace(0.0, problem.max_delay_s, max(2, int(np.ceil(problem.max_delay_s / step)) + 1))


def _method_poles(problem: _Problem, method: str, undelayed: NDArray, weights: NDArray, searched: bool) -> NDArray:
    """Scaled poles from a linear method applied to :math:`G e^{j\\omega\\tau}`.

    Vector fitting gives the poles themselves; Levy and SK give a denominator, whose roots are
    taken. Unless unstable poles are allowed they are reflected into the left half-plane. A start
    for the global search (``searched``) gets at most :data:`VF_START_ITERATIONS` vector-fitting
    iterations.
    """
    w = problem.omega / problem.omega_scale
    m, n = problem.structure.num_order, problem.n
    if method == "levy":
        poles = np.roots(levy(w, undelayed, m, n, weights)[1])
    elif method == "sk":
        poles = np.roots(sanathanan_koerner(w, undelayed, m, n, weights=weights)[1])
    else:
        iterations = VF_START_ITERATIONS if searched else VF_ITERATIONS
        poles, _ = vector_fitting(w, undelayed, n, m - n, weights, iterations, stable=not problem.allow_unstable)
    return poles if problem.allow_unstable else reflect_unstable(poles, START_MIN_DAMPING)


def _random_den_params(problem: _Problem, rng: np.random.Generator) -> NDArray:
    w = problem.omega / problem.omega_scale
    natural = np.exp(rng.uniform(np.log(w.min() / 3.0), np.log(w.max() * 3.0), size=problem.n))
    damping = rng.uniform(0.02, 1.0, size=problem.n)
    params = []
    for k in range(problem.n // 2):
        params += [2.0 * damping[k] * natural[k], natural[k] ** 2]
    if problem.n % 2:
        params.append(natural[-1])
    return np.array(params) if problem.allow_unstable else np.log(params)


def _starts(problem: _Problem, options: FitOptions, delays: NDArray) -> list[tuple[float, NDArray]]:
    """Scored starting points ``(cost, x)``, best first (see module doc, stage 1)."""
    methods = [options.method]
    if options.refine and problem.n > RANDOM_START_MAX_ORDER and options.method != "vf":
        methods.append("vf")  # no random starts up there; SK alone can land in a worse basin
    sparse = np.unique(problem.omega).size <= SPARSE_MAX_FREQUENCIES
    searched = options.refine and options.random_starts > 0 and sparse and 0 < problem.n <= RANDOM_START_MAX_ORDER
    scored = []
    for tau in delays:
        undelayed = problem.target * np.exp(1j * problem.omega * tau)
        candidates = [
            problem.den_params_from_poles(_method_poles(problem, method, undelayed, problem.weights, searched))
            for method in (methods if problem.n else [])
        ]
        for den_params in candidates or [np.zeros(0)]:
            num, cost = problem.projected(den_params, tau)
            scored.append((cost, problem.pack(num, den_params, tau)))
    scored.sort(key=lambda item: item[0])
    if problem.is_exact(scored[0][0]):
        return scored[:1]  # no fit has a negative cost: none can beat this start by more than its error
    if searched:
        rng = np.random.default_rng(options.seed)
        for _ in range(options.random_starts):
            den_params = _random_den_params(problem, rng)
            for tau in delays:
                num, cost = problem.projected(den_params, tau)
                scored.append((cost, problem.pack(num, den_params, tau)))
    scored.sort(key=lambda item: item[0])
    return scored


def _local_search(problem: _Problem, x0: NDArray, max_nfev: int | None = None) -> tuple[NDArray, float, int]:
    r"""Levenberg–Marquardt (MINPACK) from ``x0`` with the analytic Jacobian.

    With ``max_nfev`` it is a short screening search with MINPACK's tolerances; without, it
    converges to a relative step of :data:`CONVERGED_TOLERANCE`.

    LM takes no bounds, so a free delay is searched as :math:`\tau = \tau_{max}\sin^2 u`,
    which keeps it inside :math:`[0, \tau_{max}]` for every u.
    """
    if x0.size == 0:
        return x0, 0.5 * float(np.sum(problem.residual(x0) ** 2)), 1
    free = problem.structure.delay_is_free
    tau_max = problem.max_delay_s

    def to_x(z: NDArray) -> NDArray:
        if not free:
            return z
        return np.concatenate([z[:-1], [tau_max * np.sin(z[-1]) ** 2]])

    def jacobian(z: NDArray) -> NDArray:
        j = problem.jacobian(to_x(z))
        if free:
            j[:, -1] *= tau_max * np.sin(2 * z[-1])
        return j

    z0 = x0.copy()
    if free:
        # off the ends, where dτ/du = 0 would pin τ
        z0[-1] = np.clip(np.arcsin(np.sqrt(np.clip(x0[-1] / tau_max, 0.0, 1.0))), 1e-3, np.pi / 2 - 1e-3)
    result = least_squares(
        lambda z: problem.residual(to_x(z)),
        z0,
        jac=jacobian,
        method="lm",
        x_scale="jac",
        max_nfev=max_nfev or 100 * (x0.size + 1),
        **({} if max_nfev else {"xtol": CONVERGED_TOLERANCE}),
    )
    x = to_x(result.x)
    if not problem.allow_unstable:
        x[problem.m1 : problem.m1 + problem.n] = np.clip(x[problem.m1 : problem.m1 + problem.n], -LOG_BOUND, LOG_BOUND)
    return x, 0.5 * float(np.sum(problem.residual(x) ** 2)), int(result.nfev)


def _lmfit_polish(problem: _Problem, x: NDArray) -> tuple[NDArray, NDArray | None, bool, int, str]:
    """lmfit's trust-region least squares from the converged search, for its covariance.

    Only the delay is bounded (to its search range, which lmfit hands to scipy as it is; a delay
    at 0 keeps its standard error). Without a delay scipy runs its unbounded trust-region solver,
    about 1.5× faster than the bounded one here, and unlike MINPACK through lmfit it gives a
    covariance at every exit. A polish that takes a denominator parameter out of its range, or
    makes the fit worse, is not taken.
    """
    names = [f"n{k}" for k in range(problem.m1)] + problem.den_parameter_names()
    if not names and not problem.structure.delay_is_free:
        return x, None, True, 1, "no free parameters"
    params = lmfit.Parameters()
    for name, value in zip(names, x[: len(names)], strict=True):
        params.add(name, value=float(value))
    if problem.structure.delay_is_free:
        names.append("tau")
        params.add("tau", value=float(np.clip(x[-1], 0.0, problem.max_delay_s)), min=0.0, max=problem.max_delay_s)

    def values(p: lmfit.Parameters) -> NDArray:
        return np.array([p[name].value for name in names])

    with np.errstate(invalid="ignore"):  # lmfit takes sqrt of a singular covariance's negative diagonal
        result = lmfit.minimize(
            lambda p: problem.residual(values(p)),
            params,
            method="least_squares",
            jac=lambda p: problem.jacobian(values(p)),
            max_nfev=20 * (len(names) + 1),
        )
    polished = values(result.params)
    lower, upper = problem.bounds()
    inside = bool(np.all(polished >= lower) and np.all(polished <= upper))
    if not inside or np.sum(problem.residual(polished) ** 2) > np.sum(problem.residual(x) ** 2):
        polished = x
    covariance = getattr(result, "covar", None)
    return polished, covariance, bool(result.success), int(result.nfev), str(result.message)


def _reported(problem: _Problem, x: NDArray) -> tuple[list[str], NDArray, NDArray]:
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


def _coefficient_jacobian(problem: _Problem, x: NDArray) -> NDArray:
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


def _parameters(
    problem: _Problem, x: NDArray, covariance: NDArray | None
) -> tuple[tuple[FittedParameter, ...], NDArray | None]:
    names, values, jacobian = _reported(problem, x)
    if covariance is None:
        return tuple(FittedParameter(n, float(v), None) for n, v in zip(names, values, strict=True)), None
    physical = jacobian @ covariance @ jacobian.T  # the delta method
    stderr = np.sqrt(np.maximum(np.diag(physical), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        correlation = physical / np.outer(stderr, stderr)
    correlation = np.where(np.isfinite(correlation), correlation, 0.0)
    parameters = tuple(FittedParameter(n, float(v), float(e)) for n, v, e in zip(names, values, stderr, strict=True))
    return parameters, np.clip(correlation, -1.0, 1.0)


def band_grid(omega: ArrayLike, points: int = 80) -> NDArray[np.float64]:
    """Log-spaced frequencies from half the lowest to twice the highest data frequency."""
    w = np.asarray(omega, dtype=float)
    w = w[w > 0]
    return np.geomspace(w.min() / 2.0, w.max() * 2.0, points)


def _band(problem: _Problem, x: NDArray, covariance: NDArray) -> ResponseBand:
    omega = band_grid(problem.omega)
    h, derivatives = problem.model_derivatives(x, omega)
    magnitude = np.abs(h)
    d_magnitude = (np.conj(h)[:, None] * derivatives).real / magnitude[:, None]
    d_phase = (derivatives / h[:, None]).imag
    magnitude_var = np.einsum("ij,jk,ik->i", d_magnitude, covariance, d_magnitude)
    phase_var = np.einsum("ij,jk,ik->i", d_phase, covariance, d_phase)
    return ResponseBand(
        omega=omega,
        magnitude=problem.gain_scale * magnitude,
        magnitude_stderr=problem.gain_scale * np.sqrt(np.maximum(magnitude_var, 0.0)),
        phase_deg=np.degrees(np.unwrap(np.angle(h))),
        phase_stderr_deg=np.degrees(np.sqrt(np.maximum(phase_var, 0.0))),
    )


def _delay_warnings(problem: _Problem, covariance: NDArray | None, tau: float) -> list[str]:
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


def _pole_warnings(omega: NDArray, model: TransferFunction) -> list[str]:
    """Say which poles lie more than :data:`OUT_OF_BAND` times outside the data's frequencies.

    Above the band such a pole only adds a small phase lag (≈ ω/|p|), which trades with the delay
    and the gain; below it, the data see only its asymptote. Either way the data cannot place it.
    """
    low, high = float(omega.min()), float(omega.max())
    messages = []
    for pole, natural, _ in natural_frequencies(model.poles()):
        if low / OUT_OF_BAND <= natural <= OUT_OF_BAND * high:
            continue
        above = natural > high
        where = f"{natural / high:.3g}× above the highest" if above else f"{low / natural:.3g}× below the lowest"
        name = f"{pole.real:.4g} ± {pole.imag:.4g}j" if pole.imag else f"{pole.real:.4g}"
        messages.append(
            f"the pole {name} (ωn {natural:.4g} rad/s) lies {where} data frequency ({low:.3g}–{high:.3g} rad/s): "
            "the data cannot place it, and a structure with fewer poles may fit as well"
        )
    return messages


def default_max_delay(omega: ArrayLike) -> float:
    """Upper end of the delay search: one full period of phase at the highest frequency, 2π/ω_max."""
    return float(2.0 * np.pi / np.max(omega))


def fit_rational(
    omega: ArrayLike,
    response: ArrayLike,
    structure: Structure,
    options: FitOptions | None = None,
    weights: ArrayLike | None = None,
    initial: TransferFunction | None = None,
) -> FitResult:
    """Fit :math:`e^{-\\tau s}N(s)/D(s)` of the given structure to complex samples.

    Parameters
    ----------
    omega
        Frequencies in rad/s, shape (N,), all > 0; repeated values (several amplitudes) allowed.
    response
        Complex samples :math:`G(j\\omega_i)`, shape (N,), output unit per rad.
    structure
        Orders and delay; see :class:`ident.fit.structure.Structure`.
    options
        Method, refinement, stability and search settings; see :class:`FitOptions`.
    weights
        Real weights :math:`w_i > 0` per sample, shape (N,); default 1.
    initial
        A model of the same structure to start from instead of the linear and random starts: a
        local refit, e.g. of a fit to nearly the same data. Leave-one-frequency-out
        cross-validation refits so, which keeps each fold in the full fit's basin and makes the
        scores independent of the method.

    Raises
    ------
    ModelSpecError
        if the structure has more real parameters than the data can determine.
    FitError
        if the result is non-finite, or unstable where stability is enforced.
    """
    options = options or FitOptions()
    w = np.asarray(omega, dtype=float)
    g = np.asarray(response, dtype=complex)
    distinct = np.unique(w).size
    if structure.n_real_parameters > 2 * distinct:
        raise ModelSpecError(
            f"too few points for the model order: {structure.describe()} has {structure.n_real_parameters} real "
            f"parameters, but {distinct} frequencies determine at most {2 * distinct}"
        )
    row_weights = np.ones(w.size) if weights is None else np.asarray(weights, dtype=float)
    if row_weights.shape != w.shape or not np.all(np.isfinite(row_weights)) or np.any(row_weights <= 0):
        raise ModelSpecError("weights must be finite, > 0 and one per data row")
    row_weights = row_weights / np.sqrt(np.mean(row_weights**2))
    max_delay = options.max_delay_s if options.max_delay_s is not None else default_max_delay(w)
    problem = _Problem(w, g, row_weights, structure, max_delay, options.allow_unstable)
    delays = _delay_grid(problem)
    if initial is None:
        starts = _starts(problem, options, delays)
    else:
        x0 = problem.from_physical(initial)
        starts = [(0.5 * float(np.sum(problem.residual(x0) ** 2)), x0)]
    nfev = len(starts)
    x, cost = starts[0][1], starts[0][0]
    covariance, success, message = None, True, "best linear start, not refined"
    if options.refine:
        # short searches from the best starts pick the basin; the best one is then converged
        # (a single start has no basin to pick)
        for _, x0 in starts[: options.local_searches] if len(starts) > 1 else []:
            candidate, candidate_cost, used = _local_search(problem, x0, SCREENING_NFEV)
            nfev += used
            if candidate_cost < cost:
                x, cost = candidate, candidate_cost
        x, cost, used = _local_search(problem, x)
        nfev += used
        message = "converged local search, no covariance asked for"
        if options.uncertainty:
            x, covariance, success, used, message = _lmfit_polish(problem, x)
            nfev += used
        cost = 0.5 * float(np.sum(problem.residual(x) ** 2))
    order = problem.section_order(x)
    x = x[order]
    covariance = None if covariance is None else covariance[np.ix_(order, order)]
    if structure.delay_is_free and x[-1] < 1e-5 * problem.max_delay_s:
        x[-1] = 0.0  # at the bound: the search floor (u ≥ 1e-3 gives τ ≈ 1e-6 τmax) is not a delay
    num, den, tau = problem.physical(x)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise FitError(f"the fit of {structure.describe()} produced non-finite coefficients")
    model = TransferFunction(num, den, tau, problem.parallel_form(x))
    if structure.den_order and not options.allow_unstable and not model.is_stable():
        raise FitError(f"the fit of {structure.describe()} produced an unstable denominator")
    parameters, correlation = _parameters(problem, x, covariance)
    return FitResult(
        model=model,
        structure=structure,
        options=options,
        parameters=parameters,
        correlation=correlation,
        band=None if covariance is None else _band(problem, x, covariance),
        success=success,
        nfev=nfev,
        message=message,
        starts=len(starts),
        delay_grid_s=delays if structure.delay_is_free else None,
        cost=cost * problem.gain_scale**2,
        warnings=tuple(_delay_warnings(problem, covariance, tau) + _pole_warnings(w, model)),
    )
