"""Benchmark: the shared-mode group engine against scikit-rf's VectorFitting, dense data, same run.

Run ``pip install '.[bench]' && python benchmarks/bench_group_engine.py`` from the repository
root (``--quick`` stops at 10⁴ frequencies, ``--engine-only`` leaves out the default fit). It
prints one table with the machine it ran on.

The data: four channels that share two modes (ωn 2.0 and 3.3 rad/s, ζ 0.08 and 0.15), each its
own residues and a constant, at N frequencies spaced logarithmically over 0.5–8 rad/s, with 1 %
complex noise (seeded). Two fits of the same structure (2 modes, a constant per channel, no
delay), each timed as the median of ``--repeats`` runs in this process:

* *ident*: :func:`ident.fit.group.solve.fit_group` (stage 1, the poles by variable projection
  from its grid of starts; stage 2, each channel's residues and constant);
* *scikit-rf*: ``VectorFitting.vector_fit`` on the four responses as one 2-port, with two
  complex poles and a constant, which is its common-pole fit of the same model.

Accuracy is ‖Ĝ − G‖/‖G‖ over all channels against the noise-free truth; 1 % noise puts both
near 0.006 when they find the modes.

Then the default ``ident fit --all`` (the structure chosen by cross-validation: 13 candidates
on at most 256 of the frequencies, 4 interleaved folds each refitted from scratch, then the
chosen structure fitted to every row) on the first three channels, as a harmonic CSV at 10² and
10⁴ frequencies, run as a user runs it (a fresh process, CPU seconds of the process and its
workers; the median of ``--repeats`` runs), against two measures of scikit-rf's fit of those
three responses (a symmetric 2-port, s₁₂ = s₂₁, which gives scikit-rf a quarter more rows than
the three channels hold), structure given:

* its fit call in this process (the median of ``--repeats``), which leaves out what any user
  pays first: starting Python, the imports (ident's alone take 3–7 times scikit-rf's fit call at
  10⁴) and reading the file;
* its job as a user runs it (``_skrf_job.py``): a fresh process that imports scikit-rf, reads
  the same CSV, fits and writes the model, run in turn with ours. Issue #25's scikit-rf figure
  at 10², "0.4–1.2 s for the same job", is this measure: the fit call alone takes milliseconds.

Its accuracy is that of the models the command wrote. With ``--auto`` a last row times the like
job at 10⁴ with scikit-rf choosing its structure too (``VectorFitting.auto_fit``).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import warnings
from importlib import import_module
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from _timing import compile_package, median_time, relative_error, timed_process

from ident.data.harmonic import harmonic_csv_text
from ident.fit.group.model import ChannelData, ChannelPart, GroupStructure

if TYPE_CHECKING:  # scikit-rf is imported where it is timed
    from skrf.vectorFitting import VectorFitting

ROOT = Path(__file__).resolve().parents[1]
MODES = ((2.0, 0.08), (3.3, 0.15))
#: Per channel: the residue pair (u, v) of each mode, (u s + v)/(s² + 2ζωn s + ωn²), and a constant.
CHANNELS = (
    ((2.0, 5.0), (1.0, -3.0), 0.5),
    ((-1.5, 2.0), (3.0, 4.0), -1.0),
    ((0.5, -4.0), (-2.0, 6.0), 2.0),
    ((1.0, 1.0), (1.5, -2.5), 0.2),
)
NOISE = 0.01


def truth(omega: np.ndarray) -> np.ndarray:
    """The four channels' noise-free responses at ω (rad/s), shape (4, N)."""
    s = 1j * omega
    rows = []
    for residues, constant in ((c[:2], c[2]) for c in CHANNELS):
        g = np.full(omega.size, constant, dtype=complex)
        for (u, v), (wn, zeta) in zip(residues, MODES, strict=True):
            g += (u * s + v) / (s * s + 2 * zeta * wn * s + wn * wn)
        rows.append(g)
    return np.array(rows)


