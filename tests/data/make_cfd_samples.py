"""Write the small CFD sample files in tests/data (run from the repository root to regenerate).

Each is a history of a known transfer function at a known motion, written the way the program
writes it, with a start-up transient, weak 2nd/3rd harmonics, noise, a static offset and an
adaptive time step (:func:`ident.data.synthetic.simulate_history`). ``SAMPLES`` lists what each
file holds, and the tests read it from here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ident.data.synthetic import (
    simulate_history,
    write_openfoam_dat,
    write_openfoam_forces_dat,
    write_starccm_csv,
)
from ident.models.transfer_function import TransferFunction

HERE = Path(__file__).resolve().parent
FSZ = TransferFunction([1183.0, 0.0, -722.3])  # the paper's LOX Fsz
MSY = TransferFunction([7571.0, 1664.0, 5.256e4], [1.0, 3.062, 10.79, 13.71])  # the paper's kerosene Msy
OMEGA, AMPLITUDE, DURATION, RESTART = 2.09, 10.0, 40.0, 12.5
SAMPLES = {"omega": OMEGA, "amplitude_deg": AMPLITUDE, "force": FSZ, "moment": MSY}


def _histories(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t, theta, force = simulate_history(FSZ, AMPLITUDE, OMEGA, DURATION, offset=55.0, seed=seed, samples_per_period=60)
    _, _, moment = simulate_history(
        MSY, AMPLITUDE, OMEGA, DURATION, offset=-400.0, seed=seed + 1, samples_per_period=60
    )
    return t, theta, force, moment


def main() -> None:
    t, theta, force, moment = _histories(1)
    write_starccm_csv(
        str(HERE / "starccm_monitors.csv"),
        t,
        {"Fz Monitor: Force (N)": force, "My Monitor: Moment (N-m)": moment, "Pitch Angle: Angle (deg)": theta},
    )
    with open(HERE / "generic.csv", "w", encoding="utf-8") as handle:
        handle.write("time,Fz,theta_deg\n")
        handle.writelines(f"{a:.9g},{b:.9g},{c:.9g}\n" for a, b, c in zip(t, force, theta, strict=True))
    vectors = {"force": np.column_stack([0.1 * force, 0.0 * force, force]),
               "moment": np.column_stack([0.0 * moment, moment, 0.05 * moment])}  # fmt: skip
    # a run stopped at 14 s whose last 1.5 s went bad, restarted from the 12.5 s state
    first = t < 14.0
    spoiled = {k: v.copy() for k, v in vectors.items()}
    for value in spoiled.values():
        value[first & (t >= RESTART)] *= 3.0
    for start, keep, data in (("0", first, spoiled), ("12.5", t >= RESTART, vectors)):
        folder = HERE / "openfoam" / "postProcessing" / "forces" / start
        folder.mkdir(parents=True, exist_ok=True)
        write_openfoam_dat(str(folder / "force.dat"), t[keep], data["force"][keep], "Force")
        write_openfoam_dat(str(folder / "moment.dat"), t[keep], data["moment"][keep], "Moment")
    write_openfoam_forces_dat(str(HERE / "openfoam_forces.dat"), t, vectors["force"], vectors["moment"])


if __name__ == "__main__":
    main()
