"""The delay τ of :math:`e^{-\\tau s}N(s)/D(s)`: how a user gives it, its range, and its grid.

A free delay is searched over :math:`[0, \\tau_{max}]`, by default one period at the highest data
frequency, :math:`\\tau_{max} = 2\\pi/\\omega_{max}`: beyond, its phase at ω_max wraps round and
trades with the rational part. Both engines start the search from the best point of one grid,
an eighth of a period apart at ω_max, so that no basin of the phase is missed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import ModelSpecError
from ident.models.transfer_function import MAX_DELAY_S

__all__ = ["FREE", "NONE", "default_max_delay", "delay_grid", "parse_delay"]

#: ``--delay`` values: fitted (τ ≥ 0), or none (τ = 0); any other is a fixed τ in seconds.
FREE = "auto"
NONE = "none"
#: The grid's step, in radians of phase at the highest data frequency.
GRID_STEP_RAD = np.pi / 4


def parse_delay(text: str) -> str | float:
    """Read a ``--delay`` value: ``auto``, ``none`` or a number of seconds from 0 to 100.

    Examples
    --------
    >>> parse_delay("Auto"), parse_delay("0.5")
    ('auto', 0.5)
    """
    value = text.strip().lower()
    if value in (FREE, NONE):
        return value
    try:
        seconds = float(value)
    except ValueError:
        raise ModelSpecError(f"{{p}} must be 'auto', 'none' or a number of seconds, got {text!r}", p="delay") from None
    if not math.isfinite(seconds) or not 0 <= seconds <= MAX_DELAY_S:
        raise ModelSpecError(f"{{p}} must be a number of seconds from 0 to {MAX_DELAY_S:g}, got {text!r}", p="delay")
    return seconds


def default_max_delay(omega: ArrayLike) -> float:
    """Upper end of a delay search: one period at the highest frequency, :math:`2\\pi/\\omega_{max}` (s).

    Examples
    --------
    >>> round(default_max_delay([1.05, 2.09, 3.14]), 4)
    2.001
    """
    return float(2.0 * np.pi / np.max(omega))


def delay_grid(max_delay_s: float, omega_max: float) -> NDArray[np.float64]:
    """τ from 0 to ``max_delay_s``, :data:`GRID_STEP_RAD` of phase apart at ``omega_max`` (s).

    Examples
    --------
    >>> delay_grid(2.0, 3.14).round(3).tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
    """
    step = GRID_STEP_RAD / omega_max
    return np.linspace(0.0, max_delay_s, max(2, int(np.ceil(max_delay_s / step)) + 1))
