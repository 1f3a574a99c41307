"""The bounded least-squares search every fitter uses (ident.fit.search), on problems whose
optimum is known or can be found independently (scipy's least_squares at tight tolerances)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from ident.fit.search import GTOL, TALL_ROWS, _rotated_svd, _thin_svd, least_squares_in_box, searches_in_lockstep


def _rosenbrock(x: np.ndarray) -> np.ndarray:
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])


def _rosenbrock_jacobian(x: np.ndarray) -> np.ndarray:
    return np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])


def test_rosenbrock_converges_to_its_minimum() -> None:
    fit = least_squares_in_box(_rosenbrock, _rosenbrock_jacobian, [-1.2, 1.0])
    assert fit.converged and fit.cost == pytest.approx(0.0, abs=1e-20)
    np.testing.assert_allclose(fit.x, [1.0, 1.0], atol=1e-10)


def test_a_minimum_outside_the_box_is_held_exactly_on_its_bound() -> None:
    # unconstrained minimum (1, 1); with x0 ≤ 0.5 the constrained one is x0 = 0.5, x1 = 0.25
    fit = least_squares_in_box(_rosenbrock, _rosenbrock_jacobian, [-1.2, 1.0], upper=[0.5, 10.0])
    assert fit.converged and fit.x[0] == 0.5
    assert fit.x[1] == pytest.approx(0.25, abs=1e-12)


_T = np.linspace(0.0, 2.0, 12)
_Y = np.where(_T < 1.0, 1.0, 3.0) + 0.2 * np.sin(7 * _T)  # no exponential fits it: a large residual


def _exponential(x: np.ndarray) -> np.ndarray:
    return x[0] * np.exp(x[1] * _T) - _Y


def _exponential_jacobian(x: np.ndarray) -> np.ndarray:
    e = np.exp(x[1] * _T)
    return np.stack([e, x[0] * _T * e], axis=1)


def test_a_large_residual_problem_reaches_the_optimum_that_scipy_finds() -> None:
    """Gauss–Newton converges linearly here; the Newton stage takes the cosine to 10⁻¹³."""
    fit = least_squares_in_box(_exponential, _exponential_jacobian, [1.0, 0.1])
    reference = least_squares(_exponential, [1.0, 0.1], jac=_exponential_jacobian, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert fit.converged and fit.cost > 0.1  # far from a zero residual
    np.testing.assert_allclose(fit.x, reference.x, rtol=1e-7)  # scipy stops at a cosine of 10⁻⁹
    gradient = _exponential_jacobian(fit.x).T @ _exponential(fit.x)
    columns = np.linalg.norm(_exponential_jacobian(fit.x), axis=0)
    assert np.max(np.abs(gradient) / columns) / np.linalg.norm(_exponential(fit.x)) <= GTOL


def test_a_search_that_creeps_hands_over_to_newton_and_converges_in_a_few_evaluations() -> None:
    """r = (a cos x − 1, a sin x): ½‖r‖² = (a² + 1)/2 − a cos x, least at x = 0. Gauss–Newton's
    curvature is a², the cost's a cos x, so its steps, sin x / a, are right but a thousandth of
    Newton's: Levenberg–Marquardt alone would creep through its whole budget of 200 evaluations."""
    a = 1e3

    def residual(x: np.ndarray) -> np.ndarray:
        return np.array([a * np.cos(x[0]) - 1.0, a * np.sin(x[0])])

    def jacobian(x: np.ndarray) -> np.ndarray:
        return np.array([[-a * np.sin(x[0])], [a * np.cos(x[0])]])

    fit = least_squares_in_box(residual, jacobian, [1.0], lower=[-1.5], upper=[1.5])
    assert fit.converged and abs(fit.x[0]) < 1e-9
    assert fit.nfev <= 40
    assert fit.cost == pytest.approx(0.5 * (a - 1.0) ** 2, rel=1e-12)


def test_a_screening_search_stops_at_its_budget_and_says_so() -> None:
    fit = least_squares_in_box(_rosenbrock, _rosenbrock_jacobian, [-1.2, 1.0], max_nfev=3)
    assert not fit.converged and fit.nfev <= 3


def test_a_direction_the_data_do_not_determine_still_converges() -> None:
    # r depends on x0 + x1 only: every point of the line x0 + x1 = 1 is optimal
    fit = least_squares_in_box(
        lambda x: np.array([x[0] + x[1] - 1.0, 0.5]), lambda x: np.array([[1.0, 1.0], [0.0, 0.0]]), [3.0, -7.0]
    )
    assert fit.converged and fit.x.sum() == pytest.approx(1.0, abs=1e-12)


def test_the_same_problem_gives_the_same_bits() -> None:
    first = least_squares_in_box(_exponential, _exponential_jacobian, [1.0, 0.1])
    second = least_squares_in_box(_exponential, _exponential_jacobian, [1.0, 0.1])
    assert first.x.tobytes() == second.x.tobytes() and first.nfev == second.nfev


