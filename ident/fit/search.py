"""One bounded Levenberg–Marquardt search, for every fitter of the package.

Every nonlinear fit in ``ident`` (one channel's rational model, a group's shared poles) ends in
the same problem: minimise :math:`\\tfrac12\\lVert r(x)\\rVert^2` over a box
:math:`l \\le x \\le u`, from a start, with the Jacobian :math:`J = \\partial r/\\partial x`. This
module solves it by a projected Levenberg–Marquardt method (Kanzow, Yamashita & Fukushima 2004,
doi:10.1016/j.cam.2004.02.013). At each iterate the *free* parameters are those not held by a
bound, a parameter being held when it sits on a bound and the gradient
:math:`g = J^T r` pushes it outwards. The step solves, over the free parameters,

.. math:: \\min_\\delta\\ \\lVert J_F\\,\\delta + r\\rVert^2 + \\lambda\\lVert D\\delta\\rVert^2,
          \\qquad D = \\mathrm{diag}\\,\\lVert J_{F,i}\\rVert,

and the new point is projected onto the box. A step that lowers the cost is taken and λ shrinks
(Nielsen's rule); one that does not is refused and λ grows.

Why not MINPACK behind a change of variables: with :math:`x = l + (u-l)\\sin^2 v` a parameter
that the data push onto a bound creeps towards it, since :math:`dx/dv \\to 0` there. Such
searches spent their whole budget without converging, and where they stopped depended on the
last bits of the arithmetic, so another CPU gave other digits. Here a parameter that reaches a
bound is set on it exactly, and the search converges on the others.

A converging search has two stages. Gauss–Newton drops :math:`\\sum_i r_i\\nabla^2 r_i` from
the Hessian, so where the residual stays large at the optimum (loads that change with amplitude
leave one) Levenberg–Marquardt converges linearly, and slowly along a valley. Once it is near the
optimum and slow, damped Newton steps take over, with the whole Hessian from central differences
of the gradient (:func:`_newton`); they converge quadratically. They take over too where
Levenberg–Marquardt creeps: its steps are those its model predicts, but each gains next to
nothing, because the residual's own curvature (a delay on a large residual) dwarfs
Gauss–Newton's: 16 such searches of ``ident fit --all`` ran their whole budget of 100 (P + 1)
evaluations. Handing over after :data:`CREEP_STEPS` of those steps, the converging searches of
``ident fit --all`` took 9 244 evaluations of r where they took 16 601, and ended at the same
optima (every shipped model the same bytes). Where Newton does not converge from where
Levenberg–Marquardt crept, Levenberg–Marquardt goes on with what is left of its budget, as it
would have without handing over, and Newton ends the search again. The Jacobian may drop
second-order terms (Kaufman's variable projection does) as long as :math:`J^T r` is the exact
gradient, which the stationarity test and the Newton stage rest on.

The search has converged when the largest cosine between r and a free column of J is at most
:data:`GTOL` (the first-order optimality condition, scale-free, as MINPACK's ``gtol``), or,
where round-off keeps an ill-conditioned problem above that, when no step improves on a point
whose cosine is at most :data:`STATIONARY_GTOL`. A search that runs out of steps before either
(two modes merging, a pole drifting off along a valley) reports that it did not converge, and
its callers do not write the numbers that would rest on where it happened to stop. Scales: a
bounded parameter's is its range; an unbounded one's, max(|x|, 1).

A search is written as a generator of its requests (r at a point, J there, the gradients of the
Newton stage's Hessian) and is sent each answer. :func:`least_squares_in_box` answers them by
calls; :func:`searches_in_lockstep` runs several searches side by side and answers each round's
requests in one call of a model that evaluates many points at once: the same steps, fewer calls.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Sequence
from typing import NamedTuple, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

__all__ = [
    "REPEAT_RTOL",
    "SearchResult",
    "first_least",
    "found_twice",
    "least_squares_in_box",
    "optimality",
    "searches_in_lockstep",
]

#: A converging search ends when the optimality cosine is at most this; a screening search,
#: which only picks a basin, at most SCREENING_GTOL. Where no step improves on a point whose
#: cosine is within STATIONARY_GTOL (round-off in an ill-conditioned problem keeps some from
#: going lower), it has converged as far as the arithmetic can tell. That bound sits well above
#: where round-off leaves such points: at 1e-8, one held-out fold of kerosene pitch (a real pole
#: on its bound) ended at a cosine of 1.7e-14 under one CPU's BLAS kernel and 1.3e-8 under
#: another's, at the same cost to 1e-14, and the candidate was kept on one CPU and rejected on the
#: other.
GTOL = 1e-13
SCREENING_GTOL = 1e-8
STATIONARY_GTOL = 1e-6
#: Levenberg–Marquardt stalls when a taken step changes the cost by less than FTOL (relative) and
#: every parameter by less than XTOL of its scale; the Newton stage then takes over.
FTOL = 1e-13
XTOL = 1e-11
#: Budget of the Levenberg–Marquardt stage of a converging search, × (P + 1) evaluations.
LM_BUDGET = 100
#: Levenberg–Marquardt hands over to the Newton stage once the optimality cosine is below
#: NEWTON_SWITCH and falls by less than SLOW_RATE per step, or once a step's predicted gain is
#: below ROUND_OFF of the cost, which the cost cannot resolve.
NEWTON_SWITCH = 1e-4
SLOW_RATE = 0.1
ROUND_OFF = 1e-14
#: It also hands over after CREEP_STEPS steps in a row that its model predicted well (the gain
#: ratio above CREEP_RATIO) and that each lowered the cost by less than CREEP (relative): far
#: from the optimum too, where the residual's own curvature dwarfs Gauss–Newton's (a delay on a
#: large residual), its steps are right but tiny, and it would creep through its whole budget.
CREEP = 1e-4
CREEP_RATIO = 0.75
CREEP_STEPS = 3
#: The Newton stage: at most this many steps, its Hessian by central differences of the gradient
#: with steps of NEWTON_STEP times each parameter's scale, and the range of its damping μ.
NEWTON_STEPS = 30
NEWTON_STEP = 1e-6
NEWTON_DAMPING_MIN = 1e-8
NEWTON_DAMPING_MAX = 1e8
#: The range of λ (the free columns of J scaled to unit norm): below, the step is Gauss–Newton's to
#: round-off; beyond, no step can lower the cost any more.
LAMBDA_MIN = 1e-16
LAMBDA_MAX = 1e16
#: A multi-start fit's converged searches reach the same optimum where their costs agree to this
#: (relative): a search effort above 1 converges its screened starts until two do (:func:`found_twice`).
REPEAT_RTOL = 1e-9
#: A Jacobian with this many rows or more is reduced by QR before its SVD (:func:`_rotated_svd`):
#: from about 800 rows of a few columns that is the faster route (measured: 137 µs against 170 at
#: 1 155 × 6, a dense choice's fold; 102 against 55 at 72 × 6, sparse data's largest).
TALL_ROWS = 1024


class SearchResult(NamedTuple):
    """Where a search stopped: parameters, cost ½‖r‖², evaluations of r, and whether it converged
    (its optimality cosine is at most ``gtol``; a screening search that ran out of budget has not)."""

    x: NDArray
    cost: float
    nfev: int
    converged: bool


try:  # numpy's own thin SVD, under its public wrapper (_thin_svd)
    from numpy.linalg._umath_linalg import svd_s as _SVD_UFUNC
except ImportError:  # pragma: no cover - another numpy's layout: its public function serves
    _SVD_UFUNC = None

#: A search's requests (:func:`_search`): r at a point, J at the point of the last r, or the
#: gradients at several points (the Newton stage's Hessian), each with its point or points.
_RESIDUAL, _JACOBIAN, _GRADIENTS = "residual", "jacobian", "gradients"
Request = tuple[str, NDArray]
#: What a model keeps of a point where r was found, for J at the same point (:class:`Evaluator`).
State = TypeVar("State")
Result = TypeVar("Result")


class _Bounds(NamedTuple):
    lower: NDArray
    upper: NDArray

    def project(self, x: NDArray) -> NDArray:
        return np.minimum(np.maximum(x, self.lower), self.upper)

    def free(self, x: NDArray, gradient: NDArray) -> NDArray:
        """The parameters not held by a bound: one is held when it sits on a bound and the
        gradient pushes it outwards."""
        held = ((x <= self.lower) & (gradient > 0)) | ((x >= self.upper) & (gradient < 0))
        return ~held

    def scales(self, x: NDArray) -> NDArray:
        """A bounded parameter's range; an unbounded one's max(|x|, 1)."""
        span = self.upper - self.lower
        return np.where(np.isfinite(span), span, np.maximum(np.abs(x), 1.0))


def found_twice(costs: Sequence[float]) -> bool:
    """Whether two of the converged searches' ``costs`` reach the least to within :data:`REPEAT_RTOL`.

    Examples
    --------
    >>> found_twice([2.0, 1.0, 1.0 + 1e-12]), found_twice([2.0, 1.0])
    (True, False)
    """
    least = min(costs)
    return sum(cost - least <= REPEAT_RTOL * least for cost in costs) >= 2


def first_least(costs: Sequence[float]) -> int:
    """The first of the converged searches' ``costs`` within :data:`REPEAT_RTOL` of the least: where
    the first search's optimum is found again, the fit is the one that search alone gave.

    Examples
    --------
    >>> first_least([1.0 + 1e-12, 2.0, 1.0])
    0
    """
    least = min(costs)
    return next(k for k, cost in enumerate(costs) if cost - least <= REPEAT_RTOL * least)


def optimality(jacobian: NDArray, residual: NDArray, free: NDArray) -> float:
    """The largest cosine between r and a free column of J: 0 at a stationary point."""
    if not free.any():
        return 0.0
    columns = jacobian[:, free]
    return _cosine(columns, _column_norms(columns), residual)


def _column_norms(columns: NDArray) -> NDArray:
    """Each column's norm, 1 for a zero column (the scale that leaves it as it is)."""
    norms = np.sqrt(np.add.reduce(columns * columns, axis=0))  # np.linalg.norm's arithmetic, without its overhead
    if not np.logical_and.reduce(norms):
        norms[norms == 0] = 1.0
    return norms


