"""Output-error fitting of :math:`e^{-\\tau s}N(s)/D(s)` with a stable denominator.

The fit minimises the unweighted complex output error over every data row,

.. math:: \\min_{N,\\,D \\text{ stable},\\,\\tau\\ge 0}\\;
          \\sum_i \\left| e^{-j\\omega_i\\tau}\\frac{N(j\\omega_i)}{D(j\\omega_i)} - G_i \\right|^2 ,

which is the same as fitting the per-frequency complex means (see :mod:`ident.data.harmonic`).
The work is done in scaled units, :math:`\\tilde s = s/\\omega_0` with
:math:`\\omega_0 = \\sqrt{\\omega_{min}\\omega_{max}}` and the response divided by its RMS
magnitude, which keeps the normal equations well conditioned.

Three stages:

1. *Starts.* For each τ on a grid over :math:`[0, \\tau_{max}]` (or the fixed τ), a
   Sanathanan–Koerner fit of :math:`G e^{j\\omega\\tau}` with its unstable poles reflected,
   plus seeded random stable denominators spread over the data band.
2. *Global search.* From every start, a local search over the denominator and τ only. N enters
   linearly, so for given D and τ it is solved exactly by least squares (variable projection,
   Golub & Pereyra 1973, doi:10.1137/0710036). The best local optimum is kept.
3. *Refinement.* lmfit refines every parameter jointly from that optimum and supplies the
   covariance behind the standard errors.

The denominator is parametrised as in :mod:`ident.fit.stable`, so every model tried, and the
result, has all its poles in the open left half-plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import lmfit
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from ident.errors import FitError, ModelSpecError
from ident.fit.linear import sanathanan_koerner, solve_real
from ident.fit.stable import log_params_from_poles, parameter_names, stable_polynomial
from ident.fit.structure import Structure
from ident.models.transfer_function import TransferFunction

LOG_BOUND = np.log(1e8)


@dataclass(frozen=True)
class SearchSettings:
    """Settings of the global search, recorded in every fitted model."""

    delay_grid_points: int = 7
    random_starts: int = 6
    seed: int = 0
    max_delay_s: float | None = None

    def as_dict(self) -> dict[str, int | float | None]:
        return {
            "delay_grid_points": self.delay_grid_points,
            "random_starts": self.random_starts,
            "seed": self.seed,
            "max_delay_s": self.max_delay_s,
        }


@dataclass(frozen=True)
class FittedParameter:
    """A physical coefficient of the result with its standard error (None if unavailable)."""

    name: str
    value: float
    stderr: float | None


@dataclass(frozen=True)
class FitResult:
    """What a fit returns: the model and how it was found. Nothing is stored on a fitter."""

    model: TransferFunction
    structure: Structure
    parameters: tuple[FittedParameter, ...]
    success: bool
    nfev: int
    message: str
    starts: int
    max_delay_s: float
    settings: SearchSettings


class _Problem:
    """The scaled data and structure of one fit."""

    def __init__(self, omega: NDArray, response: NDArray, structure: Structure, max_delay_s: float) -> None:
        self.omega = omega
        self.structure = structure
        self.omega_scale = float(np.sqrt(omega.min() * omega.max()))
        self.gain_scale = float(np.sqrt(np.mean(np.abs(response) ** 2))) or 1.0
        self.target = response / self.gain_scale
        self.s = 1j * omega / self.omega_scale
        self.max_delay_s = max_delay_s
        self.n_den = structure.den_order
        self.powers = np.arange(structure.num_order, -1, -1)

    def delay(self, x: NDArray) -> float:
        return float(x[self.n_den]) if self.structure.delay_is_free else self.structure.fixed_delay_s

    def basis(self, den_log: NDArray, tau: float) -> NDArray[np.complex128]:
        """Columns :math:`\\tilde s^p e^{-j\\omega\\tau}/\\tilde D(\\tilde s)`, p descending."""
        den = stable_polynomial(den_log, self.n_den)
        factor = np.exp(-1j * self.omega * tau) / np.polyval(den, self.s)
        return self.s[:, None] ** self.powers[None, :] * factor[:, None]

    def projected(self, x: NDArray) -> tuple[NDArray, NDArray]:
        """Best numerator for the denominator and delay in ``x``, and the complex residual."""
        basis = self.basis(x[: self.n_den], self.delay(x))
        num = solve_real(basis, self.target)
        return num, basis @ num - self.target

    def bounds(self) -> tuple[NDArray, NDArray]:
        lower = [-LOG_BOUND] * self.n_den + ([0.0] if self.structure.delay_is_free else [])
        upper = [LOG_BOUND] * self.n_den + ([self.max_delay_s] if self.structure.delay_is_free else [])
        return np.array(lower), np.array(upper)

    def physical(self, num_scaled: NDArray, den_log: NDArray) -> tuple[NDArray, NDArray]:
        """Unscale: coefficient of :math:`s^p` is :math:`g_0\\tilde n_p\\omega_0^{n-p}` (den alike)."""
        n = self.n_den
        num = self.gain_scale * num_scaled * self.omega_scale ** (n - self.powers.astype(float))
        den = stable_polynomial(den_log, n) * self.omega_scale ** (n - np.arange(n, -1, -1, dtype=float))
        return num, den


def _real(residual: NDArray[np.complex128]) -> NDArray[np.float64]:
    return np.concatenate([residual.real, residual.imag])


def _starts(problem: _Problem, settings: SearchSettings) -> list[NDArray]:
    """Starting points ``[den log-parameters…, τ]`` for the global search (see module doc)."""
    structure = problem.structure
    if structure.delay_is_free:
        delays = np.linspace(0.0, problem.max_delay_s, settings.delay_grid_points)
    else:
        delays = np.array([structure.fixed_delay_s])
    rng = np.random.default_rng(settings.seed)
    w = problem.omega / problem.omega_scale
    band = np.log([w.min() / 3.0, w.max() * 3.0])
    starts = []
    for tau in delays:
        den_starts = []
        if problem.n_den:
            undelayed = problem.target * np.exp(1j * problem.omega * tau)
            _, den, _ = sanathanan_koerner(w, undelayed, structure.num_order, problem.n_den)
            den_starts.append(log_params_from_poles(np.roots(den)))
            for _ in range(settings.random_starts):
                natural = np.exp(rng.uniform(*band, size=problem.n_den))
                damping = rng.uniform(0.02, 1.0, size=problem.n_den)
                params = []
                for k in range(problem.n_den // 2):
                    params += [2.0 * damping[k] * natural[k], natural[k] ** 2]
                if problem.n_den % 2:
                    params.append(natural[-1])
                den_starts.append(np.log(params))
        else:
            den_starts.append(np.zeros(0))
        for den_log in den_starts:
            x = np.clip(den_log, -LOG_BOUND, LOG_BOUND)
            starts.append(np.concatenate([x, [tau]]) if structure.delay_is_free else x)
    return starts


def _global_search(problem: _Problem, settings: SearchSettings) -> tuple[NDArray, int, int]:
    """Best ``x`` over all starts, the number of starts, and the residual evaluations used."""
    starts = _starts(problem, settings)
    if starts[0].size == 0:
        return starts[0], 1, 1
    lower, upper = problem.bounds()
    best_x, best_cost, nfev = None, np.inf, 0
    for x0 in starts:
        result = least_squares(
            lambda x: _real(problem.projected(x)[1]),
            np.clip(x0, lower, upper),
            bounds=(lower, upper),
            method="trf",
            x_scale="jac",
        )
        nfev += result.nfev
        if result.cost < best_cost:
            best_x, best_cost = result.x, result.cost
    return best_x, len(starts), nfev


def _lmfit_parameters(problem: _Problem, x: NDArray, num_scaled: NDArray) -> lmfit.Parameters:
    params = lmfit.Parameters()
    for k, value in enumerate(num_scaled):
        params.add(f"n{k}", value=float(value))
    for name, value in zip(parameter_names(problem.n_den), x[: problem.n_den], strict=True):
        params.add(name, value=float(value), min=-LOG_BOUND, max=LOG_BOUND)
    if problem.structure.delay_is_free:
        params.add("tau", value=float(x[problem.n_den]), min=0.0, max=problem.max_delay_s)
    return params


def _split(problem: _Problem, values: NDArray) -> tuple[NDArray, NDArray, float]:
    m1 = problem.structure.num_order + 1
    num, den_log = values[:m1], values[m1 : m1 + problem.n_den]
    tau = float(values[m1 + problem.n_den]) if problem.structure.delay_is_free else problem.structure.fixed_delay_s
    return num, den_log, tau


def _physical_vector(problem: _Problem, values: NDArray) -> NDArray:
    num_scaled, den_log, tau = _split(problem, values)
    num, den = problem.physical(num_scaled, den_log)
    return np.concatenate([num, den[1:], [tau] if problem.structure.delay_is_free else []])


def _physical_parameters(problem: _Problem, values: NDArray, covariance: NDArray | None) -> tuple[FittedParameter, ...]:
    """Physical coefficients with standard errors by the delta method, J C Jᵀ."""
    structure = problem.structure
    names = [f"num[{k}]" for k in range(structure.num_order + 1)]
    names += [f"den[{k}]" for k in range(1, structure.den_order + 1)]
    names += ["delay_s"] if structure.delay_is_free else []
    centre = _physical_vector(problem, values)
    stderr: NDArray | list[None] = [None] * centre.size
    if covariance is not None:
        steps = 1e-6 * np.maximum(np.abs(values), 1e-3)
        jacobian = np.empty((centre.size, values.size))
        for k in range(values.size):
            delta = np.zeros_like(values)
            delta[k] = steps[k]
            jacobian[:, k] = (_physical_vector(problem, values + delta) - _physical_vector(problem, values - delta)) / (
                2 * steps[k]
            )
        variance = np.einsum("ij,jk,ik->i", jacobian, covariance, jacobian)
        stderr = np.sqrt(np.maximum(variance, 0.0))
    return tuple(
        FittedParameter(name, float(v), None if e is None else float(e))
        for name, v, e in zip(names, centre, stderr, strict=True)
    )


def default_max_delay(omega: ArrayLike) -> float:
    """Upper end of the delay search: one full period of phase at the highest frequency, 2π/ω_max."""
    return float(2.0 * np.pi / np.max(omega))


def fit_rational(
    omega: ArrayLike,
    response: ArrayLike,
    structure: Structure,
    settings: SearchSettings | None = None,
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

    Raises
    ------
    ModelSpecError
        if the structure has more real parameters than the data can determine.
    FitError
        if the optimiser returns a non-finite or unstable model.
    """
    settings = settings or SearchSettings()
    w = np.asarray(omega, dtype=float)
    g = np.asarray(response, dtype=complex)
    distinct = np.unique(w).size
    if structure.n_real_parameters > 2 * distinct:
        raise ModelSpecError(
            f"too few points for the model order: {structure.describe()} has {structure.n_real_parameters} real "
            f"parameters, but {distinct} frequencies determine at most {2 * distinct}"
        )
    max_delay = settings.max_delay_s if settings.max_delay_s is not None else default_max_delay(w)
    problem = _Problem(w, g, structure, max_delay)
    x, starts, nfev = _global_search(problem, settings)
    num_scaled, _ = problem.projected(x)

    params = _lmfit_parameters(problem, x, num_scaled)

    def residual(p: lmfit.Parameters) -> NDArray:
        values = np.array([p[name].value for name in p])
        num_s, den_log, tau = _split(problem, values)
        return _real(problem.basis(den_log, tau) @ num_s - problem.target)

    refined = lmfit.minimize(residual, params, method="least_squares")
    values = np.array([refined.params[name].value for name in refined.params])
    start_values = np.array([params[name].value for name in params])
    if np.sum(residual(refined.params) ** 2) > np.sum(residual(params) ** 2):
        values = start_values  # the refinement never makes the fit worse than the search found
    covariance = refined.covar if getattr(refined, "covar", None) is not None else None
    num_scaled, den_log, tau = _split(problem, values)
    num, den = problem.physical(num_scaled, den_log)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise FitError(f"the fit of {structure.describe()} produced non-finite coefficients")
    model = TransferFunction(num, den, tau)
    if structure.den_order and not model.is_stable():
        raise FitError(f"the fit of {structure.describe()} produced an unstable denominator")
    return FitResult(
        model=model,
        structure=structure,
        parameters=_physical_parameters(problem, values, covariance),
        success=bool(refined.success),
        nfev=int(nfev + refined.nfev),
        message=str(refined.message),
        starts=starts,
        max_delay_s=max_delay,
        settings=settings,
    )
