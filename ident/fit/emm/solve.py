r"""The EMM fitted jointly to the channels of one tank under one motion, by variable projection.

Every load of :mod:`ident.models.mechanical` is linear in the masses, the mass–lever products
(:math:`m_k h_k`, :math:`m_k x_k`) and the rigid coefficients, once the nonlinear unknowns
:math:`p = (\omega_k, \zeta_k, Z_k)_k` are given. So for each p those are solved exactly
(:func:`ident.fit.least_squares.solve_scaled`), and the bounded search
(:mod:`ident.fit.search`) runs over p alone, with Kaufman's Jacobian
:math:`J = (I - QQ^T)\,\partial_p A\,x` of the residual :math:`r = A x - b`. The slosh mass
is one unknown for the force and the moment (Fsx and Msy in pitch): the same propellant moves
in both. Each channel's rows are weighted by its row weights over the norm of its weighted
data, so a channel in N and one in N·m count alike and the cost is the sum of their squared
relative errors.

The search is the group engine's: every point of a grid fixed by the data band is scored, short
searches run from the best few, and the best of those is converged. A fit is *physical* when
every slosh mass is positive and no nonlinear unknown rests on a bound; the best physical fit
is returned, and where none is, the best fit with the reason.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ident.errors import ModelSpecError
from ident.fit.band import ResponseBand, band_from_derivatives, band_grid, parameter_covariance, phase_error_columns
from ident.fit.group.model import ChannelData
from ident.fit.least_squares import solve_scaled
from ident.fit.search import least_squares_in_box
from ident.models.mechanical import (
    FORCE_SIGN,
    GRAVITY,
    RIGID_POWERS,
    ROLES,
    MechanicalModel,
    SloshMode,
    channel_role,
)

__all__ = ["EmmFit", "fit_emm"]

#: Searched ranges: ωn from a quarter of the lowest to 4× the highest data frequency, ζ in
#: [ZETA_MIN, ZETA_MAX], the depth Z within ±DEPTH_MAX_M of the pivot.
ZETA_MIN, ZETA_MAX = 1e-3, 2.0
DEPTH_MAX_M = 20.0
#: Start grid: ωn on START_FREQUENCIES log-spaced points over [0.7 ω_min, 1.3 ω_max], with each
#: of START_ZETAS and START_DEPTHS_M; short searches from the LOCAL_SEARCHES best, of SCREENING_NFEV
#: evaluations each.
START_FREQUENCIES = 9
START_ZETAS = (0.05, 0.2, 0.5)
START_DEPTHS_M = (-1.0, 0.0, 1.0)
LOCAL_SEARCHES = 4
SCREENING_NFEV = 60
#: A parameter within this fraction of its range from a bound sits on it.
ON_BOUND = 1e-6


@dataclass(frozen=True)
class EmmFit:
    """A fitted EMM, its parameters with their covariance, and how the search went.

    ``names`` label ``values`` and the rows of ``covariance`` (None when the data leave no
    degree of freedom): the nonlinear unknowns, then the linear ones. ``rel_errors`` are each
    channel's ‖w(G − Ĝ)‖/‖wG‖; ``problems`` say why the fit is not physical (empty if it is).
    """

    model: MechanicalModel
    names: tuple[str, ...]
    values: NDArray[np.float64]
    covariance: NDArray[np.float64] | None
    rel_errors: dict[str, float]
    bands: dict[str, ResponseBand | None]
    converged: bool
    starts: int
    problems: tuple[str, ...]


class _Problem:
    """The weighted data of the group, and the model's columns for given nonlinear unknowns."""

    def __init__(self, motion: str, names: Sequence[str], channels: Sequence[ChannelData], n_modes: int) -> None:
        self.motion, self.names, self.channels, self.n_modes = motion, list(names), list(channels), n_modes
        self.roles = [channel_role(motion, name) for name in names]
        if not {"slosh_force", "slosh_moment"} & set(self.roles):
            raise ModelSpecError(
                f"the mechanical model of {motion} needs the force along the slosh or the moment across it "
                f"({', '.join(n for n, r in ROLES[motion].items() if r in ('slosh_force', 'slosh_moment'))}); "
                f"got {', '.join(names)}"
            )
        self.row_weights = []
        for channel in self.channels:
            scale = float(np.linalg.norm(channel.weights * channel.response)) or 1.0
            self.row_weights.append(channel.weights / scale)
        self.linear_names = [f"mass_kg[{k}]" for k in range(n_modes)]
        for name, role in zip(names, self.roles, strict=True):
            if role == "slosh_moment":
                self.linear_names += [f"mass_x_depth_kg_m[{k}][{name}]" for k in range(n_modes)]
            elif role == "yaw_moment":
                self.linear_names += [f"mass_x_position_kg_m[{k}][{name}]" for k in range(n_modes)]
        for name, role in zip(names, self.roles, strict=True):
            self.linear_names += [f"rigid[{name}][s^{p}]" for p in RIGID_POWERS[role]]
        omega = np.concatenate([c.omega for c in self.channels])
        self.omega_min, self.omega_max = float(omega.min()), float(omega.max())
        self.lower = np.tile([self.omega_min / 4.0, ZETA_MIN, -DEPTH_MAX_M], n_modes)
        self.upper = np.tile([4.0 * self.omega_max, ZETA_MAX, DEPTH_MAX_M], n_modes)
        self.target = np.concatenate(
            [
                np.concatenate([(w * c.response).real, (w * c.response).imag])
                for c, w in zip(self.channels, self.row_weights, strict=True)
            ]
        )

    @property
    def nonlinear_names(self) -> list[str]:
        return [f"{n}[{k}]" for k in range(self.n_modes) for n in ("omega_n_rad_s", "zeta", "depth_m")]

    def columns(self, p: NDArray, index: int, s: NDArray) -> tuple[NDArray, NDArray]:
        """Channel ``index``'s complex columns at ``s`` (len s, len linear), unweighted, and their
        derivatives in p (len p, len s, len linear)."""
        name, role = self.names[index], self.roles[index]
        columns = np.zeros((s.size, len(self.linear_names)), complex)
        derivatives = np.zeros((p.size, s.size, len(self.linear_names)), complex)
        sigma = FORCE_SIGN[self.motion]
        for k in range(self.n_modes):
            w, z, depth = p[3 * k : 3 * k + 3]
            h = 1.0 / (s**2 + 2.0 * z * w * s + w**2)
            d = depth * s**2 + GRAVITY
            f = d * h
            df = (-d * (2.0 * z * s + 2.0 * w) * h**2, -d * 2.0 * w * s * h**2, s**2 * h)  # ∂/∂(ωn, ζ, Z)
            pieces: list[tuple[str, NDArray]] = []
            if role == "slosh_force":
                pieces = [(f"mass_kg[{k}]", sigma * s**2)]
            elif role == "slosh_moment":
                pieces = [(f"mass_kg[{k}]", np.full_like(s, GRAVITY)), (f"mass_x_depth_kg_m[{k}][{name}]", s**2)]
            elif role == "yaw_moment":
                pieces = [(f"mass_x_position_kg_m[{k}][{name}]", -(s**2))]
            for label, factor in pieces:
                col = self.linear_names.index(label)
                columns[:, col] = factor * f
                for j in range(3):
                    derivatives[3 * k + j, :, col] = factor * df[j]
        for power in RIGID_POWERS[role]:
            columns[:, self.linear_names.index(f"rigid[{name}][s^{power}]")] = s**power
        return columns, derivatives

    def design(self, p: NDArray) -> tuple[NDArray, NDArray]:
        """The weighted real design matrix A(p) (rows: Re then Im of each channel) and ∂A/∂p."""
        blocks, dblocks = [], []
        for index, (channel, weights) in enumerate(zip(self.channels, self.row_weights, strict=True)):
            columns, derivatives = self.columns(p, index, 1j * channel.omega)
            columns, derivatives = weights[:, None] * columns, weights[None, :, None] * derivatives
            blocks.append(np.vstack([columns.real, columns.imag]))
            dblocks.append(np.concatenate([derivatives.real, derivatives.imag], axis=1))
        return np.vstack(blocks), np.concatenate(dblocks, axis=1)

    def linear(self, p: NDArray) -> NDArray:
        return solve_scaled(self.design(p)[0], self.target)

    def residual(self, p: NDArray) -> NDArray:
        a, _ = self.design(p)
        return a @ solve_scaled(a, self.target) - self.target

    def jacobian(self, p: NDArray) -> NDArray:
        a, da = self.design(p)
        x = solve_scaled(a, self.target)
        q = np.linalg.qr(a)[0]
        moved = np.einsum("pij,j->ip", da, x)
        return moved - q @ (q.T @ moved)

    def cost(self, p: NDArray) -> float:
        r = self.residual(p)
        return 0.5 * float(r @ r)

    def start_points(self, effort: int = 1) -> list[NDArray]:
        frequencies = np.geomspace(0.7 * self.omega_min, 1.3 * self.omega_max, START_FREQUENCIES * effort)
        starts = []
        for omegas in itertools.combinations(frequencies, self.n_modes):
            for zeta, depth in itertools.product(START_ZETAS, START_DEPTHS_M):
                starts.append(np.array([v for w in omegas for v in (w, zeta, depth)]))
        return starts

    def on_bounds(self, p: NDArray) -> list[str]:
        span = self.upper - self.lower
        near = (p - self.lower <= ON_BOUND * span) | (self.upper - p <= ON_BOUND * span)
        return [name for name, hit in zip(self.nonlinear_names, near, strict=True) if hit]