def noisy(omega: np.ndarray, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = truth(omega)
    return g * (1 + NOISE * (rng.standard_normal(g.shape) + 1j * rng.standard_normal(g.shape)) / np.sqrt(2))


def ident_group(omega: np.ndarray, data: np.ndarray) -> np.ndarray:
    fit_group = import_module("ident.fit.group.solve").fit_group
    part = ChannelPart(True, 0)
    channels = [ChannelData(omega, g, np.ones(omega.size)) for g in data]
    fit = fit_group(channels, GroupStructure(2, 0, (part,) * len(channels), (part,) * len(channels)))
    return np.array([model.freqresp(omega) for model in fit.models])


def _vector_fitting(omega: np.ndarray, data: np.ndarray) -> VectorFitting:
    """scikit-rf's ``VectorFitting`` of the responses ``data``: 4 as a 2-port, or 3 as a symmetric one."""
    import skrf
    from skrf.vectorFitting import VectorFitting

    c = data if len(data) == 4 else np.array([data[0], data[1], data[1], data[2]])
    frequency = skrf.Frequency.from_f(omega / (2 * np.pi), unit="hz")
    return VectorFitting(skrf.Network(frequency=frequency, s=np.moveaxis(c.reshape(2, 2, -1), 2, 0)))


def _responses(fitter: VectorFitting, omega: np.ndarray, count: int) -> np.ndarray:
    """The fitted model's responses at ω, in the order of the ``count`` responses fitted."""
    f = omega / (2 * np.pi)
    responses = [fitter.get_model_response(i, j, f) for i, j in ((0, 0), (0, 1), (1, 0), (1, 1))]
    return np.array(responses if count == 4 else [responses[0], responses[1], responses[3]])


def skrf_fit(omega: np.ndarray, data: np.ndarray) -> np.ndarray:
    """scikit-rf's common-pole fit of the responses ``data`` (4 of them, or 3 as a symmetric 2-port)."""
    fitter = _vector_fitting(omega, data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitter.vector_fit(n_poles_real=0, n_poles_cmplx=2, init_pole_spacing="log", fit_constant=True,
                          fit_proportional=False)  # fmt: skip
    return _responses(fitter, omega, len(data))


#: The channels of the CSV of :func:`write_group_csv`, with their units, and the input amplitude of its rows.
CSV_NAMES, CSV_UNITS, CSV_INPUT_DEG = ("Fsx", "Fsz", "Msy"), ("N", "N", "N*m"), 5.0


def write_group_csv(path: Path, omega: np.ndarray, data: np.ndarray) -> None:
    """The first three channels as LOX pitch Fsx, Fsz, Msy, one row per frequency at 5°: each
    response the load of that attitude amplitude, so that the model fitted from them is the
    response per radian of attitude."""
    frames = []
    for name, unit, g in zip(CSV_NAMES, CSV_UNITS, data[:3], strict=True):
        frame = {"tank": "lox", "motion": "pitch", "input_amplitude_deg": CSV_INPUT_DEG, "omega_rad_s": omega}
        frame["channel"] = name
        frame |= {"output_amplitude": np.abs(g), "output_phase_deg": np.degrees(np.angle(g)), "output_unit": unit}
        frames.append(pd.DataFrame(frame | {"source_table": "synthetic"}))
    path.write_text(harmonic_csv_text(pd.concat(frames, ignore_index=True)), encoding="utf-8")


def default_fit_cpu(csv: Path, omega: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Wall and CPU seconds (the process and its workers) of ``ident fit --all`` on the CSV of
    :func:`write_group_csv`, and the responses of the models it wrote (Fsx, Fsz, Msy) at
    ``omega``, as loads of the CSV's attitude amplitude, the data's scale."""
    load_model = import_module("ident.models.document").load_model
    with tempfile.TemporaryDirectory() as folder:
        _, wall, cpu = timed_process(
            [sys.executable, "-m", "ident", "-q", "fit", "--all", "--data", str(csv), "--out-dir", folder],
            cwd=ROOT, env={**os.environ, "IDENT_CACHE_DIR": "off"}, check=True, capture_output=True,
        )  # fmt: skip
        models = [load_model(Path(folder) / f"lox_{name}.json") for name in CSV_NAMES]
    fitted = np.radians(CSV_INPUT_DEG) * np.array([model.freqresp(omega) for model in models])
    return wall, cpu, fitted


def skrf_job(csv: Path) -> tuple[float, float]:
    """Wall and CPU seconds of scikit-rf's like job as a user runs it (``_skrf_job.py``): a fresh
    interpreter that reads the CSV, fits the given structure and writes the model."""
    with tempfile.TemporaryDirectory() as folder:
        job = [sys.executable, str(Path(__file__).with_name("_skrf_job.py")), str(csv), str(Path(folder) / "m.json")]
        _, wall, cpu = timed_process(job, cwd=ROOT, check=True, capture_output=True)
    return wall, cpu


def skrf_auto_fit(omega: np.ndarray, data: np.ndarray) -> tuple[np.ndarray, int]:
    """scikit-rf's own choice of structure, ``VectorFitting.auto_fit`` (poles added until its
    error criterion holds), on the three responses as a symmetric 2-port: the responses and the
    number of poles it chose."""
    fitter = _vector_fitting(omega, data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitter.auto_fit()
    return _responses(fitter, omega, len(data)), len(fitter.poles)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="stop at 10⁴ frequencies")
    parser.add_argument("--engine-only", action="store_true", help="leave out the default fit (its last rows)")
    parser.add_argument(
        "--auto", action="store_true", help="add scikit-rf's own choice of structure (auto_fit: about 40 s a run)"
    )
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print("| case | N | ident s | scikit-rf s | ident / scikit-rf | ident error | scikit-rf error |")
    print("|---|---|---|---|---|---|---|")
    sizes = (100, 1_000, 10_000) if args.quick else (100, 1_000, 10_000, 100_000)
    warm = np.geomspace(0.5, 8.0, 50)  # imports and first calls, outside the timing
    ident_group(warm, noisy(warm)), skrf_fit(warm, noisy(warm))
    for n in sizes:
        omega = np.geomspace(0.5, 8.0, n)
        data, exact = noisy(omega), truth(omega)
        repeats = args.repeats if n <= 10_000 else 1
        ours, fitted = median_time(lambda: ident_group(omega, data), repeats)  # noqa: B023
        theirs, skrf_fitted = median_time(lambda: skrf_fit(omega, data), repeats)  # noqa: B023
        print(
            f"| group engine, fixed structure | {n} | {ours:.3f} | {theirs:.3f} | {ours / theirs:.2f} | "
            f"{relative_error(fitted, exact):.4f} | {relative_error(skrf_fitted, exact):.4f} |"
        )
    if args.engine_only:
        return
    compile_package(ROOT)  # as pip install compiles it: the run pays a user's imports
    for n in (100, 10_000):
        omega = np.geomspace(0.5, 8.0, n)
        data, exact = noisy(omega), truth(omega)[:3]
        with tempfile.TemporaryDirectory() as folder:
            csv = Path(folder) / "dense.csv"
            write_group_csv(csv, omega, data)
            runs = []  # in turn, so that a slow spell of the machine hits both alike
            for _ in range(args.repeats):
                wall, cpu, fitted = default_fit_cpu(csv, omega)
                runs.append((wall, cpu, *skrf_job(csv)))
            wall, cpu, their_wall, their_cpu = np.median(runs, axis=0).tolist()
        theirs, skrf_fitted = median_time(lambda: skrf_fit(omega, data[:3]), args.repeats)  # noqa: B023
        ours_error, their_error = relative_error(fitted, exact), relative_error(skrf_fitted, exact)
        print(f"| default `ident fit --all` (its structure chosen), 3 channels, against scikit-rf's fit call "
              f"(structure given) | {n} | {wall:.2f} wall, {cpu:.2f} CPU | {theirs:.3f} | {wall / theirs:.1f} (wall) | "
              f"{ours_error:.4f} | {their_error:.4f} |")  # fmt: skip
        print(f"| the same against scikit-rf's job as a user runs it (a fresh process: imports, the CSV, the fit of "
              f"the structure given, the model written) | {n} | {wall:.2f} wall, {cpu:.2f} CPU | {their_wall:.2f} "
              f"wall, {their_cpu:.2f} CPU | {wall / their_wall:.1f} (wall), {cpu / their_cpu:.1f} (CPU) | "
              f"{ours_error:.4f} | {their_error:.4f} |")  # fmt: skip
    if args.auto:  # on the 10⁴ frequencies
        auto_time, (auto_fitted, poles) = median_time(lambda: skrf_auto_fit(omega, data[:3]), 1)
        their_error = relative_error(auto_fitted, exact)
        print(f"| the same against scikit-rf's `auto_fit` (its structure chosen: {poles} poles) | 10000 | "
              f"{wall:.2f} wall | {auto_time:.3f} | {wall / auto_time:.2f} (wall) | {ours_error:.4f} | "
              f"{their_error:.4f} |")  # fmt: skip


if __name__ == "__main__":
    main()
