"""The shortcuts that make the group engine fast give the numbers of the long way round.

Each shortcut (a QR factored once per basis, the starts scored in one batch, dense data screened
on a subset of their frequencies, proportional channels sharing one factorisation, the damping
floor from a mode's neighbours) is checked against the computation it replaced.
"""

from __future__ import annotations

from importlib import import_module

import numpy as np
import pytest

from ident.fit import memo
from ident.fit.credible import minimum_damping
from ident.fit.delay import delay_grid
from ident.fit.group.model import ChannelData, ChannelPart, GroupStructure
from ident.fit.group.problem import (
    LARGE_STACK,
    SHARED_FACTOR_ROWS,
    GroupProblem,
    ProblemStack,
    _orthonormal,
    _weighted_stack,
)
from ident.fit.group.selection import without_fold
from ident.fit.least_squares import ScaledSolver, solve_scaled
from ident.fit.search import REPEAT_RTOL, least_squares_in_box

solve = import_module("ident.fit.group.solve")
problem_module = import_module("ident.fit.group.problem")

MODES = ((2.0, 0.08), (3.3, 0.15))


def _group(omega: np.ndarray, channels: int = 3, noise: float = 0.01, seed: int = 0) -> list[ChannelData]:
    """Channels sharing MODES, each its own residues and constant, with complex noise."""
    rng = np.random.default_rng(seed)
    s = 1j * omega
    data = []
    for _ in range(channels):
        g = np.full(omega.size, rng.normal(), dtype=complex)
        for wn, zeta in MODES:
            g += (rng.normal() * s + 3 * rng.normal()) / (s * s + 2 * zeta * wn * s + wn * wn)
        g *= 1 + noise * (rng.standard_normal(omega.size) + 1j * rng.standard_normal(omega.size))
        data.append(ChannelData(omega, g, np.ones(omega.size)))
    return data


@pytest.mark.parametrize("shape", [(24, 5), (12, 3), (40, 1)])
def test_the_factored_solve_is_the_least_squares_solution(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(shape[0])
    a = rng.standard_normal(shape) * np.geomspace(1e-3, 1e6, shape[1])  # columns of very different norms
    b = rng.standard_normal((shape[0], 4))
    solver = ScaledSolver(a)
    assert solver.full_rank
    expected = np.stack([solve_scaled(a, column) for column in b.T], axis=1)
    assert np.allclose(solver.solve(b), expected, rtol=1e-9, atol=0)
    assert np.allclose(solver.solve(b[:, 0]), expected[:, 0], rtol=1e-9, atol=0)
    projector = np.eye(shape[0]) - a @ np.linalg.pinv(a)
    assert np.allclose(solver.project_out(b), projector @ b, atol=1e-10)


def test_dependent_columns_take_the_minimum_norm_solution() -> None:
    """Two equal columns: the QR's R is singular, and lstsq's minimum-norm answer is given."""
    rng = np.random.default_rng(1)
    column = rng.standard_normal(10)
    a = np.stack([column, column, rng.standard_normal(10)], axis=1)
    b = rng.standard_normal(10)
    solver = ScaledSolver(a)
    assert not solver.full_rank
    assert np.allclose(solver.solve(b), solve_scaled(a, b))
    assert np.allclose(a.T @ solver.project_out(b), 0.0, atol=1e-12)


@pytest.mark.parametrize("dense", [False, True])
def test_the_batched_starts_have_the_cost_and_the_best_delay_of_each_start_alone(dense: bool) -> None:
    """Every start scored at once: its cost is :meth:`GroupProblem.cost` at the returned point, and
    its delay is the best of the grid, found here one τ at a time; on sparse data (3 amplitudes at
    6 frequencies) and dense (200 frequencies, each cost from ‖b‖² − ‖Qᵀb‖²)."""
    omega = np.geomspace(1.05, 3.14, 200) if dense else np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])
    channels = _group(omega if dense else np.repeat(omega, 3), seed=2)
    parts = [ChannelPart(True, 0, delay=True), ChannelPart(True, 1), ChannelPart(True, 0, delay=True)]
    problem = GroupProblem(channels, 1, 1, parts, 2.0, False, omega)
    assert bool(problem.shared_leads) == dense
    starts = problem.start_points()
    scored = problem.score_starts(starts)
    assert len(scored) == len(starts) == 84
    grid = delay_grid(2.0, omega.max())
    for cost, z in scored[::7]:
        # the cancellation of the dense form: an absolute error of round-off times ‖b‖², here ½ the channel count
        assert cost == pytest.approx(problem.cost(z), rel=1e-10, abs=1e-13 if dense else 0.0)
        for k in range(len(problem.delayed)):
            index = problem.n_pole_params + k
            alone = [problem.cost(np.concatenate([z[:index], [tau], z[index + 1 :]])) for tau in grid]
            # each delay's target is its own channel's: the best τ of one does not move the other's cost
            assert z[index] == grid[int(np.argmin(alone))]


