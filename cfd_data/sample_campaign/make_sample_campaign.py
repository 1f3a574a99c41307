"""Write the sample campaign in this folder (run from the repository root to regenerate).

Four runs of known systems, small enough to ship: two OpenFOAM ``postProcessing/forces``
folders with a restart (LOX) and two STAR-CCM+ monitor CSVs (kerosene), each with Fsx, Fsz and
Msy at ω = 1.57 and 2.09 rad/s, A = 10°. ``SYSTEMS`` is what each channel follows, and a test
checks that ``ident campaign`` gets it back.
"""

from __future__ import annotations

from pathlib import Path

from ident.data.synthetic import write_campaign
from ident.models.transfer_function import TransferFunction

HERE = Path(__file__).resolve().parent
SYSTEMS = {
    "Fsx": TransferFunction([50.0, 300.0], [1.0, 0.8, 4.0]),
    "Fsz": TransferFunction([1183.0, 0.0, -722.3]),  # the paper's LOX Fsz
    "Msy": TransferFunction([7571.0, 1664.0, 5.256e4], [1.0, 3.062, 10.79, 13.71], 0.2),  # its kerosene Msy
}


def main(folder: Path = HERE) -> Path:
    return write_campaign(
        folder, SYSTEMS, [1.57, 2.09], [10.0], {"lox": "openfoam", "kerosene": "starccm"}, samples_per_period=40
    )


if __name__ == "__main__":
    main()
