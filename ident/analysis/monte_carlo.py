"""Monte Carlo model sets: amplitude and phase-lag deviations of a sloshing model (Eqs. 15–16).

Following Section 4.3 of the paper, each sample draws an amplitude deviation
:math:`\\Delta \\sim N(0, \\sigma_\\Delta^2)` and a delay :math:`\\tau \\sim N(0, \\sigma_\\tau^2)`,
with the 3σ values given (the paper uses 50 % and 0.7 s):

.. math:: \\tilde G(s) = (1 + \\Delta)\\, G(s) \\quad (15), \\qquad
          \\tilde G(s) = e^{-\\tau s} G(s) \\text{ for } \\tau \\ge 0, \\quad
          \\tilde G_{Ms}(s) = e^{\\tau s} G_{Ms}(s) \\text{ for } \\tau < 0 \\quad (16).

A non-negative τ delays the sloshing effect itself; a negative one delays the compensation
model instead (by :math:`|\\tau|`). Each sample records which of the two it applies to, and the
sampled model carries the amplitude factor and, for τ ≥ 0, the extra delay.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ident.errors import ModelSpecError
from ident.models.transfer_function import TransferFunction

SCHEMA = "ident.model_set"
#: Far more than a Monte Carlo margin study needs, and a set that still fits in a JSON file.
MAX_SAMPLES = 100_000


@dataclass(frozen=True)
class ModelSample:
    """One perturbed model."""

    delta: float
    tau_s: float
    model: TransferFunction

    @property
    def applies_to(self) -> str:
        return "sloshing" if self.tau_s >= 0 else "compensation"


def sample_models(
    model: TransferFunction, n: int, amplitude_3sigma: float, delay_3sigma: float, seed: int
) -> list[ModelSample]:
    """``n`` perturbed models per Eqs. 15–16, reproducible with ``seed``."""
    if not 1 <= n <= MAX_SAMPLES:
        raise ModelSpecError(f"{{n}} must be from 1 to {MAX_SAMPLES}, got {n}", n="n")
    if not (amplitude_3sigma >= 0 and delay_3sigma >= 0 and np.isfinite(amplitude_3sigma + delay_3sigma)):
        raise ModelSpecError("the 3σ values must be finite and >= 0")
    rng = np.random.default_rng(seed)
    deltas = rng.normal(0.0, amplitude_3sigma / 3.0, n)
    taus = rng.normal(0.0, delay_3sigma / 3.0, n)
    samples = []
    for delta, tau in zip(deltas, taus, strict=True):
        extra = max(float(tau), 0.0)
        perturbed = TransferFunction((1.0 + delta) * model.num, model.den, model.delay_s + extra)
        samples.append(ModelSample(float(delta), float(tau), perturbed))
    return samples


def model_set_document(
    samples: list[ModelSample], base: dict[str, Any], amplitude_3sigma: float, delay_3sigma: float, seed: int
) -> dict[str, Any]:
    """The JSON document of a model set, with the sample statistics beside the requested ones."""
    from ident.analysis.records import ModelSet, checked

    deltas = np.array([s.delta for s in samples])
    taus = np.array([s.tau_s for s in samples])
    return checked(
        ModelSet,
        {
            "schema": SCHEMA,
            "schema_version": 1,
            "base_model": base,
            "method": "Liao et al. 2026, Eqs. 15-16: G~ = (1+Δ)G; e^(-τs) on the sloshing model for τ >= 0, "
            "on the compensation model for τ < 0",
            "seed": seed,
            "n": len(samples),
            "amplitude_3sigma": amplitude_3sigma,
            "delay_3sigma_s": delay_3sigma,
            "statistics": {
                "delta_mean": float(deltas.mean()),
                "delta_std": float(deltas.std(ddof=1)) if len(samples) > 1 else 0.0,
                "tau_mean_s": float(taus.mean()),
                "tau_std_s": float(taus.std(ddof=1)) if len(samples) > 1 else 0.0,
            },
            "samples": [
                {
                    "index": k,
                    "delta": s.delta,
                    "tau_s": s.tau_s,
                    "applies_to": s.applies_to,
                    "compensation_delay_s": max(-s.tau_s, 0.0),
                    "num": s.model.num.tolist(),
                    "den": s.model.den.tolist(),
                    "delay_s": s.model.delay_s,
                }
                for k, s in enumerate(samples)
            ],
        },
    )