def _cosine(columns: NDArray, norms: NDArray, residual: NDArray) -> float:
    """:func:`optimality` from the free columns and their :func:`_column_norms`."""
    r_norm = math.sqrt(float(residual.dot(residual)))  # as np.linalg.norm finds it
    if r_norm == 0.0:
        return 0.0
    return float(np.maximum.reduce(np.abs(columns.T @ residual) / norms) / r_norm)


def least_squares_in_box(
    residual: Callable[[NDArray], NDArray],
    jacobian: Callable[[NDArray], NDArray],
    x0: ArrayLike,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    max_nfev: int | None = None,
    gtol: float | None = None,
    gradients: Callable[[NDArray], NDArray] | None = None,
) -> SearchResult:
    """Minimise :math:`\\tfrac12\\lVert r(x)\\rVert^2` subject to ``lower ≤ x ≤ upper``.

    Parameters
    ----------
    residual
        r(x), shape (M,), real.
    jacobian
        ∂r/∂x at x, shape (M, P); called only after ``residual`` at the same x. It may drop
        second-order terms as long as :math:`J^T r` is the exact gradient.
    x0
        Start, shape (P,); projected onto the box.
    lower, upper
        Bounds, shape (P,); ±inf (the default) for none.
    max_nfev
        A screening search: Levenberg–Marquardt alone, with this budget of evaluations of r.
        None (the default) converges: Levenberg–Marquardt, then Newton steps where it stalls.
    gtol
        The optimality cosine at which the search has converged (default :data:`GTOL`, or
        :data:`SCREENING_GTOL` for a screening search).
    gradients
        :math:`g = J^T r` at each row of an array of points (K, P), shape (K, P): the Newton
        stage's Hessian takes 2P of them at once, where together they cost less than a call of r
        and J each; default ``jacobian(x).T @ residual(x)`` at each point in turn.

    Returns
    -------
    SearchResult

    Examples
    --------
    The line through (0, 1), (1, 2), (2, 2.9), with its slope held below 0.8:

    >>> import numpy as np
    >>> t, y = np.array([0.0, 1.0, 2.0]), np.array([1.0, 2.0, 2.9])
    >>> fit = least_squares_in_box(lambda x: x[0] + x[1] * t - y,
    ...                            lambda x: np.stack([np.ones(3), t], axis=1),
    ...                            [0.0, 0.0], upper=[np.inf, 0.8])
    >>> fit.converged, round(float(fit.x[1]), 12)
    (True, 0.8)
    """
    x, bounds, budget, gtol = _search_setup(x0, lower, upper, max_nfev, gtol)
    return _answered(_search(x, bounds, budget, gtol, max_nfev is not None), residual, jacobian, gradients)


