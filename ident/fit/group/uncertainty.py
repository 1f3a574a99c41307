"""Standard errors and confidence bands of a shared-mode group fit.

The group model is written in physical parameters,

.. math:: \\theta = [\\omega_k, \\zeta_k \\text{ per mode};\\ p_j \\text{ per real pole};\\
          N_c \\text{ coefficients and } \\tau_c \\text{ per channel}],
          \\qquad \\hat G_c = e^{-\\tau_c s} s^{n_c} N_c(s)/D(s), \\quad D = \\prod_k (s^2 + 2\\zeta_k\\omega_k s
          + \\omega_k^2) \\prod_j (s + p_j)

(D = 1 for a quasi-static channel; :math:`n_c` the part's zeros at DC, not parameters), and its
covariance is the Gauss–Newton one of the joint residual the fit minimises, each channel's rows
weighted by :math:`w/\\lVert wG_c\\rVert`:

.. math:: \\mathrm{cov}(\\theta) = s^2 (J^T J)^{-1}, \\qquad s^2 = \\lVert r\\rVert^2/(n - k),

with J analytic, n the real residuals and k the parameters. Every parameter moves
together, so a channel's standard errors include what the other channels leave uncertain in
the shared poles. The pooled :math:`s^2` assumes the channels scatter alike relative to their
size; on a phase grid, s² is the scatter beside the rounding, whose
:math:`J^+MM^TJ^{+T}` is added (:mod:`ident.fit.band`). The band of :math:`|\\hat G_c|` and
:math:`\\angle\\hat G_c` follows by the delta method, as for the independent fits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ident.fit.band import (
    ParameterCovariance,
    ResponseBand,
    band_from_derivatives,
    band_grid,
    covariance_from_moments,
    parameter_covariance,
    phase_error_columns,
    printed_points,
)
from ident.fit.group.model import ChannelData, GroupFit


@dataclass(frozen=True)
class GroupUncertainty:
    """Names, values and standard errors of the shared parameters and of each channel's own, and
    each channel's response band."""

    shared: tuple[tuple[str, float, float | None], ...]
    own: tuple[tuple[tuple[str, float, float | None], ...], ...]
    bands: tuple[ResponseBand | None, ...]


class _Parameters:
    """θ ↔ the group's models (see the module docstring)."""

    def __init__(self, fit: GroupFit) -> None:
        self.structure = fit.structure
        shared = []
        for m in fit.modes:
            shared += [m.omega_n, m.zeta]
        shared += list(fit.real_poles)
        self.n_shared = len(shared)
        self.shared_names = [f"mode{k + 1}.{n}" for k in range(len(fit.modes)) for n in ("omega_n_rad_s", "zeta")]
        self.shared_names += [f"real{j + 1}.rad_s" for j in range(len(fit.real_poles))]
        values = list(shared)
        self.slices = []
        for model, part in zip(fit.models, self.structure.parts, strict=True):
            size = part.n_linear(self.structure.pairs, self.structure.reals)
            # the coefficients above the part's zeros at DC, which are not parameters
            num = np.pad(model.num, (max(size + part.dc_zeros - model.num.size, 0), 0))
            num = num[num.size - size - part.dc_zeros : num.size - part.dc_zeros]
            start = len(values)
            values += list(num) + ([model.delay_s] if part.delay else [])
            self.slices.append(slice(start, len(values)))
        self.values = np.array(values, dtype=float)

    def own_names(self, channel: int) -> list[str]:
        part = self.structure.parts[channel]
        size = part.n_linear(self.structure.pairs, self.structure.reals)
        return [f"num[{i}]" for i in range(size)] + (["delay_s"] if part.delay else [])

    def response(self, theta: NDArray, channel: int, omega: NDArray) -> tuple[NDArray, NDArray]:
        """Channel ``channel``'s response at ``omega`` and its derivatives (len ω, len θ):

        .. math:: \\frac{\\partial G}{\\partial n_i} = \\frac{s^{m-i}}{D}e^{-\\tau s},\\quad
                  \\frac{\\partial G}{\\partial\\omega_k} = -G\\frac{2\\zeta_k s + 2\\omega_k}{q_k},\\quad
                  \\frac{\\partial G}{\\partial\\zeta_k} = -G\\frac{2\\omega_k s}{q_k},\\quad
                  \\frac{\\partial G}{\\partial p_j} = -\\frac{G}{s + p_j},\\quad
                  \\frac{\\partial G}{\\partial\\tau} = -sG,

        with :math:`q_k = s^2 + 2\\zeta_k\\omega_k s + \\omega_k^2` and m the numerator's order.
        """
        s = 1j * omega
        part = self.structure.parts[channel]
        own = theta[self.slices[channel]]
        size = part.n_linear(self.structure.pairs, self.structure.reals)
        num, tau = own[:size], (own[size] if part.delay else 0.0)
        den = np.ones(s.size, dtype=complex)
        ratios = []  # (column of θ, ∂ log D/∂θ)
        if part.dynamic:
            pairs = self.structure.pairs
            for k in range(pairs):
                wn, zeta = theta[2 * k], theta[2 * k + 1]
                q = s * s + 2 * zeta * wn * s + wn * wn
                ratios += [(2 * k, (2 * zeta * s + 2 * wn) / q), (2 * k + 1, 2 * wn * s / q)]
                den = den * q
            for j, p in enumerate(theta[2 * pairs : self.n_shared]):
                ratios.append((2 * pairs + j, 1.0 / (s + p)))
                den = den * (s + p)
        delay = np.exp(-s * tau)
        zeros = s**part.dc_zeros
        response = np.polyval(num, s) * zeros / den * delay
        derivatives = np.zeros((s.size, theta.size), dtype=complex)
        for column, ratio in ratios:
            derivatives[:, column] = -response * ratio
        start = self.slices[channel].start
        for i in range(size):
            derivatives[:, start + i] = s ** (size - 1 - i) * zeros / den * delay
        if part.delay:
            derivatives[:, start + size] = -s * response
        return response, derivatives


