"""Harmonic data simulated from a known transfer function, for recovery tests and benchmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from ident.data.schema import COLUMNS
from ident.models.transfer_function import ParallelForm, TransferFunction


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


def gustavsen_ex2_model() -> TransferFunction:
    """:func:`gustavsen_ex2` as a model in parallel form (a section per real pole or pair).

    A pair is :math:`r/(s-p) + \\bar r/(s-\\bar p) = (2 r_r s - 2\\,\\mathrm{Re}(r\\bar p))/(s^2 - 2 p_r s + |p|^2)`
    (r_r, p_r: real parts).
    """
    sections = []
    for pole, residue in zip(EX2_POLES, EX2_RESIDUES, strict=True):
        if pole.imag:
            num = [2 * residue.real, -2 * (residue * np.conj(pole)).real]
            sections.append((num, [1.0, -2 * pole.real, abs(pole) ** 2]))
        else:
            sections.append(([residue.real], [1.0, -pole.real]))
    return TransferFunction.from_parallel(ParallelForm(sections, [2e-5, 0.2]))


def gustavsen_ex2_poles() -> np.ndarray:
    """All 18 poles of :func:`gustavsen_ex2`, conjugates included."""
    return np.concatenate([EX2_POLES, np.conj(EX2_POLES[EX2_POLES.imag != 0])])


def simulate_history(
    model: TransferFunction,
    amplitude_deg: float,
    omega: float,
    duration_s: float,
    *,
    time_origin_s: float = 0.0,
    transient_tau_s: float = 2.0,
    offset: float = 0.0,
    harmonics: tuple[float, float] = (0.03, 0.015),
    noise: float = 0.002,
    samples_per_period: float = 200.0,
    adaptive: bool = True,
    growth_tau_s: float | None = None,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A CFD-like history ``(t, θ_deg, F)`` for the motion θ = A sin ω(t − t0).

    F is the steady response of ``model`` (amplitude :math:`A|G|`, phase ∠G) plus: a start-up
    transient that decays as :math:`e^{-t/\\tau_t}` at a nearby frequency; weak 2nd and 3rd
    harmonics (fractions of the fundamental); a static offset (the stationary part); Gaussian
    noise (fraction of the amplitude). With ``adaptive`` the time step varies by ±40 % smoothly,
    as an adaptive CFD step does. ``growth_tau_s`` makes the amplitude still grow,
    :math:`1 - e^{-t/\\tau_g}`: a history that is not yet periodic.
    """
    rng = np.random.default_rng(seed)
    period = 2 * np.pi / omega
    base = period / samples_per_period
    steps = []
    total = 0.0
    while total < duration_s:
        factor = 1.0 + (0.4 * np.sin(2 * np.pi * total / (3.7 * period)) if adaptive else 0.0)
        steps.append(base * factor)
        total += steps[-1]
    t = np.concatenate([[0.0], np.cumsum(steps)])
    phase = omega * (t - time_origin_s)
    gain = model.freqresp([omega])[0]
    amplitude = np.deg2rad(amplitude_deg) * abs(gain)
    envelope = 1.0 if growth_tau_s is None else 1.0 - np.exp(-t / growth_tau_s)
    force = amplitude * envelope * np.sin(phase + np.angle(gain))
    force = force + amplitude * sum(h * np.sin((k + 2) * phase + 0.7 * k) for k, h in enumerate(harmonics))
    force = force + 0.5 * amplitude * np.exp(-t / transient_tau_s) * np.sin(1.3 * omega * t)
    force = force + offset + noise * amplitude * rng.standard_normal(t.size)
    return t, amplitude_deg * np.sin(phase), force


def write_starccm_csv(path: str, t: np.ndarray, signals: dict[str, np.ndarray]) -> None:
    """Write a STAR-CCM+-style monitor export: quoted ``"<monitor>: <quantity> (<unit>)"`` headers."""
    names = ['"Physical Time: Physical Time (s)"'] + [f'"{name}"' for name in signals]
    lines = [",".join(names)]
    for k in range(t.size):
        lines.append(",".join([f"{t[k]:.9E}"] + [f"{v[k]:.9E}" for v in signals.values()]))
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines) + "\n")


def write_openfoam_dat(path: str, t: np.ndarray, force_xyz: np.ndarray, kind: str = "Force") -> None:
    """Write a current OpenFOAM ``force.dat``/``moment.dat`` (total = pressure + viscous)."""
    pressure, viscous = 0.9 * force_xyz, 0.1 * force_xyz
    header = ["Time", "total_x", "total_y", "total_z", "pressure_x", "pressure_y", "pressure_z",
              "viscous_x", "viscous_y", "viscous_z"]  # fmt: skip
    lines = [f"# {kind}", "# CofR                : (0.000000e+00 0.000000e+00 0.000000e+00)", "#",
             "# " + "\t".join(header)]  # fmt: skip
    for k in range(t.size):
        row = np.concatenate([force_xyz[k], pressure[k], viscous[k]])
        lines.append(f"{t[k]:.8g}\t" + "\t".join(f"{v:.6e}" for v in row))
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines) + "\n")