class Evaluator(Protocol[State]):
    """What :func:`searches_in_lockstep` asks of a model: r, J and g = Jᵀr at the next points of
    several searches at once, each row of ``points`` that of the search ``searches[k]``."""

    def residuals(self, points: NDArray, searches: Sequence[int]) -> list[tuple[NDArray, State]]:
        """r at each point, with what :meth:`jacobians` needs at the same point."""
        ...

    def jacobians(self, points: NDArray, states: Sequence[State], searches: Sequence[int]) -> list[NDArray]:
        """J at each point, where :meth:`residuals` gave ``states``."""
        ...

    def gradients(self, points: NDArray, searches: Sequence[int]) -> NDArray:
        """g = Jᵀr at each point, shape (K, P)."""
        ...


def searches_in_lockstep(
    evaluator: Evaluator[State],
    starts: Sequence[NDArray],
    lower: Sequence[NDArray],
    upper: Sequence[NDArray],
    max_nfev: int | None = None,
) -> list[SearchResult]:
    """``least_squares_in_box(residual_k, jacobian_k, starts[k], lower[k], upper[k], max_nfev,
    gradients=gradients_k)`` for each k, with r, J and g of search k those of ``evaluator``: the
    same searches, the same numbers, run in lockstep.

    Where r is cheap, a call costs more in dispatch than in arithmetic, and a model can evaluate
    K points at once for less than K calls: the folds of a cross-validation, refitting one
    structure to nearly the same data, evaluate alike. So each round asks for r at every search's
    next point in one call, then for J at the points of the searches that took their step, then
    for the gradients of the Newton stages' Hessians, each in one call. A search's steps depend
    only on what it is answered, so running beside others changes none of them.
    """
    searches = [
        _search(*_search_setup(x0, low, high, max_nfev, None), max_nfev is not None)
        for x0, low, high in zip(starts, lower, upper, strict=True)
    ]
    results: list[SearchResult | None] = [None] * len(searches)
    wanted = {k: next(search) for k, search in enumerate(searches)}  # each asks for r first
    states: dict[int, State] = {}
    while wanted:
        for kind in (_RESIDUAL, _JACOBIAN, _GRADIENTS):
            # one call per kind and number of parameters: points of one size stack
            batches: dict[int, list[int]] = {}
            for k, (asked, x) in wanted.items():
                if asked == kind:
                    batches.setdefault(x.shape[-1], []).append(k)
            for batch in batches.values():
                answers = _answers(evaluator, kind, batch, [wanted[k][1] for k in batch], states)
                for k, answer in zip(batch, answers, strict=True):
                    try:
                        wanted[k] = searches[k].send(answer)
                    except StopIteration as stop:
                        results[k] = stop.value
                        del wanted[k]
    return [result for result in results if result is not None]


