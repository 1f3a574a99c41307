"""Benchmark: ident against scikit-rf's VectorFitting, on the same machine in the same run.

Run ``pip install '.[bench]' && python benchmarks/bench_fit.py`` from the repository root. It
prints one table:

* the 12 paper channels: ident with the paper's structure and ``--delay auto`` (on every row),
  scikit-rf with the same number of poles (and a constant, plus a proportional term where the
  numerator order exceeds the denominator's) on the per-frequency complex means, which is the
  target of an unweighted fit to all rows. scikit-rf has no delay and no polynomial part of
  order 2, so it cannot fit the pure polynomials and gains (n/a);
* Gustavsen's classic 18-pole test function (vectfit3's ex2), 100 frequencies;
* synthetic stable systems of orders 2–30 (proper, with a constant), N = 10 … 10⁵ points, each
  also fitted with ``--method vf --no-refine`` (vector fitting alone, like scikit-rf) to show
  what the refinement and the uncertainty analysis cost.

Accuracy is ‖Ĝ − Ḡ‖/‖Ḡ‖ against the fitted samples (the per-frequency means on paper data);
time is the median wall time of repeated fits. ``--quick`` drops the two largest N.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ident.data import complex_response, frequency_means
from ident.data.synthetic import gustavsen_ex2
from ident.fit import FitOptions, Structure, fit_rational, table2_preset
from ident.pipeline import load_source

ROOT = Path(__file__).resolve().parents[1]


def _median_time(function: Callable[[], np.ndarray], repeats: int) -> tuple[float, np.ndarray]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def _relative(fitted: np.ndarray, target: np.ndarray) -> float:
    return float(np.linalg.norm(fitted - target) / np.linalg.norm(target))


def _skrf_fit(omega: np.ndarray, response: np.ndarray, n_poles: int, proportional: bool) -> np.ndarray | None:
    """scikit-rf VectorFitting on (ω, G); the model's response at ω, or None if it cannot fit."""
    import skrf
    from skrf.vectorFitting import VectorFitting

    if n_poles == 0:
        return None
    frequency = skrf.Frequency.from_f(omega / (2 * np.pi), unit="hz")
    network = skrf.Network(frequency=frequency, s=response.reshape(-1, 1, 1))
    fitter = VectorFitting(network)
    fitter.vector_fit(
        n_poles_real=n_poles % 2,
        n_poles_cmplx=n_poles // 2,
        init_pole_spacing="log",
        fit_constant=True,
        fit_proportional=proportional,
        enforce_dc=False,
    )
    return fitter.get_model_response(0, 0, omega / (2 * np.pi))


def _row(case: str, n: int, order: str, ident: tuple[float, float], skrf: tuple[float, float] | None) -> str:
    ident_time, ident_error = ident
    if skrf is None:
        return f"| {case} | {n} | {order} | {ident_error:.3e} | n/a | {1e3 * ident_time:.1f} | n/a | n/a |"
    skrf_time, skrf_error = skrf
    return (
        f"| {case} | {n} | {order} | {ident_error:.3e} | {skrf_error:.3e} | {1e3 * ident_time:.1f} | "
        f"{1e3 * skrf_time:.1f} | {ident_time / skrf_time:.2f} |"
    )


def paper_channels(repeats: int) -> list[str]:
    source = load_source(ROOT / "cfd_data" / "appendix_b.csv")
    rows_out, times = [], []
    for (tank, channel), preset in table2_preset().items():
        rows = source.rows(tank, channel)
        omega, g = rows["omega_rad_s"].to_numpy(float), complex_response(rows)
        means = frequency_means(rows)
        w_means, g_means = means["omega_rad_s"].to_numpy(float), means["G"].to_numpy(complex)
        structure = Structure(preset.num_order, preset.den_order, "auto")
        elapsed, model = _median_time(lambda: fit_rational(omega, g, structure).model, repeats)  # noqa: B023
        times.append(elapsed)
        ident = (elapsed, _relative(model.freqresp(w_means), g_means))
        skrf = None
        if preset.den_order and preset.num_order <= preset.den_order + 1:
            proportional = preset.num_order > preset.den_order
            s_elapsed, fitted = _median_time(
                lambda: _skrf_fit(w_means, g_means, preset.den_order, proportional),  # noqa: B023
                repeats,
            )
            skrf = (s_elapsed, _relative(fitted, g_means))
        order = f"{preset.num_order}/{preset.den_order}+τ"
        rows_out.append(_row(f"paper {tank} {channel}", len(rows), order, ident, skrf))
    rows_out.append(f"| paper channels, median ident time | | | | | {1e3 * statistics.median(times):.1f} | | |")
    return rows_out