def write_openfoam_forces_dat(path: str, t: np.ndarray, force_xyz: np.ndarray, moment_xyz: np.ndarray) -> None:
    """Write an old single ``forces.dat``: ``t ((p)(v)(o)) ((p)(v)(o))`` parenthesised vectors."""

    def triple(v: np.ndarray) -> str:
        return "(" + " ".join(f"{x:.6e}" for x in v) + ")"

    lines = ["# Forces", "# CofR : (0 0 0)", "# Time forces(pressure viscous porous) moment(pressure viscous porous)"]
    zero = np.zeros(3)
    for k in range(t.size):
        f, m = force_xyz[k], moment_xyz[k]
        forces = f"({triple(0.9 * f)} {triple(0.1 * f)} {triple(zero)})"
        moments = f"({triple(0.9 * m)} {triple(0.1 * m)} {triple(zero)})"
        lines.append(f"{t[k]:.8g}\t{forces} {moments}")
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines) + "\n")


def write_campaign(
    folder: str | Path,
    models: dict[str, TransferFunction],
    omegas: list[float],
    amplitudes_deg: list[float],
    tanks: dict[str, str],
    *,
    motion: str = "pitch",
    periods: float = 16.0,
    samples_per_period: float = 60.0,
    seed: int = 0,
) -> Path:
    """A CFD campaign of known systems: history files and the manifest that names them.

    One run per tank, ω and amplitude. ``tanks`` maps each tank to the format of its runs:
    ``openfoam`` runs are ``postProcessing/forces`` folders with a restart (the first segment's
    last periods spoiled, as a diverged run's are, and recomputed by the second), ``starccm``
    runs one monitor CSV. ``models`` maps channel names (``Fsx``, ``Msy``: kind from the first
    letter, axis from the last) to the system each run's channel follows. Returns the manifest.
    """
    folder = Path(folder)
    lines = ["run,format,tank,motion,amplitude_deg,omega_rad_s,force_unit,moment_unit," + ",".join(models)]
    number = 0
    for tank, file_format in tanks.items():
        for omega in omegas:
            for amplitude in amplitudes_deg:
                number += 1
                duration = periods * 2 * np.pi / omega
                signals = {}
                for k, (channel, model) in enumerate(models.items()):
                    t, _, signals[channel] = simulate_history(
                        model, amplitude, omega, duration, offset=10.0 * (k + 1), seed=seed + 7 * number + k,
                        samples_per_period=samples_per_period,
                    )  # fmt: skip
                name = f"{tank}_run{number:03d}"
                if file_format == "openfoam":
                    run = f"{name}/postProcessing/forces"
                    _write_restarted_openfoam(folder / run, t, signals)
                    columns = [f"{'force' if c[0] == 'F' else 'moment'}.total_{c[-1]}" for c in models]
                else:
                    run = f"{name}.csv"
                    headers = {c: f"{c[-1].upper()} {c} Monitor: {'Force (N)' if c[0] == 'F' else 'Moment (N-m)'}"
                               for c in models}  # fmt: skip
                    folder.mkdir(parents=True, exist_ok=True)
                    write_starccm_csv(str(folder / run), t, {headers[c]: signals[c] for c in models})
                    columns = [headers[c] for c in models]
                lines.append(f"{run},{file_format},{tank},{motion},{amplitude:g},{omega!r},N,N*m," + ",".join(columns))
    manifest = folder / "manifest.csv"
    manifest.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return manifest


def _write_restarted_openfoam(run: Path, t: np.ndarray, signals: dict[str, np.ndarray]) -> None:
    """``force.dat``/``moment.dat`` in two ``<startTime>`` folders, the restart at 60 % of the run."""
    restart = t[int(0.6 * t.size)]
    stop = t[int(0.7 * t.size)]
    for kind in ("force", "moment"):
        vectors = np.zeros((t.size, 3))
        for channel, value in signals.items():
            if (channel[0] == "F") == (kind == "force"):
                vectors[:, "xyz".index(channel[-1])] = value
        spoiled = vectors.copy()
        spoiled[t >= restart] *= 3.0  # diverged after the state the restart starts from
        for start, keep, data in (("0", t < stop, spoiled), (f"{restart:.6g}", t >= restart, vectors)):
            (run / start).mkdir(parents=True, exist_ok=True)
            write_openfoam_dat(str(run / start / f"{kind}.dat"), t[keep], data[keep], kind.capitalize())