def _answers(
    evaluator: Evaluator[State], kind: str, batch: list[int], asked: list[NDArray], states: dict[int, State]
) -> list[NDArray]:
    """The evaluator's answers to the requests of ``kind`` of the searches ``batch``, at their
    points ``asked``, in one call; a residual's state is kept in ``states`` for the Jacobian."""
    if kind == _RESIDUAL:
        evaluated = evaluator.residuals(np.array(asked), batch)
        states.update((k, state) for k, (_, state) in zip(batch, evaluated, strict=True))
        return [r for r, _ in evaluated]
    if kind == _JACOBIAN:  # J is asked for only where r was just found
        return evaluator.jacobians(np.array(asked), [states[k] for k in batch], batch)
    # each search asks for several points' gradients: one call for all of them
    owners = [k for k, points in zip(batch, asked, strict=True) for _ in points]
    gradients = evaluator.gradients(np.concatenate(asked), owners)
    ends = np.cumsum([len(points) for points in asked]).tolist()
    return [gradients[end - len(points) : end] for end, points in zip(ends, asked, strict=True)]


def _search_setup(
    x0: ArrayLike, lower: ArrayLike | None, upper: ArrayLike | None, max_nfev: int | None, gtol: float | None
) -> tuple[NDArray, _Bounds, int, float]:
    """The start projected onto the box, the box, the budget of evaluations and the optimality
    cosine of :func:`least_squares_in_box`."""
    x = np.asarray(x0, dtype=float).copy()
    size = x.size
    bounds = _Bounds(
        np.full(size, -np.inf) if lower is None else np.asarray(lower, dtype=float),
        np.full(size, np.inf) if upper is None else np.asarray(upper, dtype=float),
    )
    budget = max_nfev or LM_BUDGET * (size + 1)
    gtol = gtol if gtol is not None else (GTOL if max_nfev is None else SCREENING_GTOL)
    return bounds.project(x), bounds, budget, gtol