def joint_covariance(fit: GroupFit, channels: Sequence[ChannelData]) -> ParameterCovariance | None:
    """cov(θ) of the module docstring at ``fit``, over θ in :class:`_Parameters`' order (None
    where the rows leave no degree of freedom): worked out once by the choice of a group's
    structure (:func:`dc_gains`), handed to its documents (:func:`group_uncertainty`)."""
    return _joint_covariance(_Parameters(fit), channels)


def _joint_covariance(parameters: _Parameters, channels: Sequence[ChannelData]) -> ParameterCovariance | None:
    """cov(θ) of the module docstring, at the fitted θ."""
    if all(c.repeats_frequencies for c in channels):
        return _dense_joint_covariance(parameters, channels)
    return _row_joint_covariance(parameters, channels)


def _row_joint_covariance(parameters: _Parameters, channels: Sequence[ChannelData]) -> ParameterCovariance | None:
    """:func:`_joint_covariance` from J and r of every row (:func:`ident.fit.band.parameter_covariance`)."""
    theta = parameters.values
    residuals, blocks, weighted = [], [], []
    for k, c in enumerate(channels):
        scale = c.weights / (np.linalg.norm(c.weights * c.response) or 1.0)
        omega, row, _ = c.frequencies  # a dense sweep: many rows, few ω
        response, derivatives = parameters.response(theta, k, omega)
        response, derivatives = response[row], derivatives[row]
        r, d = scale * (response - c.response), scale[:, None] * derivatives
        residuals += [r.real, r.imag]
        blocks += [d.real, d.imag]
        weighted.append((c.omega, scale * c.response))
    rounding = phase_error_columns(weighted, channels[0].phase_sigma_rad if channels else None)
    return parameter_covariance(np.vstack(blocks), np.concatenate(residuals), rounding)