@pytest.mark.parametrize("dependent", [False, True])
def test_a_tall_jacobian_reduced_by_qr_gives_the_svd_step_of_the_tall_matrix(dependent: bool) -> None:
    """Past TALL_ROWS rows the step comes from the SVD of QR's triangle: the singular values and
    the Levenberg–Marquardt step of every λ are those of the SVD of the tall matrix itself, also
    where a column is zero and two are dependent (the singular values that vanish)."""
    rng = np.random.default_rng(5)
    scaled = rng.standard_normal((TALL_ROWS + 10, 4))
    if dependent:
        scaled[:, 2], scaled[:, 3] = 0.0, 2 * scaled[:, 0]
    r = rng.standard_normal(scaled.shape[0])
    left, singular, right = np.linalg.svd(scaled, full_matrices=False)
    reduced_singular, reduced_right, rotated = _rotated_svd(scaled, r)
    np.testing.assert_allclose(reduced_singular, singular, rtol=1e-12, atol=1e-12 * singular[0])
    for damping in (1e-12, 1e-3, 1.0, 1e3):
        step = right.T @ (singular * (left.T @ r) / (singular**2 + damping))
        reduced = reduced_right.T @ (reduced_singular * rotated / (reduced_singular**2 + damping))
        np.testing.assert_allclose(reduced, step, rtol=1e-9, atol=1e-12 * np.abs(step).max())
    small = scaled[: TALL_ROWS - 1]  # below the threshold: the SVD of the matrix itself
    assert np.array_equal(_rotated_svd(small, r[: TALL_ROWS - 1])[0], np.linalg.svd(small, full_matrices=False)[1])


class _Creeping:
    """Searches of r_k = (a_k cos x − 1, a_k sin x, ·) for several a_k (the creeping problem of
    :func:`test_a_search_that_creeps_hands_over_to_newton_and_converges_in_a_few_evaluations`,
    which reaches the Newton stage) and of the exponential fit, with the calls they make counted."""

    def __init__(self, problems: list[tuple]) -> None:
        self.problems, self.calls = problems, []

    def residuals(self, points: np.ndarray, searches: list[int]) -> list[tuple[np.ndarray, None]]:
        self.calls.append(("residuals", len(searches)))
        return [(self.problems[k][0](x), None) for k, x in zip(searches, points, strict=True)]

    def jacobians(self, points: np.ndarray, states: list[None], searches: list[int]) -> list[np.ndarray]:
        self.calls.append(("jacobians", len(searches)))
        return [self.problems[k][1](x) for k, x in zip(searches, points, strict=True)]

    def gradients(self, points: np.ndarray, searches: list[int]) -> np.ndarray:
        self.calls.append(("gradients", len(searches)))
        return np.array(
            [self.problems[k][1](x).T @ self.problems[k][0](x) for k, x in zip(searches, points, strict=True)]
        )


def _creeping(a: float) -> tuple:
    return (
        lambda x: np.array([a * np.cos(x[0]) - 1.0, a * np.sin(x[0])]),
        lambda x: np.array([[-a * np.sin(x[0])], [a * np.cos(x[0])]]),
    )


@pytest.mark.parametrize("max_nfev", [None, 6])
def test_searches_in_lockstep_take_each_searchs_own_steps_to_the_last_bit(max_nfev: int | None) -> None:
    """Searches run beside each other, their residuals, Jacobians and Newton gradients asked for in
    one call per round, end where each ends alone, the same bytes and evaluations: converging
    (Levenberg–Marquardt, then Newton) and screening, one held on a bound, with starts, boxes and
    problems of their own."""
    problems = [_creeping(1e3), _creeping(30.0), (_exponential, _exponential_jacobian), _creeping(1e3)]
    starts = [np.array([1.0]), np.array([-0.7]), np.array([1.0, 0.1]), np.array([1.2])]
    lower = [np.array([-1.5]), np.array([-1.5]), np.array([-np.inf, -np.inf]), np.array([0.5])]
    upper = [np.array([1.5]), np.array([1.5]), np.array([np.inf, np.inf]), np.array([1.5])]
    evaluator = _Creeping(problems)
    together = searches_in_lockstep(evaluator, starts, lower, upper, max_nfev)
    for (residual, jacobian), x0, low, high, result in zip(problems, starts, lower, upper, together, strict=True):
        alone = least_squares_in_box(residual, jacobian, x0, low, high, max_nfev)
        assert result.x.tobytes() == alone.x.tobytes() and result.cost == alone.cost
        assert (result.nfev, result.converged) == (alone.nfev, alone.converged)
    if max_nfev is None:
        assert together[3].x[0] == 0.5  # its optimum, x = 0, lies below its box
    # one call for the three searches of one parameter, one for the two-parameter search
    assert max(n for kind, n in evaluator.calls if kind == "residuals") == 3
    assert any(kind == "gradients" for kind, _ in evaluator.calls) == (max_nfev is None)


def test_the_thin_svd_is_numpys_and_raises_as_numpy_does() -> None:
    rng = np.random.default_rng(3)
    a = rng.standard_normal((30, 4))
    for ours, numpys in zip(_thin_svd(a), np.linalg.svd(a, full_matrices=False), strict=True):
        assert ours.tobytes() == numpys.tobytes()
    a[2, 1] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        _thin_svd(a)