def test_dense_data_find_the_modes_that_every_start_scored_on_every_row_finds(monkeypatch: pytest.MonkeyPatch) -> None:
    """2 000 frequencies: starts scored and screened on 256 of them, then converged on all, give
    the poles of the same search on every row, and the true modes to within the noise."""
    omega = np.geomspace(0.5, 8.0, 2000)
    channels = _group(omega, seed=4)
    part = ChannelPart(True, 0)
    structure = GroupStructure(2, 0, (part,) * 3, (part,) * 3)
    picked = solve.coarse_frequencies(omega)
    assert picked.size == solve.COARSE_FREQUENCIES and picked[0] == omega[0] and picked[-1] == omega[-1]
    coarse = solve.fit_group(channels, structure)
    monkeypatch.setattr(solve, "COARSE_FREQUENCIES", 10**9)
    full = solve.fit_group(channels, structure)
    for a, b in zip(coarse.modes, full.modes, strict=True):
        assert a.omega_n == pytest.approx(b.omega_n, rel=1e-8) and a.zeta == pytest.approx(b.zeta, rel=1e-6)
    for mode, (wn, zeta) in zip(coarse.modes, MODES, strict=True):
        assert mode.omega_n == pytest.approx(wn, rel=2e-3) and mode.zeta == pytest.approx(zeta, rel=3e-2)
    assert coarse.poles.converged


