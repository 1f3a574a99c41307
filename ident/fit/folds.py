"""Which frequencies cross-validation leaves out.

Leave-one-frequency-out CV leaves out each interior frequency in turn: every one but the lowest
and the highest, since leaving out an end tests extrapolation, and moves the band in which the
credible poles may lie. CFD campaigns have five to ten frequencies, and then every interior one
is a fold. Dense data (a measured or simulated response at hundreds or thousands of frequencies)
would need as many refits, each from scratch; there the folds are :data:`MAX_FOLDS` interior
frequencies evenly spaced by rank, which keeps each fold a frequency deleted and refitted.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: The most frequencies left out, one per fold.
MAX_FOLDS = 12


def held_out_frequencies(omega: ArrayLike) -> NDArray[np.float64]:
    """The interior frequencies of ``omega`` that the folds leave out, ascending."""
    interior = np.unique(np.asarray(omega, dtype=float))[1:-1]
    if interior.size <= MAX_FOLDS:
        return interior
    return interior[np.round(np.linspace(0, interior.size - 1, MAX_FOLDS)).astype(int)]
