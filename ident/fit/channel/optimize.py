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
3. *lmfit* (scipy's trust-region least squares, with the same Jacobian) polishes that optimum.
   The covariance behind the standard errors, the correlations and the confidence band is
   computed at the point kept (:mod:`ident.fit.band`).

With ``refine=False`` the result is the best start: the method's poles (reflected into the
left half-plane unless unstable poles are allowed) with its least-squares numerator.

Stability is enforced by the parametrisation of :mod:`ident.fit.channel.stable`: every model tried has
its poles in the open left half-plane. ``allow_unstable=True`` lets the coefficients of the
denominator's factors take any sign.

High orders (denominator order above :data:`ident.fit.channel.problem.PARALLEL_MIN_ORDER`, numerator
order at least the denominator's − 1) are fitted and returned in parallel form (see
:class:`ident.fit.channel.problem.FitProblem`), because the coefficients of N and D cannot hold them to
round-off. The model and its Jacobian live in :mod:`ident.fit.channel.problem`; the standard errors,
the band and the warnings in :mod:`ident.fit.channel.uncertainty`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import FitError, ModelSpecError
from ident.fit.band import ResponseBand, parameter_covariance, phase_error_columns
from ident.fit.channel.linear import levy, sanathanan_koerner
from ident.fit.channel.problem import FitProblem
from ident.fit.channel.stable import reflect_unstable
from ident.fit.channel.structure import Structure
from ident.fit.channel.uncertainty import FittedParameter, delay_warnings, response_band, standard_errors
from ident.fit.channel.vector_fitting import vector_fitting
from ident.fit.credible import pole_warnings
from ident.fit.delay import default_max_delay, delay_grid
from ident.fit.memo import remembered
from ident.fit.search import LM_BUDGET, first_least, found_twice, least_squares_in_box
from ident.fit.settings import FitOptions
from ident.fit.validation import parameter_budget
from ident.models.transfer_function import TransferFunction

#: Random starts are added for low orders on sparse data, where the linear start can miss the
#: global optimum; dense data pin the linear start in the right basin.
RANDOM_START_MAX_ORDER = 6
SPARSE_MAX_FREQUENCIES = 50
SCREENING_NFEV = 40
#: Vector-fitting iterations: alone (or at high order), and as one start among the random ones of
#: the global search. On sparse, noisy channels the poles wander without settling, and the global
#: search does not need them settled; noise-free data converge in a few. Without random starts
#: (above order 6) the basin is the start's own, so vector fitting alone iterates longer.
VF_ITERATIONS = 20
VF_START_ITERATIONS = 8
#: A start whose weighted relative error is below this fits the data to round-off: the global
#: optimum (its cost is ≥ 0) can improve on it by no more, so the global search is skipped.
EXACT_START_ERROR = 1e-8
#: A stall-stopped search (``FitOptions.stop_stalled``) runs in rounds of this many × (p + 1)
#: evaluations, and stops when a round improves the cost by less than this relative amount.
STALL_ROUND = 10
STALL_IMPROVEMENT = 1e-4
#: Least damping ratio of a start's poles: a start on the imaginary axis makes the fit singular.
START_MIN_DAMPING = 1e-3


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


def _delays(problem: FitProblem) -> NDArray:
    """The fixed τ, or the grid of :func:`ident.fit.delay.delay_grid` from 0 to τ_max."""
    structure = problem.structure
    if not structure.delay_is_free:
        return np.array([structure.fixed_delay_s])
    return delay_grid(problem.max_delay_s, float(problem.omega.max()))


def _method_poles(problem: FitProblem, method: str, undelayed: NDArray, searched: bool) -> NDArray:
    """Scaled poles from a linear method applied to :math:`G e^{j\\omega\\tau}`.

    Vector fitting gives the poles themselves; Levy and SK give a denominator, whose roots are
    taken. Unless unstable poles are allowed they are reflected into the left half-plane. A start
    for the global search (``searched``) gets at most :data:`VF_START_ITERATIONS` vector-fitting
    iterations.
    """
    w, weights = problem.omega / problem.omega_scale, problem.weights
    m, n = problem.structure.num_order, problem.n
    if method == "levy":
        poles = np.roots(levy(w, undelayed, m, n, weights)[1])
    elif method == "sk":
        poles = np.roots(sanathanan_koerner(w, undelayed, m, n, weights=weights)[1])
    else:
        iterations = VF_START_ITERATIONS if searched else VF_ITERATIONS
        poles, _ = vector_fitting(w, undelayed, n, m - n, weights, iterations, stable=not problem.allow_unstable)
    return poles if problem.allow_unstable else reflect_unstable(poles, START_MIN_DAMPING)