def _dense_joint_covariance(parameters: _Parameters, channels: Sequence[ChannelData]) -> ParameterCovariance | None:
    r""":func:`_joint_covariance` for rows that repeat their frequencies
    (:attr:`ident.fit.group.model.ChannelData.repeats_frequencies`), from sums over the rows of each
    frequency (:func:`ident.fit.band.covariance_from_moments`): the rows of frequency f share
    their derivative row :math:`D_f`, so JᵀJ is that of the rows :math:`\sqrt{\sum_i s_i^2}\,D_f`.
    A column of the phase grid (rows i of one frequency and printed point, y = s G) has
    :math:`J^TM = \sigma\,\mathrm{Re}(\bar D_f \cdot j\sum_i s_i y_i)`, a sum per column, as are
    :math:`\lVert m\rVert^2 = \sigma^2\sum_i |y_i|^2` and :math:`m^Tr = \sigma\sum_i \mathrm{Im}(\bar y_i r_i)`. 4·10⁶
    rows: 0.3 s, where the rows' SVD took 3 s (and their M, a column per printed point, would
    not fit in memory)."""
    theta = parameters.values
    sigma = channels[0].phase_sigma_rad if channels else None
    blocks, moved, column_sq, column_residual = [], [], [], []
    squares, rows = 0.0, 0
    for k, c in enumerate(channels):
        scale = c.weights / (np.linalg.norm(c.weights * c.response) or 1.0)
        omega, row, _ = c.frequencies
        response, derivatives = parameters.response(theta, k, omega)
        residual = scale * (response[row] - c.response)
        squares += float(np.sum(np.abs(residual) ** 2))
        merged = np.sqrt(np.bincount(row, scale**2, minlength=omega.size))[:, None] * derivatives
        blocks += [merged.real, merged.imag]
        rows += c.omega.size
        if sigma:
            y = scale * c.response
            printed, points = printed_points(y, sigma)  # the cells of phase_error_columns
            cells, cell = np.unique(row * points + printed.astype(np.int64), return_inverse=True)
            total = np.bincount(cell, scale * y.real) + 1j * np.bincount(cell, scale * y.imag)
            d = derivatives[cells // points]
            # M moves y by j y σ: its Re rows by −σ Im y, its Im rows by σ Re y
            moved.append((sigma * (d.imag * total.real[:, None] - d.real * total.imag[:, None])).T)
            column_sq.append(sigma**2 * np.bincount(cell, np.abs(y) ** 2))
            column_residual.append(sigma * np.bincount(cell, (np.conj(y) * residual).imag))
    rounding = (np.hstack(moved), np.concatenate(column_sq), np.concatenate(column_residual)) if moved else ()
    return covariance_from_moments(np.vstack(blocks), squares, 2 * rows - theta.size, *rounding)


def group_uncertainty(
    fit: GroupFit, channels: Sequence[ChannelData], joint: ParameterCovariance | None = None
) -> GroupUncertainty:
    """The covariance of the joint parameters at ``fit`` (see the module docstring), as standard
    errors, and each channel's delta-method band on :func:`ident.fit.channel.uncertainty.band_grid`.
    ``joint``: that covariance (:func:`joint_covariance`), where the caller has it."""
    parameters = _Parameters(fit)
    theta = parameters.values
    joint = _joint_covariance(parameters, channels) if joint is None else joint
    stderr = None if joint is None else np.sqrt(np.maximum(np.diag(joint.matrix), 0.0))

    def named(names: list[str], indices: range) -> tuple[tuple[str, float, float | None], ...]:
        return tuple(
            (n, float(theta[i]), None if stderr is None else float(stderr[i]))
            for n, i in zip(names, indices, strict=True)
        )

    shared = named(parameters.shared_names, range(parameters.n_shared))
    own, bands = [], []
    for k, c in enumerate(channels):
        own.append(named(parameters.own_names(k), range(theta.size)[parameters.slices[k]]))
        bands.append(None if joint is None else _band(parameters, theta, k, c, joint))
    return GroupUncertainty(shared, tuple(own), tuple(bands))


def _band(
    parameters: _Parameters, theta: NDArray, channel: int, data: ChannelData, joint: ParameterCovariance
) -> ResponseBand:
    omega = band_grid(data.omega)
    response, derivatives = parameters.response(theta, channel, omega)
    return band_from_derivatives(omega, response, derivatives, joint)


def dc_gains(
    fit: GroupFit, channels: Sequence[ChannelData], joint: ParameterCovariance | None = None
) -> list[tuple[float, float | None]]:
    """Each channel's DC gain :math:`\\hat G_c(0)` and its standard error from the joint
    covariance (delta method; None where the covariance is unavailable): whether the data
    resolve a static part, or leave the DC to the physics. ``joint`` as in :func:`group_uncertainty`."""
    parameters = _Parameters(fit)
    theta = parameters.values
    joint = _joint_covariance(parameters, channels) if joint is None else joint
    gains = []
    for k in range(len(channels)):
        response, derivatives = parameters.response(theta, k, np.zeros(1))
        gradient = derivatives[0].real
        stderr = None if joint is None else float(np.sqrt(max(gradient @ joint.matrix @ gradient, 0.0)))
        gains.append((float(response[0].real), stderr))
    return gains