def _answered(
    steps: Generator[Request, NDArray, Result],
    residual: Callable[[NDArray], NDArray],
    jacobian: Callable[[NDArray], NDArray],
    gradients: Callable[[NDArray], NDArray] | None = None,
) -> Result:
    """What a search's ``steps`` return, each of their requests answered by a call: r, J, or
    the gradients at several points (``gradients``; default ``jacobian(x).T @ residual(x)`` at each)."""

    def answer(kind: str, x: NDArray) -> NDArray:
        if kind == _RESIDUAL:
            return residual(x)
        if kind == _JACOBIAN:
            return jacobian(x)
        if gradients is not None:
            return gradients(x)
        return np.array([_gradient(residual, jacobian, point) for point in x])

    try:
        request = next(steps)
        while True:
            request = steps.send(answer(*request))
    except StopIteration as stop:
        return stop.value


def _gradient(residual: Callable[[NDArray], NDArray], jacobian: Callable[[NDArray], NDArray], x: NDArray) -> NDArray:
    """g = Jᵀr at x, r found first (J is asked for only where r was just found)."""
    r = residual(x)
    return jacobian(x).T @ r


def _search(
    x: NDArray, bounds: _Bounds, budget: int, gtol: float, screening: bool
) -> Generator[Request, NDArray, SearchResult]:
    """The search of :func:`least_squares_in_box` from x (in the box), as the generator of its
    requests (:func:`_levenberg_marquardt`): Levenberg–Marquardt, then, unless ``screening``,
    the Newton stage where it stalls."""
    nfev, creep = 0, True
    while True:
        start, crept = yield from _levenberg_marquardt(x, bounds, budget - nfev, gtol, not screening, creep)
        nfev += start.nfev
        if start.converged or screening:
            return start._replace(nfev=nfev)
        newton = yield from _newton(start.x, bounds, gtol)
        nfev += newton.nfev
        if newton.converged or not crept or nfev >= budget:
            return newton._replace(nfev=nfev)
        # Newton did not converge from where Levenberg–Marquardt crept: it creeps on, with what is
        # left of its budget, as it would have without handing over, and Newton ends it
        x, creep = newton.x, False


def _levenberg_marquardt(
    x: NDArray,
    bounds: _Bounds,
    budget: int,
    gtol: float,
    hand_over: bool,
    creep: bool = True,
) -> Generator[Request, NDArray, tuple[SearchResult, bool]]:
    """The projected Levenberg–Marquardt stage (see the module docstring), and whether it handed
    over because it crept; ``converged`` is False where it ran out of budget or stalled, or,
    with ``hand_over``, where it converges too slowly near the optimum (:data:`NEWTON_SWITCH`)
    or, with ``creep`` too, where it creeps (:data:`CREEP`).

    The free columns of J are scaled to unit norm (D = diag ‖J_i‖), so one singular value
    decomposition :math:`J D^{-1} = U S V^T` per iterate gives the step for every λ tried there:
    :math:`D\\delta = -V\\,\\mathrm{diag}(s_i/(s_i^2 + \\lambda))\\,U^T r`.

    A generator: it yields each request, ``(_RESIDUAL, x)`` or ``(_JACOBIAN, x)`` (J only at the
    point of the last r), and is sent the answer, so that one search (:func:`_answered`) and
    several in lockstep (:func:`searches_in_lockstep`) take the same steps.
    """
    r = yield _RESIDUAL, x
    nfev = 1
    cost = 0.5 * float(r @ r)
    if x.size == 0 or cost == 0.0:
        return SearchResult(x, cost, nfev, True), False
    j = yield _JACOBIAN, x
    damping, growth, stalled, previous, creeping = 1e-3, 2.0, False, np.inf, 0
    while True:
        free = bounds.free(x, j.T @ r)
        if not free.any() or cost == 0.0:
            return SearchResult(x, cost, nfev, True), False
        columns = j[:, free]
        norms = _column_norms(columns)  # the optimality's scale and the step's D alike
        measure = _cosine(columns, norms, r)
        if measure <= gtol:
            return SearchResult(x, cost, nfev, True), False
        # near the optimum and converging linearly (a residual that stays large): Newton's turn
        slow = hand_over and measure <= NEWTON_SWITCH and measure > SLOW_RATE * previous
        crept = hand_over and creep and creeping >= CREEP_STEPS
        if stalled or slow or crept:
            return SearchResult(x, cost, nfev, False), crept
        previous = measure
        singular, right, rotated = _rotated_svd(columns / norms, r)
        damping = max(damping, LAMBDA_MIN)
        while True:
            if nfev >= budget or damping > LAMBDA_MAX:
                return SearchResult(x, cost, nfev, False), False
            step = np.zeros(x.size)
            step[free] = -(right.T @ (singular * rotated / (singular**2 + damping))) / norms
            trial = bounds.project(x + step)
            moved = trial - x
            linear = r + j @ moved
            predicted = cost - 0.5 * float(linear @ linear)
            r_trial = yield _RESIDUAL, trial
            nfev += 1
            cost_trial = 0.5 * float(r_trial @ r_trial)
            if cost_trial < cost and predicted > 0:
                ratio = (cost - cost_trial) / predicted
                # a trusted step that gains next to nothing: Gauss–Newton's curvature, not the damping, holds it back
                creeping = creeping + 1 if ratio > CREEP_RATIO and cost - cost_trial < CREEP * cost else 0
                damping *= max(1 / 3, 1 - (2 * ratio - 1) ** 3)  # Nielsen's update
                growth = 2.0
                break
            if predicted <= ROUND_OFF * cost:
                return SearchResult(x, cost, nfev, False), False  # the cost cannot tell a better point
            damping *= growth
            growth *= 2.0
        stalled = cost - cost_trial <= FTOL * cost and bool(np.all(np.abs(moved) <= XTOL * bounds.scales(x)))
        x, r, cost = trial, r_trial, cost_trial
        j = yield _JACOBIAN, x