def test_dense_data_choose_their_structure_on_the_coarse_frequencies_and_fit_it_to_every_row(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """600 frequencies: the choice runs on the 256 coarse frequencies in 4 interleaved folds, so
    that no fold refit sees more than 3/4 of them (the choice costs the same at any N) and every
    interior one of them is predicted once; it finds the true two modes, and the chosen structure
    is fitted to every row."""
    selection = import_module("ident.fit.group.selection")
    omega = np.geomspace(0.5, 8.0, 600)
    channels = _group(omega, seed=6)
    picked = solve.coarse_frequencies(omega)
    seen: dict[str, list[int]] = {"folds": [], "fits": []}

    def recording(name: str, fit_poles):
        def fit(channels, *args, **kwargs):
            seen[name].append(channels[0].frequencies[0].size)
            return fit_poles(channels, *args, **kwargs)

        fit.each = fit_poles.each  # the folds' fits, in lockstep, recorded below
        return fit

    fit_poles_each = selection.fit_poles_each

    def folds(channel_sets, *args, **kwargs):
        seen["folds"].extend(channels[0].frequencies[0].size for channels in channel_sets)
        return fit_poles_each(channel_sets, *args, **kwargs)

    monkeypatch.setattr(selection, "fit_poles_each", folds)
    monkeypatch.setattr(solve, "fit_poles", recording("fits", solve.fit_poles))
    dense = selection.select_group(channels)
    assert dense.chosen_on == solve.COARSE_FREQUENCIES
    assert dense.folds_omega == tuple(picked[1:-1])  # each interior coarse frequency, in one fold
    left_out = [picked[1:-1][k :: selection.DENSE_FOLDS].size for k in range(selection.DENSE_FOLDS)]
    assert set(seen["folds"]) == {picked.size - n for n in left_out}
    assert len(seen["folds"]) % selection.DENSE_FOLDS == 0
    assert seen["fits"] and set(seen["fits"]) == {omega.size}  # only the chosen structure sees every row
    assert (dense.fit.structure.pairs, dense.fit.structure.reals) == (2, 0)
    assert all(c.converged for c in dense.candidates if c.structure.pairs == 2)
    full = solve.fit_group(channels, dense.fit.structure)
    assert [m.omega_n for m in dense.fit.modes] == [m.omega_n for m in full.modes]
    for mode, (wn, zeta) in zip(dense.fit.modes, MODES, strict=True):
        assert mode.omega_n == pytest.approx(wn, rel=3e-3) and mode.zeta == pytest.approx(zeta, rel=5e-2)
    # the held-out error of the truth's structure is the noise's: 1 % complex noise on each channel
    assert max(dense.chosen.cv_rel_errors) < 0.02


def test_a_dense_choice_on_the_coarse_frequencies_finds_a_mode_as_light_as_the_damping_floor_allows() -> None:
    """Three decades at 2 000 frequencies: the 256 coarse ones are 2.7 % apart, wider than the
    1.4 % half-power band of a mode with ζ = 0.007 (the credibility rule keeps ζ > 0.006 at a
    data frequency). The choice on them still finds that mode and the other, from the folds' CV."""
    selection = import_module("ident.fit.group.selection")
    omega = np.geomspace(0.1, 100.0, 2000)
    rng = np.random.default_rng(11)
    s = 1j * omega
    truth = ((2.0, 0.007), (3.3, 0.05))
    channels = []
    for _ in range(3):
        g = np.full(omega.size, rng.normal(), dtype=complex)
        for wn, zeta in truth:
            g += (rng.normal() * s + 3 * rng.normal()) / (s * s + 2 * zeta * wn * s + wn * wn)
        g *= 1 + 0.01 * (rng.standard_normal(omega.size) + 1j * rng.standard_normal(omega.size))
        channels.append(ChannelData(omega, g, np.ones(omega.size)))
    chosen = selection.select_group(channels)
    assert chosen.chosen_on == solve.COARSE_FREQUENCIES
    assert (chosen.fit.structure.pairs, chosen.fit.structure.reals) == (2, 0)
    for mode, (wn, zeta) in zip(chosen.fit.modes, truth, strict=True):
        assert mode.omega_n == pytest.approx(wn, rel=1e-3) and mode.zeta == pytest.approx(zeta, rel=0.05)


def test_a_higher_effort_converges_the_screened_starts_until_the_least_cost_is_found_twice(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Effort 1 converges the best screened start alone; effort 2 converges them, best first, until
    two reach the least cost (to REPEAT_RTOL) or none is left, and the fit is at that least cost."""
    omega = np.geomspace(0.5, 8.0, 40)
    channels = _group(omega, noise=0.05, seed=7)
    parts = [ChannelPart(True, 0)] * 3
    converged: list[float] = []
    search = solve._in_lockstep

    def recording(problems: list[GroupProblem], starts: list[np.ndarray], max_nfev: int | None = None):
        results = search(problems, starts, max_nfev)
        if max_nfev is None:
            converged.extend(result.cost for result in results)
        return results

    monkeypatch.setattr(solve, "_in_lockstep", recording)
    solve.fit_poles(channels, 2, 0, parts, 1.0)
    assert len(converged) == 1
    converged.clear()
    fit = solve.fit_poles(channels, 2, 0, parts, 1.0, effort=2)
    least = min(converged)
    at_least = [cost - least <= REPEAT_RTOL * least for cost in converged]
    assert len(converged) >= 2 and at_least[-1]  # it stopped where the least cost was found again ...
    assert sum(at_least) == 2 or len(converged) == 2 * solve.LOCAL_SEARCHES  # ... or ran out of starts
    assert fit.cost == pytest.approx(least, rel=1e-12)


def test_proportional_channels_sharing_one_factorisation_fit_as_each_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    """Dense, unweighted channels have proportional weighted bases: one QR serves them all, and the
    fit is the one with a QR per channel."""
    omega = np.geomspace(0.5, 8.0, 600)
    channels = _group(omega, channels=4, seed=5)
    part = ChannelPart(True, 0)
    problem = GroupProblem(channels, 2, 0, [part] * 4, 1.0, False, omega)
    assert [k for k, _ in problem.solver_of] == [0, 0, 0, 0]
    structure = GroupStructure(2, 0, (part,) * 4, (part,) * 4)
    shared = solve.fit_group(channels, structure)
    monkeypatch.setattr(problem_module, "SHARED_FACTOR_ROWS", 10**9)
    assert [k for k, _ in GroupProblem(channels, 2, 0, [part] * 4, 1.0, False, omega).solver_of] == [0, 1, 2, 3]
    alone = solve.fit_group(channels, structure)
    for a, b in zip(shared.modes, alone.modes, strict=True):
        assert a.omega_n == pytest.approx(b.omega_n, rel=1e-9) and a.zeta == pytest.approx(b.zeta, rel=1e-7)
    assert np.allclose(shared.rel_errors, alone.rel_errors, rtol=1e-8)


def test_the_damping_floor_from_a_modes_neighbours_is_the_floor_from_every_frequency() -> None:
    """Above DENSE_DATA frequencies only a mode's two neighbours on either side are looked at, and
    at most DENSE_DATA only the two nearest: the same floors, to the last bit, as the rule applied
    to every frequency one mode at a time, in any order of the data, repeated ones and modes on or
    halfway between data frequencies included."""
    credible = import_module("ident.fit.credible")

    def every_frequency(wn: float, data: np.ndarray) -> float:
        nearest = sorted(credible._floor_at_distance(abs(w - wn) / wn) for w in data.tolist())
        u = nearest[1] - nearest[0] if len(nearest) > 1 else credible.FLOOR_BLEND
        return nearest[0] + (0.5 * u * (1 - u / credible.FLOOR_BLEND) ** 2 if u < credible.FLOOR_BLEND else 0.0)

    rng = np.random.default_rng(6)
    data = np.sort(np.concatenate([rng.uniform(0.5, 10.0, 300), np.repeat(rng.uniform(0.5, 10.0, 20), 3)]))
    modes = np.concatenate([rng.uniform(0.3, 12.0, 200), data[::25], (data[1:] + data[:-1])[::25] / 2])
    assert data.size > credible.DENSE_DATA
    near = minimum_damping(modes, rng.permutation(data))
    assert near.tolist() == [every_frequency(wn, data) for wn in modes.tolist()]
    sparse = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14, 3.14])
    modes = np.concatenate([rng.uniform(0.5, 5.0, 300), sparse, (sparse[1:] + sparse[:-1]) / 2])
    assert minimum_damping(modes, sparse).tolist() == [every_frequency(wn, sparse) for wn in modes.tolist()]
    assert minimum_damping([2.0], [1.5]).tolist() == [every_frequency(2.0, np.array([1.5]))]  # one frequency


def _blas_threads(_: int) -> list[int]:
    from threadpoolctl import threadpool_info

    return [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]


@pytest.mark.parametrize("workers", [1, 2])
def test_fits_run_on_one_blas_thread_in_series_and_on_workers(workers: int) -> None:
    """The fits' small matrices lose on BLAS threads (:func:`ident._parallel._on_one_blas_thread`)."""
    from ident._parallel import map_in_processes

    for threads in map_in_processes(_blas_threads, [0, 1], workers):
        assert threads and set(threads) == {1}


def test_tasks_on_a_dask_cluster_run_on_one_blas_thread_too() -> None:
    """``--scheduler``: a real dask.distributed cluster (two worker processes) started here, its
    workers given two BLAS threads (Dask's own default is one; a cluster set up otherwise is not)."""
    import distributed

    from ident._parallel import dask_executor

    threads = {"OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2", "MKL_NUM_THREADS": "2"}
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, env=threads
    )
    try:
        results = dask_executor(cluster.scheduler_address)(_blas_threads, [0, 1], lambda: None)
    finally:
        cluster.close()
    for threads in results:
        assert threads and set(threads) == {1}


def test_the_shared_jacobian_is_the_jacobian_of_each_channel_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    """One projection of the shared derivative columns, combined per channel, gives each channel's
    own projected derivatives: two modes, a real pole and a delay on every channel."""
    omega = np.geomspace(0.5, 8.0, 300)
    channels = _group(omega, channels=3, seed=7)
    parts = [ChannelPart(True, 1, delay=True)] * 3
    z = np.array([-0.3, 0.05, 0.2, 0.1, 0.4, 0.2, 0.1, 0.3])
    shared = GroupProblem(channels, 2, 1, parts, 1.0, False, omega)
    assert shared.shared_leads == {0}
    monkeypatch.setattr(problem_module, "SHARED_FACTOR_ROWS", 10**9)
    alone = GroupProblem(channels, 2, 1, parts, 1.0, False, omega)
    assert not alone.shared_leads
    assert np.allclose(shared.residual(z), alone.residual(z), rtol=0, atol=1e-12)
    expected = alone.jacobian(z)
    assert np.max(np.abs(shared.jacobian(z) - expected)) <= 1e-10 * np.max(np.abs(expected))


def test_the_gradient_without_the_projection_is_the_jacobians_gradient(monkeypatch: pytest.MonkeyPatch) -> None:
    """The Newton stage's Hessian of a dense group takes gradients from the unprojected derivative
    columns: :math:`J^T r` of the projected Jacobian, two modes, a real pole and a delay on every
    channel; sparse data (no shared factorisation) take J^T r itself."""
    omega = np.geomspace(0.5, 8.0, 300)
    channels = _group(omega, channels=3, seed=7)
    parts = [ChannelPart(True, 1, delay=True)] * 3
    z = np.array([-0.3, 0.05, 0.2, 0.1, 0.4, 0.2, 0.1, 0.3])
    dense = GroupProblem(channels, 2, 1, parts, 1.0, False, omega)
    expected = dense.jacobian(z).T @ dense.residual(z)
    assert dense.has_gradient
    assert np.max(np.abs(dense.gradient(z) - expected)) <= 1e-10 * np.max(np.abs(expected))
    monkeypatch.setattr(problem_module, "SHARED_FACTOR_ROWS", 10**9)
    assert not GroupProblem(channels, 2, 1, parts, 1.0, False, omega).has_gradient


@pytest.mark.parametrize(
    ("pairs", "reals", "parts", "dc_zeros"),
    [
        (2, 1, (ChannelPart(True, 1, delay=True), ChannelPart(True, 0), ChannelPart(False, 2)), 0),
        (1, 0, (ChannelPart(True, -1, dc_zeros=2), ChannelPart(True, 2), ChannelPart(True, 2)), 2),
        (1, 1, (ChannelPart(True, 0, delay=True), ChannelPart(True, 0, delay=True), ChannelPart(False, 0)), 0),
    ],
)
def test_the_hessians_gradients_at_once_are_each_points_gradient_to_the_last_bit(
    pairs: int, reals: int, parts: tuple[ChannelPart, ...], dc_zeros: int
) -> None:
    """Sparse data (3 amplitudes at 6 frequencies, no shared factorisation): the Newton stage's
    gradients found for all its points at once are ``jacobian(z).T @ residual(z)`` at each point,
    the same bytes, with delays, real poles, zeros at DC, channels sharing a basis and a
    quasi-static one; and so are the stacked solvers' factors and solutions."""
    omega = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])
    channels = _group(np.repeat(omega, 3), seed=5)
    problem = GroupProblem(channels, pairs, reals, parts, 2.0, False, omega)
    assert not problem.shared_leads
    rng = np.random.default_rng(dc_zeros)
    middle = 0.5 * (np.maximum(problem.lower, -3.0) + np.minimum(problem.upper, 3.0))
    points = np.clip(middle + 0.3 * rng.standard_normal((9, middle.size)), problem.lower, problem.upper)
    points[0] = problem.lower  # on the bounds: the damping floor's excess 0, no delay
    expected = np.array([problem.jacobian(z).T @ problem.residual(z) for z in points])
    assert np.array_equal(problem.gradients(points), expected)
    stack = rng.standard_normal((4, 20, 3)) * np.geomspace(1e-3, 1e6, 3)
    stack[1, :, 2] = 0.0  # a zero column is scaled by 1, as ScaledSolver scales it
    b = rng.standard_normal(20)
    for solver, a in zip(ScaledSolver.stacked(stack), stack, strict=True):
        alone = ScaledSolver(a)
        assert np.array_equal(solver.scale, alone.scale) and np.array_equal(solver.q, alone.q)
        assert solver.full_rank == alone.full_rank and np.array_equal(solver.solve(b), alone.solve(b))


