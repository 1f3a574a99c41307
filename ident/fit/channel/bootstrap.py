"""Bootstrap over amplitude groups: how much the fit depends on which amplitudes were run.

Each replicate redraws, at every frequency, as many rows as there are input amplitudes, with
replacement, from that frequency's rows, and refits the same structure. The spread of the
physical parameters over the replicates is reported as a standard deviation and a 95 %
percentile interval. Where the response changes with amplitude, this spread includes that
nonlinearity, which the covariance-based standard errors do not see.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ident._progress import step_done
from ident.errors import FitError
from ident.fit.channel.optimize import fit_rational
from ident.fit.channel.structure import Structure
from ident.fit.settings import FitOptions

SCHEME = "rows redrawn with replacement within each frequency (stratified by ω)"


@dataclass(frozen=True)
class BootstrapSummary:
    """Per-parameter spread over the replicates that converged to a stable model."""

    replicates: int
    seed: int
    stderr: dict[str, float]
    percentile_2_5: dict[str, float]
    percentile_97_5: dict[str, float]


def bootstrap(
    omega: ArrayLike,
    response: ArrayLike,
    structure: Structure,
    replicates: int,
    options: FitOptions | None = None,
    weights: ArrayLike | None = None,
    seed: int = 0,
) -> BootstrapSummary:
    """Refit ``replicates`` resampled data sets; see the module docstring."""
    options = options or FitOptions()
    w = np.asarray(omega, dtype=float)
    g = np.asarray(response, dtype=complex)
    row_weights = np.ones(w.size) if weights is None else np.asarray(weights, dtype=float)
    rng = np.random.default_rng(seed)
    groups = [np.flatnonzero(w == value) for value in np.unique(w)]
    values: list[list[float]] = []
    names: list[str] = []
    for _ in range(replicates):
        index = np.concatenate([rng.choice(group, size=group.size, replace=True) for group in groups])
        try:
            result = fit_rational(w[index], g[index], structure, options, row_weights[index])
        except FitError:
            continue
        finally:
            step_done()
        names = [p.name for p in result.parameters]
        values.append([p.value for p in result.parameters])
    if not values:
        raise FitError("bootstrap: no replicate produced a model")
    table = np.array(values)
    low, high = np.percentile(table, [2.5, 97.5], axis=0)
    spread = table.std(axis=0, ddof=1) if len(values) > 1 else np.zeros(len(names))
    return BootstrapSummary(
        replicates=len(values),
        seed=seed,
        stderr=dict(zip(names, spread.tolist(), strict=True)),
        percentile_2_5=dict(zip(names, low.tolist(), strict=True)),
        percentile_97_5=dict(zip(names, high.tolist(), strict=True)),
    )
