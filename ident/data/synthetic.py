"""Harmonic data simulated from a known transfer function, for recovery tests and benchmarks."""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from ident.data.schema import COLUMNS
from ident.models.transfer_function import TransferFunction


def simulate_harmonic(
    model: TransferFunction,
    omega: ArrayLike,
    amplitudes_deg: ArrayLike,
    *,
    tank: str = "sim",
    channel: str = "F",
    motion: str = "pitch",
    output_unit: str = "N",
    magnitude_noise: float = 0.0,
    phase_noise_deg: float = 0.0,
    amplitude_dependence: float = 0.0,
    seed: int = 0,
) -> pd.DataFrame:
    """Rows in the Appendix-B format from ``model`` at every (amplitude, ω) pair.

    The response at input amplitude A is

    .. math:: G_A = G(j\\omega)\\,(1 + \\kappa (A/\\bar A - 1))(1 + \\epsilon_m)\\,e^{j\\epsilon_\\varphi}

    with :math:`\\kappa` = ``amplitude_dependence`` (a slight gain change with amplitude, as in
    the paper's data), :math:`\\bar A` the mean amplitude, and Gaussian noise
    :math:`\\epsilon_m \\sim N(0, \\text{magnitude_noise}^2)`,
    :math:`\\epsilon_\\varphi \\sim N(0, \\text{phase_noise_deg}^2)` drawn from
    ``numpy.random.default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    w = np.asarray(omega, dtype=float)
    amplitudes = np.asarray(amplitudes_deg, dtype=float)
    records = []
    for amplitude in amplitudes:
        scale = 1.0 + amplitude_dependence * (amplitude / amplitudes.mean() - 1.0)
        g = model.freqresp(w) * scale
        g = g * (1.0 + magnitude_noise * rng.standard_normal(w.size))
        g = g * np.exp(1j * np.deg2rad(phase_noise_deg) * rng.standard_normal(w.size))
        for omega_k, g_k in zip(w, g, strict=True):
            records.append(
                {
                    "tank": tank,
                    "motion": motion,
                    "input_amplitude_deg": float(amplitude),
                    "omega_rad_s": float(omega_k),
                    "channel": channel,
                    "output_amplitude": float(abs(g_k) * np.deg2rad(amplitude)),
                    "output_phase_deg": float(np.degrees(np.angle(g_k))),
                    "output_unit": output_unit,
                    "source_table": f"simulated (seed {seed})",
                }
            )
    return pd.DataFrame.from_records(records, columns=list(COLUMNS))