@pytest.mark.parametrize("step_deg", [None, 11.25])
def test_the_covariance_from_per_frequency_sums_is_the_covariance_of_the_rows(step_deg: float | None) -> None:
    """A dense amplitude sweep's covariance (and its phase grid's term) from sums per frequency,
    against the SVD of every row's J and the grid's M: the same standard errors."""
    uncertainty = import_module("ident.fit.group.uncertainty")
    omega = np.repeat(np.linspace(1.0, 4.5, 7), 12)  # 12 rows a frequency: merged
    sigma = None if step_deg is None else float(np.radians(step_deg) / np.sqrt(12.0))
    channels = []
    for c in _group(omega, channels=2, noise=0.03, seed=4):
        response = c.response
        if step_deg is not None:  # phases printed on the grid
            printed = np.radians(step_deg) * np.round(np.degrees(np.angle(response)) / step_deg)
            response = np.abs(response) * np.exp(1j * printed)
        weights = np.linspace(0.5, 1.5, omega.size)
        channels.append(ChannelData(omega, response, weights, sigma))
    parts = (ChannelPart(True, 0, False), ChannelPart(True, 0, True))
    structure = GroupStructure(2, 0, parts, parts)
    fit = solve.fit_group(channels, structure, max_delay_s=0.2)
    parameters = uncertainty._Parameters(fit)
    rows = uncertainty._row_joint_covariance(parameters, channels)
    dense = uncertainty._dense_joint_covariance(parameters, channels)
    assert uncertainty._joint_covariance(parameters, channels) is not None
    assert np.allclose(np.sqrt(np.diag(dense.matrix)), np.sqrt(np.diag(rows.matrix)), rtol=1e-9, atol=0)
    assert np.allclose(dense.matrix, rows.matrix, rtol=1e-8, atol=1e-12 * np.abs(rows.matrix).max())
    if step_deg is None:
        assert dense.rounding is None and rows.rounding is None
    else:  # the rounding's moves of θ, which shape the band, agree too
        assert np.allclose(dense.rounding, rows.rounding, rtol=1e-8, atol=1e-12 * np.abs(rows.rounding).max())


