"""scikit-rf's job as a user runs it, for ``bench_group_engine.py``: a fresh interpreter reads a
harmonic CSV of :func:`bench_group_engine.write_group_csv`, fits the given structure (two
complex poles and a constant, common poles) to its Fsx, Fsz and Msy as a symmetric 2-port, and
writes the model (poles, residues, constant) as JSON.

    python benchmarks/_skrf_job.py DATA.csv MODEL.json

The timed job is the like of ``ident fit --all --data DATA.csv``'s: start, imports, reading the
file, the fit and writing it, so that the two are compared as a user meets them.
"""

from __future__ import annotations

import json
import sys
import warnings

import numpy as np
import pandas as pd
import skrf
from skrf.vectorFitting import VectorFitting

#: The CSV's channels, in the 2-port's order s11, s12 = s21, s22.
CHANNELS = ("Fsx", "Fsz", "Msy")


def main(data_csv: str, model_json: str) -> None:
    frame = pd.read_csv(data_csv)
    responses, omega = [], None
    for name in CHANNELS:
        rows = frame[frame["channel"] == name].sort_values("omega_rad_s")
        phase = np.radians(rows["output_phase_deg"].to_numpy())
        responses.append(rows["output_amplitude"].to_numpy() * np.exp(1j * phase))
        omega = rows["omega_rad_s"].to_numpy()
    s = np.array([responses[0], responses[1], responses[1], responses[2]]).reshape(2, 2, -1)
    frequency = skrf.Frequency.from_f(omega / (2 * np.pi), unit="hz")
    fitter = VectorFitting(skrf.Network(frequency=frequency, s=np.moveaxis(s, 2, 0)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitter.vector_fit(n_poles_real=0, n_poles_cmplx=2, init_pole_spacing="log", fit_constant=True,
                          fit_proportional=False)  # fmt: skip
    model = {
        "poles_rad_s": [[p.real, p.imag] for p in fitter.poles],
        "residues": [[[r.real, r.imag] for r in row] for row in fitter.residues],
        "constant": fitter.constant_coeff.tolist(),
    }
    with open(model_json, "w", encoding="utf-8") as file:
        json.dump(model, file, indent=2)


if __name__ == "__main__":
    main(*sys.argv[1:3])
