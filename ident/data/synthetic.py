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


#: Gustavsen's 18-pole test function (vectfit3's ``ex2``): poles and residues in rad/s, the
#: upper member of each conjugate pair listed once; f(s) = Σ r/(s − p) + 0.2 + 2·10⁻⁵ s.
EX2_POLES = 2 * np.pi * np.array(
    [-4500, -41000, -100 + 5e3j, -120 + 15e3j, -3e3 + 35e3j, -200 + 45e3j, -1500 + 45e3j, -500 + 70e3j,
     -1e3 + 73e3j, -2e3 + 90e3j]
)  # fmt: skip
EX2_RESIDUES = 2 * np.pi * np.array(
    [-3000, -83000, -5 + 7e3j, -20 + 18e3j, 6e3 + 45e3j, 40 + 60e3j, 90 + 10e3j, 5e4 + 8e4j, 1e3 + 45e3j,
     -5e3 + 92e3j]
)  # fmt: skip


def gustavsen_ex2(omega: ArrayLike) -> np.ndarray:
    """Gustavsen's 18-pole test response at ``omega`` (rad/s), order 19/18 (improper by one).

    From the vector-fitting package of B. Gustavsen (SINTEF), example ``ex2``; see
    doi:10.1109/61.772353.
    """
    s = 1j * np.asarray(omega, dtype=float)
    total = 0.2 + 2e-5 * s
    for pole, residue in zip(EX2_POLES, EX2_RESIDUES, strict=True):
        total = total + residue / (s - pole)
        if pole.imag:
            total = total + np.conj(residue) / (s - np.conj(pole))
    return total


def gustavsen_ex2_poles() -> np.ndarray:
    """All 18 poles of :func:`gustavsen_ex2`, conjugates included."""
    return np.concatenate([EX2_POLES, np.conj(EX2_POLES[EX2_POLES.imag != 0])])