def _model(problem: _Problem, p: NDArray, x: NDArray) -> MechanicalModel:
    values = dict(zip(problem.linear_names, x, strict=True))
    modes = []
    for k in range(problem.n_modes):
        mass = values[f"mass_kg[{k}]"]
        levers = {}
        for name, role in zip(problem.names, problem.roles, strict=True):
            key = {"slosh_moment": "mass_x_depth_kg_m", "yaw_moment": "mass_x_position_kg_m"}.get(role)
            if key is not None:
                levers[name] = values[f"{key}[{k}][{name}]"] / mass if mass else 0.0
        modes.append(SloshMode(float(mass), float(p[3 * k]), float(p[3 * k + 1]), float(p[3 * k + 2]), levers))
    rigid = {
        name: {power: float(values[f"rigid[{name}][s^{power}]"]) for power in RIGID_POWERS[role]}
        for name, role in zip(problem.names, problem.roles, strict=True)
    }
    return MechanicalModel(problem.motion, tuple(modes), rigid)


def _problems(problem: _Problem, p: NDArray, x: NDArray) -> tuple[str, ...]:
    found = []
    masses = x[: problem.n_modes]
    if np.any(masses <= 0):
        found.append(
            "a slosh mass is not positive ("
            + ", ".join(f"{m:.4g} kg" for m in masses)
            + "): modes that cancel are a curve fit, not propellant"
        )
    for name in problem.on_bounds(p):
        found.append(f"{name} sits on a bound of the search: the data do not place it")
    return tuple(found)


