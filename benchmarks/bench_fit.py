"""Benchmark: ident against scikit-rf's VectorFitting, on the same machine in the same run.

Run ``pip install '.[bench]' && python benchmarks/bench_fit.py`` from the repository root. It
prints one table, then the median paper-channel time and how ident's time grows with N.

Three fits per case:

* *ident*: the default fit (``ident fit``): linear start, global search where the data are
  sparse, refinement, lmfit polish with covariance and confidence band;
* *VF alone*: ``--method vf --no-refine`` with no delay, which is the job scikit-rf does: vector
  fitting, then the residues on the final poles;
* *scikit-rf*: ``VectorFitting.vector_fit`` with the same structure: the same number of poles,
  a constant where the numerator order is at least the denominator's, and a proportional term
  where it exceeds it.

Cases:

* the 12 paper channels: ident with the paper's structure and ``--delay auto`` on every row;
  VF alone and scikit-rf on the per-frequency complex means (the target of an unweighted fit
  to all rows), without a delay, which neither has. scikit-rf has no polynomial part of order 2,
  so it cannot fit the pure polynomials and gains (n/a); VF alone is n/a there too, as there is
  nothing to relocate;
* Gustavsen's classic 18-pole test function (vectfit3's ex2), 100 frequencies;
* synthetic stable systems of orders 2–30 (proper, with a constant), N = 10 … 10⁵ points.

Accuracy is ‖Ĝ − G‖/‖G‖ against the fitted samples (the per-frequency means on paper data);
time is the median wall time of repeated fits. ``--quick`` drops the two largest N.

The column *lmfit floor* is what lmfit alone costs at the case's size: ``lmfit.minimize``
(``least_squares`` with an analytic Jacobian, as in the polish) on a linear least-squares
problem with the fit's number of real parameters and rows, started at its solution. The default
fit runs lmfit once for its covariance, so it cannot take less than this; where the floor
exceeds scikit-rf's whole fit, no default fit can be faster than scikit-rf.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _timing import median_time, relative_error

from ident.data import complex_response, frequency_means
from ident.data.synthetic import gustavsen_ex2
from ident.fit import FitOptions, Structure, fit_rational
from ident.fit.channel.structure import table2_preset
from ident.models.transfer_function import TransferFunction
from ident.source import load_source

ROOT = Path(__file__).resolve().parents[1]


def _skrf_fit(omega: np.ndarray, response: np.ndarray, num_order: int, n_poles: int) -> np.ndarray | None:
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
        fit_constant=num_order >= n_poles,
        fit_proportional=num_order > n_poles,
        enforce_dc=False,
    )
    return fitter.get_model_response(0, 0, omega / (2 * np.pi))


def _lmfit_floor(rows: int, n_parameters: int, repeats: int) -> float:
    """Median seconds of lmfit on a linear problem (``rows`` real residuals) started at its solution."""
    import lmfit

    matrix = np.random.default_rng(0).standard_normal((rows, n_parameters))
    target = matrix.sum(axis=1)
    names = [f"p{k}" for k in range(n_parameters)]

    def values(params: lmfit.Parameters) -> np.ndarray:
        return np.array([params[name].value for name in names])

    def run() -> None:
        params = lmfit.Parameters()
        for name in names:
            params.add(name, value=1.0)
        lmfit.minimize(lambda p: matrix @ values(p) - target, params, method="least_squares", jac=lambda p: matrix)

    return median_time(run, repeats)[0]


Result = tuple[float, float]  # (median seconds, relative error)


def _row(
    case: str, n: int, structure: Structure, ident: Result, alone: Result | None, skrf: Result | None, repeats: int
) -> str:
    delay = "+τ" if structure.delay_is_free else ""
    cells = [case, str(n), f"{structure.num_order}/{structure.den_order}{delay}"]
    results = (ident, alone, skrf)
    cells += ["n/a" if r is None else f"{r[1]:.2e}" for r in results]
    cells += ["n/a" if r is None else f"{1e3 * r[0]:.1f}" for r in results]
    cells.append(f"{1e3 * _lmfit_floor(2 * n, structure.n_real_parameters, repeats):.1f}")
    cells += ["n/a" if r is None or skrf is None else f"{r[0] / skrf[0]:.2f}" for r in (ident, alone)]
    return "| " + " | ".join(cells) + " |"


def _fit(omega: np.ndarray, g: np.ndarray, structure: Structure, options: FitOptions, repeats: int) -> Result:
    elapsed, model = median_time(lambda: fit_rational(omega, g, structure, options).model, repeats)
    return elapsed, relative_error(model.freqresp(omega), g)


def _skrf(omega: np.ndarray, g: np.ndarray, num_order: int, n_poles: int, repeats: int) -> Result | None:
    if n_poles == 0:
        return None
    elapsed, fitted = median_time(lambda: _skrf_fit(omega, g, num_order, n_poles), repeats)
    return elapsed, relative_error(fitted, g)


VF_ALONE = FitOptions(method="vf", refine=False)


def paper_channels(repeats: int) -> tuple[list[str], list[float]]:
    source = load_source(ROOT / "cfd_data" / "appendix_b.csv")
    rows_out, times = [], []
    for (tank, channel), preset in table2_preset().items():
        rows = source.rows(tank, channel)
        omega, g = rows["omega_rad_s"].to_numpy(float), complex_response(rows)
        means = frequency_means(rows)
        w_means, g_means = means["omega_rad_s"].to_numpy(float), means["G"].to_numpy(complex)
        structure = Structure(preset.num_order, preset.den_order, "auto")
        elapsed, model = median_time(lambda: fit_rational(omega, g, structure).model, repeats)  # noqa: B023
        times.append(elapsed)
        ident = (elapsed, relative_error(model.freqresp(w_means), g_means))
        # the job scikit-rf does: vector fitting alone, no delay, on the means
        undelayed = Structure(preset.num_order, preset.den_order, "none")
        alone = _fit(w_means, g_means, undelayed, VF_ALONE, repeats) if preset.den_order else None
        skrf = None
        if preset.num_order <= preset.den_order + 1:
            skrf = _skrf(w_means, g_means, preset.num_order, preset.den_order, repeats)
        rows_out.append(_row(f"paper {tank} {channel}", len(rows), structure, ident, alone, skrf, repeats))
    return rows_out, times


def gustavsen_case(repeats: int) -> list[str]:
    omega = 2 * np.pi * np.linspace(1.0, 1e5, 100)
    g = gustavsen_ex2(omega)
    structure = Structure(19, 18, "none")
    ident = _fit(omega, g, structure, FitOptions(), repeats)
    alone = _fit(omega, g, structure, VF_ALONE, repeats)
    return [_row("Gustavsen ex2", 100, structure, ident, alone, _skrf(omega, g, 19, 18, repeats), repeats)]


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


def synthetic(sizes: list[int], orders: list[int], repeats: int) -> tuple[list[str], dict[int, dict[int, float]]]:
    rng = np.random.default_rng(2026)
    rows_out, times = [], {order: {} for order in orders}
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
            ident = _fit(omega, g, structure, FitOptions(), reps)
            times[order][n_points] = ident[0]
            alone = _fit(omega, g, structure, VF_ALONE, reps)
            skrf = _skrf(omega, g, order, order, reps)
            rows_out.append(_row("synthetic", n_points, structure, ident, alone, skrf, reps))
    return rows_out, times


def _growth(times: dict[int, dict[int, float]]) -> str:
    """Least-squares slope of log time against log N per order, over N ≥ 10³."""
    slopes = []
    for order, by_size in times.items():
        sizes = sorted(n for n in by_size if n >= 1000)
        if len(sizes) >= 2:
            slope = np.polyfit(np.log(sizes), np.log([by_size[n] for n in sizes]), 1)[0]
            slopes.append(f"order {order}: N^{slope:.2f}")
    if not slopes:
        return "ident time growth: needs N ≥ 10⁴ as well as 10³ (run without --quick)"
    return "ident time growth over N ≥ 10³ (default fit): " + ", ".join(slopes)


def scaling() -> str:
    """Whole-process ``ident fit`` of a 2/2 + τ channel on 10⁴ and 10⁵ frequencies × 3 amplitudes."""
    import pandas as pd

    from ident.data.harmonic import harmonic_csv_text

    model = TransferFunction([300.0, 2000.0], [1.0, 0.6, 9.0], 0.3)
    seconds = {}
    with tempfile.TemporaryDirectory() as folder:
        for n in (10_000, 100_000):
            omega = np.repeat(np.geomspace(0.5, 10.0, n), 3)
            amplitude = np.tile([5.0, 10.0, 20.0], n)
            g = model.freqresp(omega) * (1 + 0.01 * np.sin(37 * omega))
            table = pd.DataFrame({
                "tank": "sim", "motion": "pitch", "input_amplitude_deg": amplitude, "omega_rad_s": omega,
                "channel": "Fz", "output_amplitude": np.abs(g) * np.deg2rad(amplitude),
                "output_phase_deg": np.degrees(np.angle(g)), "output_unit": "N", "source_table": "sim",
            })  # fmt: skip
            path = Path(folder) / f"h{n}.csv"
            path.write_text(harmonic_csv_text(table), encoding="utf-8")
            start = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "ident", "fit", "--data", str(path), "--tank", "sim", "--channel", "Fz",
                 "--num-order", "2", "--den-order", "2", "--delay", "auto", "--out-dir", str(Path(folder) / "m")],
                check=True, capture_output=True,
            )  # fmt: skip
            seconds[n] = time.perf_counter() - start
    return (
        f"scaling, whole `ident fit` process, 2/2 + τ, × 3 amplitudes: 10⁴ frequencies {seconds[10_000]:.1f} s, "
        f"10⁵ {seconds[100_000]:.1f} s, ratio {seconds[100_000] / seconds[10_000]:.1f}×"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip N = 10⁴ and 10⁵")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    # lmfit warns when it takes the square root of a singular covariance's diagonal; the table
    # reports accuracy and time, and the warning text would only break it up
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="lmfit")
    import numpy
    import scipy
    import skrf

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.platform()}; "
        f"Python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
        f"scikit-rf {skrf.__version__}"
    )
    columns = ["case", "N", "num/den", "ident rel. error", "VF alone rel. error", "scikit-rf rel. error"]
    columns += ["ident ms", "VF alone ms", "scikit-rf ms", "lmfit floor ms", "ident / scikit-rf"]
    columns += ["VF alone / scikit-rf"]
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    sizes = [10, 100, 1000] if args.quick else [10, 100, 1000, 10_000, 100_000]
    paper, paper_times = paper_channels(args.repeats)
    for line in paper + gustavsen_case(args.repeats):
        print(line, flush=True)
    synthetic_rows, times = synthetic(sizes, [2, 6, 10, 18, 30], 3)
    for line in synthetic_rows:
        print(line, flush=True)
    print(f"\npaper channels, median ident time: {1e3 * statistics.median(paper_times):.1f} ms")
    print(_growth(times))
    if not args.quick:
        print(scaling())


if __name__ == "__main__":
    main()