def _rotated_svd(scaled: NDArray, r: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    r"""S, :math:`V^T` and :math:`U^T r` of the thin SVD :math:`J D^{-1} = U S V^T` (``scaled``).

    A Jacobian of :data:`TALL_ROWS` rows or more (a dense sweep: 8·10⁴ rows of a handful of
    columns) is reduced first: :math:`J D^{-1} = QR`, then :math:`R = U_R S V^T`, so that
    :math:`U = QU_R` and :math:`U^T r = U_R^T (Q^T r)`, with :math:`Q^T r` applied from LAPACK's
    Householder reflectors (``dgeqrf``, ``dormqr``) and Q never formed: a sixth of the cost of the
    SVD of the tall matrix. Sparse data keep the SVD that they were validated with.
    """
    rows, columns = scaled.shape
    if rows < TALL_ROWS or not 0 < columns <= rows:
        left, singular, right = _thin_svd(scaled)
        return singular, right, left.T @ r
    factors, tau, _, _ = lapack.dgeqrf(scaled)
    rotated = lapack.dormqr("L", "T", factors, tau, r[:, None], lwork=max(64, columns))[0][:columns, 0]
    left, singular, right = np.linalg.svd(np.triu(factors[:columns]))
    return singular, right, left.T @ rotated


def _thin_svd(a: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``np.linalg.svd(a, full_matrices=False)``: the same numbers, from the generalised ufunc that
    it calls, without its checks and casts, which cost as much as the SVD of a search's Jacobian
    (tens of rows, a few columns). Where that is not finite (the SVD did not converge, or a is
    not finite) and where numpy does not have the ufunc, the SVD is numpy's own, which raises."""
    if _SVD_UFUNC is not None and a.dtype == np.float64:
        with np.errstate(invalid="ignore"):  # a failure is numpy's to report, below
            left, singular, right = _SVD_UFUNC(a, signature="d->ddd")
        if np.isfinite(np.add.reduce(singular)):
            return left, singular, right
    return tuple(np.linalg.svd(a, full_matrices=False))


def _newton(x: NDArray, bounds: _Bounds, gtol: float) -> Generator[Request, NDArray, SearchResult]:
    """Damped Newton steps, from where Levenberg–Marquardt handed over.

    Gauss–Newton drops :math:`\\sum_i r_i \\nabla^2 r_i` from the Hessian, so where the residual
    stays large at the optimum (a load that changes with amplitude leaves one) it converges
    linearly, and slowly along a valley that the data barely bend. Here the whole Hessian is
    taken, by central differences of the exact gradient :math:`g = J^T r`, and the step solves
    :math:`(H + \\mu D^2)\\delta = -g` over the free parameters, D² the diagonal of JᵀJ. A step is
    taken when it lowers the cost, or, where the cost no longer resolves the difference (within
    :data:`ROUND_OFF`), when it lowers the optimality cosine; μ then shrinks tenfold (to 0, pure
    Newton), else it grows tenfold, up to :data:`NEWTON_DAMPING_MAX`. Converges quadratically
    near the optimum.

    A generator of requests, as :func:`_levenberg_marquardt` is; the Hessian's gradients are one
    request, ``(_GRADIENTS, points)``, each point counted as an evaluation.
    """
    r = yield _RESIDUAL, x
    j = yield _JACOBIAN, x
    g, nfev = j.T @ r, 1
    cost = 0.5 * float(r @ r)
    mu = 0.0
    for _ in range(NEWTON_STEPS):
        free = bounds.free(x, g)
        measure = optimality(j, r, free)
        if measure <= gtol:
            return SearchResult(x, cost, nfev, True)
        index = np.flatnonzero(free)
        steps = NEWTON_STEP * bounds.scales(x)
        # column k: the difference of the gradients at x moved up and down along parameter index[k]
        rows = np.arange(index.size)
        up, down = np.tile(x, (index.size, 1)), np.tile(x, (index.size, 1))
        up[rows, index] = np.minimum(x[index] + steps[index], bounds.upper[index])
        down[rows, index] = np.maximum(x[index] - steps[index], bounds.lower[index])
        slopes = yield _GRADIENTS, np.concatenate([up, down])
        g_up, g_down = slopes[: index.size], slopes[index.size :]
        nfev += 2 * index.size
        hessian = ((g_up[:, index] - g_down[:, index]) / (up[rows, index] - down[rows, index])[:, None]).T
        hessian = 0.5 * (hessian + hessian.T)
        diagonal = np.diag(np.maximum(np.sum(j[:, index] ** 2, axis=0), np.finfo(float).tiny))
        while True:
            try:
                factor = np.linalg.cholesky(hessian + mu * diagonal)
            except np.linalg.LinAlgError:
                factor = None  # not positive definite: more damping
            if factor is not None:
                step = _newton_step(hessian + mu * diagonal, g, x, index, bounds)
                trial = bounds.project(x + step)
                r_trial = yield _RESIDUAL, trial
                j_trial = yield _JACOBIAN, trial
                g_trial, nfev = j_trial.T @ r_trial, nfev + 1
                cost_trial = 0.5 * float(r_trial @ r_trial)
                lower = cost_trial < cost * (1 - ROUND_OFF)
                level = cost_trial <= cost * (1 + ROUND_OFF)
                if lower or (level and optimality(j_trial, r_trial, bounds.free(trial, g_trial)) < measure):
                    x, r, j, g, cost = trial, r_trial, j_trial, g_trial, cost_trial
                    mu = mu / 10 if mu > NEWTON_DAMPING_MIN else 0.0
                    break
            mu = max(10 * mu, NEWTON_DAMPING_MIN)
            if mu > NEWTON_DAMPING_MAX:
                # no step improves: stationary as far as round-off tells, if the gradient is small
                return SearchResult(x, cost, nfev, measure <= STATIONARY_GTOL)
    return SearchResult(x, cost, nfev, optimality(j, r, bounds.free(x, g)) <= gtol)


def _newton_step(matrix: NDArray, g: NDArray, x: NDArray, index: NDArray, bounds: _Bounds) -> NDArray:
    """−matrix⁻¹ g over the parameters ``index`` (matrix over ``index``, positive definite), none
    pushing a parameter on a bound outwards.

    A Newton step can point out of the box where the gradient points in; projected, it is then
    no longer a descent direction. Such a parameter is held on its bound and the step is solved
    again without it (Bertsekas 1982, doi:10.1137/0320018), until none points out.
    """
    keep = np.ones(index.size, dtype=bool)
    while keep.any():
        rows = np.flatnonzero(keep)
        step = np.zeros(x.size)
        step[index[rows]] = -np.linalg.solve(matrix[np.ix_(rows, rows)], g[index[rows]])
        outwards = ((x <= bounds.lower) & (step < 0)) | ((x >= bounds.upper) & (step > 0))
        if not outwards[index].any():
            return step
        keep &= ~outwards[index]
    return np.zeros(x.size)