def _sorted_by_frequency(p: NDArray) -> NDArray:
    order = np.argsort(p[0::3])
    return np.concatenate([p[3 * k : 3 * k + 3] for k in order])


def fit_emm(
    motion: str, names: Sequence[str], channels: Sequence[ChannelData], n_modes: int = 1, effort: int = 1
) -> EmmFit:
    """Fit an EMM with ``n_modes`` slosh modes jointly to the channels ``names`` of one tank
    under ``motion`` (rows as :class:`ident.fit.group.model.ChannelData`); ``effort`` K
    multiplies the grid's frequencies and the local searches.

    Raises
    ------
    ModelSpecError
        for a motion or channel the model does not describe, or too few data for its unknowns.
    """
    if n_modes < 1:
        raise ModelSpecError(f"an EMM needs at least one slosh mode, got {n_modes}")
    problem = _Problem(motion, names, channels, n_modes)
    n_unknowns = 3 * n_modes + len(problem.linear_names)
    if problem.target.size <= n_unknowns:
        raise ModelSpecError(
            f"too few points for an EMM of {n_modes} mode(s): {n_unknowns} unknowns, {problem.target.size // 2} rows"
        )
    scored = sorted(((problem.cost(z), i, z) for i, z in enumerate(problem.start_points(effort))), key=lambda t: t[:2])
    results = []
    for _, _, z0 in scored[: LOCAL_SEARCHES * effort]:
        screened = least_squares_in_box(
            problem.residual, problem.jacobian, z0, problem.lower, problem.upper, SCREENING_NFEV
        )
        final = least_squares_in_box(problem.residual, problem.jacobian, screened.x, problem.lower, problem.upper)
        p = _sorted_by_frequency(final.x)
        x = problem.linear(p)
        results.append((_problems(problem, p, x), -final.cost, final.converged, p, x))
    # the best physical optimum; of none, the best
    problems, _, converged, p, x = max(results, key=lambda t: (not t[0], t[1]))
    a, da = problem.design(p)
    residual = a @ x - problem.target
    full_jacobian = np.hstack([np.einsum("pij,j->ip", da, x), a])
    weighted = [(c.omega, w * c.response) for c, w in zip(problem.channels, problem.row_weights, strict=True)]
    rounding = phase_error_columns(weighted, channels[0].phase_sigma_rad)
    covariance = parameter_covariance(full_jacobian, residual, rounding)
    model = _model(problem, p, x)
    values = np.concatenate([p, x])
    rel_errors, bands = {}, {}
    for index, (name, channel) in enumerate(zip(names, channels, strict=True)):
        weights = channel.weights
        error = model.freqresp(name, channel.omega) - channel.response
        rel_errors[name] = float(np.linalg.norm(weights * error) / (np.linalg.norm(weights * channel.response) or 1.0))
        bands[name] = None
        if covariance is not None:
            grid = band_grid(channel.omega)
            columns, derivatives = problem.columns(p, index, 1j * grid)
            gradient = np.hstack([np.einsum("pij,j->ip", derivatives, x), columns])
            bands[name] = band_from_derivatives(grid, columns @ x, gradient, covariance)
    return EmmFit(
        model=model,
        names=tuple(problem.nonlinear_names + problem.linear_names),
        values=values,
        covariance=None if covariance is None else covariance.matrix,
        rel_errors=rel_errors,
        bands=bands,
        converged=converged,
        starts=len(scored),
        problems=problems,
    )