def _spare(_: int) -> int:
    from ident import _parallel

    return _parallel._spare


def _fanned_pids(_: int) -> tuple[int, list[int]]:
    import os

    from ident._parallel import fan_out

    return os.getpid(), fan_out(_pid, [0, 1])


def _pid(_: int) -> int:
    import os

    return os.getpid()


def test_a_task_is_lent_its_share_of_the_idle_workers_and_the_parts_it_fans_out_fan_out_no_further() -> None:
    """:func:`ident._parallel.fan_out`: a map of one task on two workers runs it here with both
    to fan out to; two tasks on four workers are lent two each, and fan out to processes of their
    own; the tasks of a full pool, and the parts a fan-out runs, have none."""
    from ident._parallel import fan_out, map_in_processes, spare_workers

    assert map_in_processes(_spare, [0], 2) == [2]
    assert map_in_processes(_spare, [0, 1], 2) == [1, 1]
    assert map_in_processes(_spare, [0, 1], 4) == [2, 2]
    assert map_in_processes(_spare, [0, 1, 2], 4) == [1, 1, 1]
    assert map_in_processes(_spare, [0], 1) == [1]
    for worker, parts in map_in_processes(_fanned_pids, [0, 1], 4):
        assert worker not in parts
    with spare_workers(3):
        assert map_in_processes(_spare, [0, 1], 2) == [1, 1]  # lent workers are not a pool worker's
        assert fan_out(_spare, [0, 1, 2]) == [1, 1, 1]
    assert fan_out(_spare, [0, 1]) == [1, 1]