def _random_den_params(problem: FitProblem, rng: np.random.Generator) -> NDArray:
    w = problem.omega / problem.omega_scale
    natural = np.exp(rng.uniform(np.log(w.min() / 3.0), np.log(w.max() * 3.0), size=problem.n))
    damping = rng.uniform(0.02, 1.0, size=problem.n)
    params = []
    for k in range(problem.n // 2):
        params += [2.0 * damping[k] * natural[k], natural[k] ** 2]
    if problem.n % 2:
        params.append(natural[-1])
    return np.array(params) if problem.allow_unstable else np.log(params)


def _starts(problem: FitProblem, options: FitOptions, delays: NDArray) -> list[tuple[float, NDArray]]:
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
            problem.den_params_from_poles(_method_poles(problem, method, undelayed, searched))
            for method in (methods if problem.n else [])
        ]
        for den_params in candidates or [np.zeros(0)]:
            num, cost = problem.projected(den_params, tau)
            scored.append((cost, problem.pack(num, den_params, tau)))
    scored.sort(key=lambda item: item[0])
    if problem.relative_error(scored[0][0]) <= EXACT_START_ERROR:
        return scored[:1]  # no fit has a negative cost: none can beat this start by more than its error
    if searched:
        rng = np.random.default_rng(options.seed)
        for _ in range(options.random_starts * options.search_effort):
            den_params = _random_den_params(problem, rng)
            for tau in delays:
                num, cost = problem.projected(den_params, tau)
                scored.append((cost, problem.pack(num, den_params, tau)))
    scored.sort(key=lambda item: item[0])
    return scored


def _repeat_until_least_found_twice(
    problem: FitProblem,
    screened: list[tuple[float, NDArray]],
    first: tuple[NDArray, float, bool],
    options: FitOptions,
) -> tuple[NDArray, float, int, bool]:
    """The converged search of a higher effort: after ``first`` (the best screened start's), the
    other ``screened`` points, best first, converged until two searches reach the least cost
    (:func:`ident.fit.search.found_twice`) or none is left; the first search at that least cost,
    and the evaluations the others took."""
    ranked = sorted(range(len(screened)), key=lambda k: screened[k][0])  # stable: [0] is the first's start
    found, used = [first], 0
    for k in ranked[1:]:
        if found_twice([cost for _, cost, _ in found]):
            break
        x, cost, nfev, success = _local_search(problem, screened[k][1], stall=options.stop_stalled)
        found.append((x, cost, success))
        used += nfev
    x, cost, success = found[first_least([cost for _, cost, _ in found])]
    return x, cost, used, success