def gustavsen_case(repeats: int) -> list[str]:
    omega = 2 * np.pi * np.linspace(1.0, 1e5, 100)
    g = gustavsen_ex2(omega)
    options = FitOptions(method="vf")
    elapsed, model = _median_time(lambda: fit_rational(omega, g, Structure(19, 18, "none"), options).model, repeats)
    s_elapsed, fitted = _median_time(lambda: _skrf_fit(omega, g, 18, True), repeats)
    return [
        _row(
            "Gustavsen ex2",
            100,
            "19/18",
            (elapsed, _relative(model.freqresp(omega), g)),
            (s_elapsed, _relative(fitted, g)),
        )
    ]


def _synthetic_system(order: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Stable poles log-spaced over 1–100 rad/s (complex pairs, one real pole if odd), residues."""
    pairs = order // 2
    natural = np.geomspace(1.0, 100.0, max(pairs, 1))[:pairs]
    damping = rng.uniform(0.02, 0.3, pairs)
    poles = [-z * w + 1j * w * np.sqrt(1 - z**2) for z, w in zip(damping, natural, strict=True)]
    if order % 2:
        poles.append(-10.0 + 0j)
    residues = [w * (rng.uniform(-1, 1) + 1j * rng.uniform(-1, 1)) for w in np.abs(poles)]
    return np.array(poles), np.array(residues)


def synthetic(sizes: list[int], orders: list[int], repeats: int) -> list[str]:
    rng = np.random.default_rng(2026)
    rows_out = []
    for n_points in sizes:
        omega = np.geomspace(0.3, 300.0, n_points)
        for order in orders:
            if 2 * order + 1 > 2 * n_points:
                continue
            poles, residues = _synthetic_system(order, rng)
            s = 1j * omega
            g = np.full(omega.size, 0.5 + 0j)
            for pole, residue in zip(poles, residues, strict=True):
                g = g + (
                    residue / (s - pole) + np.conj(residue) / (s - np.conj(pole))
                    if pole.imag
                    else residue.real / (s - pole)
                )
            structure = Structure(order, order, "none")
            reps = repeats if n_points <= 1000 else 1
            elapsed, model = _median_time(
                lambda: fit_rational(omega, g, structure, FitOptions(method="vf")).model,  # noqa: B023
                reps,
            )
            s_elapsed, fitted = _median_time(lambda: _skrf_fit(omega, g, order, False), reps)  # noqa: B023
            ident = (elapsed, _relative(model.freqresp(omega), g))
            skrf = (s_elapsed, _relative(fitted, g))
            rows_out.append(_row("synthetic", n_points, f"{order}/{order}", ident, skrf))
            quick, start_only = _median_time(
                lambda: fit_rational(omega, g, structure, FitOptions(method="vf", refine=False)).model,  # noqa: B023
                reps,
            )
            start = (quick, _relative(start_only.freqresp(omega), g))
            rows_out.append(_row("synthetic, ident --method vf --no-refine", n_points, f"{order}/{order}", start, skrf))
    return rows_out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip N = 10⁴ and 10⁵")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    import numpy
    import scipy
    import skrf

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.platform()}; "
        f"Python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
        f"scikit-rf {skrf.__version__}"
    )
    columns = ["case", "N", "num/den", "ident rel. error", "scikit-rf rel. error", "ident ms", "scikit-rf ms", "ratio"]
    print("| " + " | ".join(columns) + " |")
    print("|---|---|---|---|---|---|---|---|")
    sizes = [10, 100, 1000] if args.quick else [10, 100, 1000, 10_000, 100_000]
    for line in paper_channels(args.repeats) + gustavsen_case(args.repeats) + synthetic(sizes, [2, 6, 10, 18, 30], 3):
        print(line, flush=True)


if __name__ == "__main__":
    main()