def test_a_choice_whose_candidates_run_on_two_workers_is_the_choice_made_in_series() -> None:
    """The candidates of one group's structure choice, fanned out to two worker processes, give
    the same scores and the same fit, to the last bit, as in series."""
    from ident._parallel import spare_workers
    from ident.fit.group.selection import select_group

    channels = _group(np.geomspace(0.5, 8.0, 9), channels=2, seed=5)
    in_series = select_group(channels)
    with spare_workers(2):
        fanned = select_group(channels)
    assert len(in_series.candidates) > 2
    assert [c.cv_rel_errors for c in fanned.candidates] == [c.cv_rel_errors for c in in_series.candidates]
    assert [c.structure for c in fanned.candidates] == [c.structure for c in in_series.candidates]
    for ours, theirs in zip(fanned.fit.models, in_series.fit.models, strict=True):
        assert np.array_equal(ours.num, theirs.num) and np.array_equal(ours.den, theirs.den)


_SPARSE = np.array([1.05, 1.26, 1.57, 2.09, 2.51, 3.14])
_STRUCTURES = [
    (2, 1, (ChannelPart(True, 1, delay=True), ChannelPart(True, 0), ChannelPart(False, 2))),
    (1, 0, (ChannelPart(True, -1, dc_zeros=2), ChannelPart(True, 2), ChannelPart(True, 2))),
    (1, 1, (ChannelPart(True, 0, delay=True), ChannelPart(True, 0, delay=True), ChannelPart(False, 0))),
]


def _sparse_folds(
    left_out: tuple[float, ...] = (1.26, 2.09, 3.14),
) -> tuple[list[ChannelData], list[list[ChannelData]]]:
    """A sparse group (3 amplitudes at 6 frequencies) and its folds without each of ``left_out``
    (3.14, the highest, moves the band and ω₀)."""
    channels = _group(np.repeat(_SPARSE, 3), seed=5)
    return channels, [without_fold(channels, np.array([w])) for w in left_out]