def _local_search(
    problem: FitProblem, x0: NDArray, max_nfev: int | None = None, stall: bool = False
) -> tuple[NDArray, float, int, bool]:
    """The bounded Levenberg–Marquardt search (:mod:`ident.fit.search`) from ``x0``, with the
    analytic Jacobian and the bounds of :meth:`FitProblem.bounds`: parameters, cost,
    evaluations and whether it converged.

    With ``max_nfev`` it is a short screening search; without, it converges. With ``stall`` a
    converging search runs in rounds of :data:`STALL_ROUND` × (p + 1) evaluations and stops when
    a round lowers the cost by less than :data:`STALL_IMPROVEMENT` (relative): a search that
    creeps along a valley otherwise spends its whole budget there (a screening candidate of the
    automatic structure needs its basin, not its last digits).
    """
    if x0.size == 0:
        return x0, problem.cost(x0), 1, True
    lower, upper = problem.bounds()
    if max_nfev or not stall:
        result = least_squares_in_box(problem.residual, problem.jacobian, x0, lower, upper, max_nfev)
        return result.x, result.cost, result.nfev, result.converged
    used, x, cost, converged = 0, x0, float("inf"), False
    for _ in range(LM_BUDGET // STALL_ROUND):
        result = least_squares_in_box(problem.residual, problem.jacobian, x, lower, upper, STALL_ROUND * (x0.size + 1))
        used += result.nfev
        stalled = cost - result.cost <= STALL_IMPROVEMENT * result.cost
        x, cost, converged = result.x, result.cost, result.converged
        if converged or stalled:
            break
    return x, cost, used, converged


def _lmfit_polish(problem: FitProblem, x: NDArray) -> tuple[NDArray, int, str]:
    """lmfit's trust-region least squares from the converged search: the refinement the design
    card names, a second solver's look at the optimum.

    Only the delay is bounded (to its search range, which lmfit hands to scipy as it is). A
    polish that takes a denominator parameter out of its range, or makes the fit worse, is not
    taken. The covariance is computed afterwards, at the point kept, as for every fit
    (:func:`ident.fit.band.parameter_covariance`).
    """
    import lmfit  # here, not at the top: it is slow to import, and every command would pay for it at start-up

    names = [f"n{k}" for k in range(problem.m1)] + problem.den_parameter_names()
    if not names and not problem.structure.delay_is_free:
        return x, 1, "no free parameters"
    params = lmfit.Parameters()
    for name, value in zip(names, x[: len(names)], strict=True):
        params.add(name, value=float(value))
    if problem.structure.delay_is_free:
        names.append("tau")
        params.add("tau", value=float(np.clip(x[-1], 0.0, problem.max_delay_s)), min=0.0, max=problem.max_delay_s)

    def values(p: Any) -> NDArray:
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
    if not inside or problem.cost(polished) > problem.cost(x):
        # the search's optimum stays, and so must everything reported with it
        message = "lmfit polish not taken (it left the bounds or raised the cost)"
        return x, int(result.nfev), message
    return polished, int(result.nfev), "polished by lmfit (least_squares)"


@remembered  # validation refits the same reduced data many times over (ident.fit.memo)
def fit_rational(
    omega: ArrayLike,
    response: ArrayLike,
    structure: Structure,
    options: FitOptions | None = None,
    weights: ArrayLike | None = None,
    initial: TransferFunction | None = None,
    phase_sigma_rad: float | None = None,
) -> FitResult:
    """Fit :math:`e^{-\\tau s}N(s)/D(s)` of the given structure to complex samples.

    Parameters
    ----------
    omega
        Frequencies in rad/s, shape (N,), all > 0; repeated values (several amplitudes) allowed.
    response
        Complex samples :math:`G(j\\omega_i)`, shape (N,), output unit per rad.
    structure
        Orders and delay; see :class:`ident.fit.channel.structure.Structure`.
    options
        Method, refinement, stability and search settings; see :class:`FitOptions`.
    weights
        Real weights :math:`w_i > 0` per sample, shape (N,); default 1.
    initial
        A model to start from instead of the linear and random starts: a local refit, e.g. of a
        fit to nearly the same data. Only its poles and delay are used (the numerator is
        re-solved), so it needs the denominator order being fitted, not the numerator's. Leave-one-frequency-out
        cross-validation refits so: each fold stays in the full fit's basin, and the method
        enters the scores only through the full fit.
    phase_sigma_rad
        σ of the data's phase grid (:func:`ident.data.resolution.phase_sigma_rad`): a
        measurement error of each frequency's rows, in the covariance and the band
        (:mod:`ident.fit.band`); the fit itself is the same.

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
    if structure.n_real_parameters > parameter_budget(distinct):
        raise ModelSpecError(
            f"too few points for the model order: {structure.describe()} has {structure.n_real_parameters} real "
            f"parameters, but {distinct} frequencies determine at most {parameter_budget(distinct)}"
        )
    row_weights = np.ones(w.size) if weights is None else np.asarray(weights, dtype=float)
    if row_weights.shape != w.shape or not np.all(np.isfinite(row_weights)) or np.any(row_weights <= 0):
        raise ModelSpecError("weights must be finite, > 0 and one per data row")
    row_weights = row_weights / np.sqrt(np.mean(row_weights**2))
    max_delay = options.max_delay_s if options.max_delay_s is not None else default_max_delay(w)
    problem = FitProblem(w, g, row_weights, structure, max_delay, options.allow_unstable)
    delays = _delays(problem)
    if initial is None:
        starts = _starts(problem, options, delays)
    else:
        x0 = problem.from_physical(initial)
        starts = [(problem.cost(x0), x0)]
    nfev = len(starts)
    x, cost = starts[0][1], starts[0][0]
    covariance, success, message = None, True, "best linear start, not refined"
    if options.refine:
        # short searches from the best starts pick the basin; the best one is then converged
        # (a single start has no basin to pick); a higher effort converges them, best first,
        # until the least cost is found twice
        screened = []
        for _, x0 in starts[: options.local_searches * options.search_effort] if len(starts) > 1 else []:
            candidate, candidate_cost, used, _ = _local_search(problem, x0, SCREENING_NFEV)
            nfev += used
            if candidate_cost < cost:
                x, cost = candidate, candidate_cost
            screened.append((candidate_cost, candidate))
        x, cost, used, success = _local_search(problem, x, stall=options.stop_stalled)
        nfev += used
        if options.search_effort > 1 and len(screened) > 1:
            x, cost, used, success = _repeat_until_least_found_twice(problem, screened, (x, cost, success), options)
            nfev += used
        message = "converged local search" if success else "the local search stopped before it converged"
        if options.polish:
            x, used, polish_message = _lmfit_polish(problem, x)
            nfev += used
            message += f"; {polish_message}"
        if options.uncertainty:
            rounding = phase_error_columns([(problem.omega, problem.weights * problem.target)], phase_sigma_rad)
            covariance = parameter_covariance(problem.jacobian(x), problem.residual(x), rounding)
        cost = problem.cost(x)
    order = problem.section_order(x)
    x = x[order]
    covariance = None if covariance is None else covariance.reordered(order)
    matrix = None if covariance is None else covariance.matrix
    num, den, tau = problem.physical(x)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise FitError(f"the fit of {structure.describe()} produced non-finite coefficients")
    model = TransferFunction(num, den, tau, problem.parallel_form(x))
    if structure.den_order and not options.allow_unstable and not model.is_stable():
        raise FitError(f"the fit of {structure.describe()} produced an unstable denominator")
    parameters, correlation = standard_errors(problem, x, matrix)
    return FitResult(
        model=model,
        structure=structure,
        options=options,
        parameters=parameters,
        correlation=correlation,
        band=None if covariance is None else response_band(problem, x, covariance),
        success=success,
        nfev=nfev,
        message=message,
        starts=len(starts),
        delay_grid_s=delays if structure.delay_is_free else None,
        cost=cost * problem.gain_scale**2,
        warnings=tuple(delay_warnings(problem, matrix, tau) + pole_warnings(w, model)),
    )
