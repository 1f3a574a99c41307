"""Diagnosis: the 95 % band of a fit to quantised phases, and what is left of its excess.

Run ``python benchmarks/diagnose_rounding_band.py`` from the repository root. It prints one
table (about 30 s on 2 cores). Not a speed benchmark: it measures the band of issue #25's
acceptance point (93–97 % coverage on 200 quantised data sets):

* the data sets of ``tests/test_rounding.py`` (a second-order load, 10 frequencies × 3
  amplitudes, 1 % gain and 0.5° phase noise, phases printed on 11.25°), each fitted with the
  grid's σ; at the data frequencies, the share where the written band (± each standard error
  times its multiplier, ``ident.fit.band.half_width_multipliers``) holds the true |G| and ∠G,
  the share ± 1.96 standard errors would hold, and the spread of the z-scores (error / standard
  error: 1 where the standard errors are right); and how often the scatter estimate before the
  restricted likelihood, (‖r‖² − the rounding's mean share)/dof, was clipped at 0, and its mean
  over the new one's;
* the rounding errors of the rows of one frequency, simulated: ``ident.fit.band`` takes the rows
  that print the same grid point to share one error, so the mean of n of them has the grid's
  whole variance Δ²/12. Their phases differ by the noise, which dithers the rounding: their
  errors correlate by ρ < 1, and the mean's variance is (1 + (n − 1)ρ)/n of Δ²/12. This is what
  keeps the z-scores' spread below 1; the spread of the true phases below the grid, which would
  calibrate it, is not in printed data.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ident.data.resolution import phase_sigma_rad  # noqa: E402
from ident.fit import Structure, fit_rational  # noqa: E402
from tests.test_rounding import FREQUENCIES, STEP_DEG, _quantised, _random_system  # noqa: E402

#: the module whose s² the table compares (a name of its own: a fit's band is ``band`` below)
covariance_module = importlib.import_module("ident.fit.band")
SETS = 200
PHASE_NOISE_DEG, AMPLITUDES = 0.5, 3


def band_z_scores() -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
    """The z-scores of |G| and ∠G at the data frequencies of every set, the shares of them that
    the written band holds, and each fit's scatter s² by restricted likelihood beside the
    estimate before it, (‖r‖² − Σλ)/dof clipped at 0 (Σλ: the rounding's mean share of ‖r‖²)."""
    sigma = phase_sigma_rad(STEP_DEG)
    magnitude, phase, held_magnitude, held_phase, scatters = [], [], [], [], []
    restricted = covariance_module.scatter_beside_rounding

    def recorded(squares: float, dof: int, along: np.ndarray, spread: np.ndarray) -> float:
        s2 = restricted(squares, dof, along, spread)
        scatters.append((s2, max(squares - float(spread.sum()), 0.0) / dof))
        return s2

    covariance_module.scatter_beside_rounding = recorded
    for seed in range(SETS):
        true = _random_system(seed)
        omega, response = _quantised(true, seed)
        fit = fit_rational(omega, response, Structure(1, 2, "none"), phase_sigma_rad=sigma)
        band, grid, at = fit.band, np.log(fit.band.omega), np.log(FREQUENCIES)
        exact, fitted = true.freqresp(FREQUENCIES), fit.model.freqresp(FREQUENCIES)
        z_magnitude = (np.abs(fitted) - np.abs(exact)) / np.interp(at, grid, band.magnitude_stderr)
        z_phase = np.degrees(np.angle(fitted / exact)) / np.interp(at, grid, band.phase_stderr_deg)
        magnitude += list(z_magnitude)
        phase += list(z_phase)
        held_magnitude += list(np.abs(z_magnitude) <= np.interp(at, grid, band.magnitude_multiplier))
        held_phase += list(np.abs(z_phase) <= np.interp(at, grid, band.phase_multiplier))
    covariance_module.scatter_beside_rounding = restricted
    held = float(np.mean(held_magnitude)), float(np.mean(held_phase))
    return np.array(magnitude), np.array(phase), *held, np.array(scatters)


def rows_rounding_correlation(samples: int = 200_000) -> tuple[float, float]:
    """The correlation of two rows' rounding errors at one frequency, and the variance of the
    mean of AMPLITUDES rows' errors over Δ²/12, simulated (true phase uniform on the grid)."""
    rng = np.random.default_rng(0)
    phase = rng.uniform(0.0, STEP_DEG, samples)[:, None] + rng.normal(0.0, PHASE_NOISE_DEG, (samples, AMPLITUDES))
    errors = np.round(phase / STEP_DEG) * STEP_DEG - phase
    return float(np.corrcoef(errors[:, 0], errors[:, 1])[0, 1]), float(errors.mean(axis=1).var() / (STEP_DEG**2 / 12))


def main() -> None:
    magnitude, phase, held_magnitude, held_phase, scatters = band_z_scores()
    rho, mean_variance = rows_rounding_correlation()
    print(f"{SETS} quantised data sets ({STEP_DEG}° grid, {PHASE_NOISE_DEG}° phase noise, {AMPLITUDES} amplitudes)")
    print("| quantity | |G| | ∠G |")
    print("|---|---|---|")
    print(f"| coverage of the written band | {held_magnitude:.4f} | {held_phase:.4f} |")
    print(f"| coverage of ±1.96 standard errors | {np.mean(np.abs(magnitude) <= 1.96):.4f} | "
          f"{np.mean(np.abs(phase) <= 1.96):.4f} |")  # fmt: skip
    print(f"| spread of the z-scores (1 if the standard errors are right) | {np.std(magnitude):.3f} | "
          f"{np.std(phase):.3f} |")  # fmt: skip
    print(f"| fits whose s² the estimate before clipped at 0 | {np.mean(scatters[:, 1] == 0):.2f} | |")
    ratio = scatters[:, 1].mean() / scatters[:, 0].mean()
    print(f"| that estimate's mean over the restricted likelihood's | {ratio:.1f} | |")
    print(f"| two rows' rounding errors, correlation (the band assumes 1) | {rho:.3f} | |")
    print(f"| variance of the mean of {AMPLITUDES} rows' rounding errors / (Δ²/12) (the band assumes 1) | "
          f"{mean_variance:.3f} | (its square root {np.sqrt(mean_variance):.3f}) |")  # fmt: skip


if __name__ == "__main__":
    main()