def _assert_stack_evaluates_each_point_as_its_problem(members: list[GroupProblem], layouts: int, seed: int) -> None:
    """The points of searches of ``members`` evaluated as one :class:`ProblemStack` (in ``layouts``
    stacks): each point's residual, Jacobian and gradient are those of its own problem alone, the
    same bytes; the gradient :meth:`GroupProblem.gradient` where the problem has it, else JᵀR."""
    rng = np.random.default_rng(seed)
    owners = [0, 1, 2, 1, 0, 2, 2]
    points = []
    for o in owners:
        low, high = members[o].lower, members[o].upper
        middle = 0.5 * (np.maximum(low, -3.0) + np.minimum(high, 3.0))
        points.append(np.clip(middle + 0.3 * rng.standard_normal(middle.size), low, high))
    points[0] = members[0].lower  # on the bounds: the damping floor's excess 0, no delay
    points = np.array(points)
    stack = ProblemStack([members[o] for o in owners])
    assert len(stack.stacks) == layouts
    searches = list(range(len(owners)))
    evaluated = stack.residuals(points, searches)
    jacobians = stack.jacobians(points, [state for _, state in evaluated], searches)
    gradients = stack.gradients(points, searches)
    for k, o in enumerate(owners):
        problem, z = members[o], points[k]
        r, j = problem.residual(z), problem.jacobian(z)
        assert evaluated[k][0].tobytes() == r.tobytes() and jacobians[k].tobytes() == j.tobytes()
        expected = problem.gradient(z) if problem.has_gradient else j.T @ r
        assert gradients[k].tobytes() == expected.tobytes()


@pytest.mark.parametrize(("pairs", "reals", "parts"), _STRUCTURES)
def test_the_folds_points_evaluated_as_one_stack_are_each_folds_own_to_the_last_bit(
    pairs: int, reals: int, parts: tuple[ChannelPart, ...]
) -> None:
    """Sparse folds (no shared factorisation), with delays, real poles, zeros at DC, channels
    sharing a basis and a quasi-static one; with a problem of another layout (more rows) among
    them, which is a stack of its own."""
    channels, folds = _sparse_folds()
    problems = [GroupProblem(fold, pairs, reals, parts, 2.0, False, np.unique(fold[0].omega)) for fold in folds]
    whole = GroupProblem(channels, pairs, reals, parts, 2.0, False, _SPARSE)
    _assert_stack_evaluates_each_point_as_its_problem(problems, 1, pairs + 2 * reals)
    _assert_stack_evaluates_each_point_as_its_problem([*problems[:2], whole], 2, pairs + 2 * reals)


@pytest.mark.parametrize(
    ("pairs", "reals", "parts", "own_weights"),
    [
        (2, 1, (ChannelPart(True, 1, delay=True),) * 3, False),  # every channel shares: the gradient
        (1, 0, (ChannelPart(True, 0), ChannelPart(True, 0), ChannelPart(True, 2)), False),  # one basis of its own
        (1, 1, (ChannelPart(True, 0, delay=True),) * 3, True),  # one weighting of its own
    ],
)
def test_dense_folds_points_evaluated_as_one_stack_are_each_folds_own_to_the_last_bit(
    pairs: int, reals: int, parts: tuple[ChannelPart, ...], own_weights: bool
) -> None:
    """Dense folds, whose channels share a factorisation (:data:`SHARED_FACTOR_ROWS`): four folds
    that each leave out every fourth interior frequency, of two sizes (two stacks)."""
    omega = np.geomspace(0.5, 8.0, 131)  # 129 interior frequencies: folds of 33 and 32
    channels = _group(omega, seed=11)
    if own_weights:
        channels[2] = ChannelData(omega, channels[2].response, np.linspace(1.0, 2.0, omega.size))
    interior = omega[1:-1]
    folds = [without_fold(channels, interior[k::4]) for k in range(4)]
    problems = [GroupProblem(fold, pairs, reals, parts, 2.0, False, np.unique(fold[0].omega)) for fold in folds]
    assert all(problem.shared_leads == {0} for problem in problems)
    assert len({problem.layout for problem in problems}) == 2
    _assert_stack_evaluates_each_point_as_its_problem(problems[:3], 2, pairs + 2 * reals)


@pytest.mark.parametrize("effort", [1, 2])
def test_folds_fitted_in_lockstep_are_each_fold_fitted_alone_to_the_last_bit(effort: int) -> None:
    """:func:`fit_poles_each` (the folds' searches in lockstep) gives each fold the pole fit that
    :func:`fit_poles` gives it alone, equal to the last bit, and :func:`part_solution_each` each
    channel part's solution (channels of other numbers of rows among them); remembered, a fold
    fitted alone is the fold fitted beside others."""
    channels, folds = _sparse_folds()
    pairs, reals, parts = _STRUCTURES[2]
    alone = [solve.fit_poles(fold, pairs, reals, parts, 2.0, effort=effort) for fold in folds]
    together = solve.fit_poles_each(folds, pairs, reals, parts, 2.0, effort=effort)
    assert together == alone and all(fit.converged for fit in together)
    with memo.remembering_fits():
        first = solve.fit_poles(folds[1], pairs, reals, parts, 2.0, False, effort)
        assert solve.fit_poles_each(folds, pairs, reals, parts, 2.0, False, effort)[1] is first
    scale = solve.group_scale(folds[0])
    calls = [
        (fold[c], part, poles.modes, poles.real_poles, scale, 2.0)
        for fold, poles in zip(folds, alone, strict=True)
        for c, part in enumerate([*parts, ChannelPart(True, 2, delay=True)][1:])
    ]
    calls.append((channels[0], ChannelPart(True, 2, delay=True), alone[0].modes, alone[0].real_poles, scale, 2.0))
    for (x, tau), call in zip(solve.part_solution_each(calls), calls, strict=True):
        x_alone, tau_alone = _part_solution_alone(*call)
        assert x.tobytes() == x_alone.tobytes() and tau == tau_alone
    assert any(tau > 0 for _, tau in solve.part_solution_each(calls))  # a delay was searched for


def _part_solution_alone(*call: object) -> tuple[np.ndarray, float]:
    """A part's solution with its delay found by a search of its own (least_squares_in_box on the
    part's residual and Jacobian, one point at a time), as before the searches ran in lockstep."""
    fit = solve._PartFit(*call)
    tau = 0.0
    if fit.part.delay:

        def residual(t: np.ndarray) -> np.ndarray:
            return fit.solve(fit.delayed(float(t[0])))[1]

        def jacobian(t: np.ndarray) -> np.ndarray:
            return fit.jacobian(fit.delayed(float(t[0])))

        tau = float(least_squares_in_box(residual, jacobian, [fit.grid_start()], [0.0], [fit.max_delay_s]).x[0])
    return fit.solve(fit.delayed(tau))[0], tau


def test_a_large_basis_weighted_part_by_part_is_the_complex_products_bytes() -> None:
    """Past :data:`LARGE_STACK` numbers the real and imaginary parts are weighted on their own:
    the bytes of w·B, signed zeros included (−0 + j·x with x of either sign, and the reverse)."""
    rng = np.random.default_rng(8)
    shape = (LARGE_STACK // 1000 + 1, 200, 5)
    basis = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    basis[0, :6, 0] = [complex(-0.0, -1.0), complex(-0.0, 1.0), complex(1.0, -0.0), complex(-1.0, -0.0), -0.0, 0.0]
    weights = rng.uniform(0.5, 2.0, shape[:2])
    weights[0, 0] = 0.0
    weighted = basis * weights[..., None]
    assert basis.size >= LARGE_STACK
    assert _weighted_stack(basis, weights).tobytes() == np.concatenate([weighted.real, weighted.imag], axis=1).tobytes()


@pytest.mark.parametrize("merged", [False, True])
def test_the_means_at_many_frequencies_are_each_frequencys_mean(merged: bool) -> None:
    """A dense choice's fold means, found at once where each frequency has one row: the bytes of
    :meth:`ChannelData.mean_at` at each; rows repeated at a frequency, and a frequency the channel
    lacks (NaN), take the one-at-a-time route."""
    channel = _group(np.repeat(np.geomspace(0.5, 8.0, 40), 3), channels=1, seed=9)[0]
    channel = channel.merged if merged else channel
    omegas = np.unique(channel.omega)[1::3]
    expected = [channel.mean_at(w) for w in omegas]
    assert np.array(channel.means_at(omegas)).tobytes() == np.array(expected).tobytes()
    with pytest.warns(RuntimeWarning):
        assert np.isnan(channel.means_at(np.array([omegas[0], 100.0]))[1])


@pytest.mark.parametrize("rows", [12, SHARED_FACTOR_ROWS, 384])
def test_the_scored_starts_q_is_numpys_by_either_route(rows: int) -> None:
    """The scoring of starts takes Q of each matrix from numpy's QR of the stack (short matrices)
    or from LAPACK one matrix at a time (from SHARED_FACTOR_ROWS rows): the bytes of numpy's."""
    a = np.random.default_rng(rows).standard_normal((20, rows, 5))
    assert _orthonormal(a).tobytes() == np.linalg.qr(a)[0].tobytes()
