"""Regenerate every output that ships with the project, from the paper's text alone.

``ident rebuild`` writes, below the project root:

* ``cfd_data/appendix_b.csv`` — Tables A2–A5 parsed from the extracted text;
* ``fitted_models/paper/<tank>_<channel>.json`` — the paper's 12 models, signs restored;
* ``fitted_models/<tank>_<channel>.json`` — our fits of the 12 channels (``ident fit --all``);
* ``fitted_models/independent/<tank>_<channel>.json`` — the paper's structures fitted channel by
  channel at their optimum (``ident fit --all --poles independent``), which ``ident table`` and
  the report compare with (not the default models);
* ``reports/index.html`` — the fit report (``ident report --vehicle cfd_data/example_vehicle.yaml``).

The test suite rebuilds into a temporary folder and fails when the committed copies differ.
"""

from __future__ import annotations

import os
from pathlib import Path

from ident._files import write_text_atomic
from ident.comparison import INDEPENDENT_SUBDIR, independent_fits
from ident.data.harmonic import harmonic_csv_text
from ident.models.document import ModelDocument
from ident.paper.appendix_b import parse_appendix_b
from ident.pipeline import DataSource, fit_all, load_source, model_filename, paper_documents
from ident.report.html import render_report

SHIPPED_DATA = Path("cfd_data") / "appendix_b.csv"
MODELS_DIR = Path("fitted_models")
PAPER_MODELS_DIR = MODELS_DIR / "paper"
INDEPENDENT_MODELS_DIR = MODELS_DIR / INDEPENDENT_SUBDIR
REPORT = Path("reports") / "index.html"
EXAMPLE_VEHICLE = Path("cfd_data") / "example_vehicle.yaml"


def appendix_b_csv_text() -> str:
    """Tables A2–A5 as CSV text, numbers as the paper prints them (2.09, 230, −56.25)."""
    return harmonic_csv_text(parse_appendix_b())


def model_outputs(source: DataSource) -> dict[Path, ModelDocument]:
    """The paper's models, ours and our independent fits of every channel of ``source``, by
    relative output path."""
    outputs: dict[Path, ModelDocument] = {}
    for document in paper_documents(source):
        outputs[PAPER_MODELS_DIR / model_filename(document.tank, document.channel)] = document
    for document in fit_all(source):
        outputs[MODELS_DIR / model_filename(document.tank, document.channel)] = document
    for document in independent_fits(source).values():
        outputs[INDEPENDENT_MODELS_DIR / model_filename(document.tank, document.channel)] = document
    return outputs


def rebuild(root: str | os.PathLike[str] = ".", inputs: str | os.PathLike[str] | None = None) -> list[Path]:
    """Write every shipped output below ``root``; returns the paths written.

    ``inputs`` is the project root holding the input files that are not generated (the example
    vehicle); by default ``root`` itself. Each file is written atomically; the models are all
    computed before the first is written.
    """
    root = Path(root)
    vehicle = Path(inputs or root) / EXAMPLE_VEHICLE
    data_path = write_text_atomic(root / SHIPPED_DATA, appendix_b_csv_text())
    source = load_source(data_path, name=SHIPPED_DATA.as_posix())
    outputs = model_outputs(source)
    written = [data_path]
    for relative, document in outputs.items():
        written.append(write_text_atomic(root / relative, document.dumps()))
    page = render_report(source, root / MODELS_DIR, vehicle, vehicle_label=EXAMPLE_VEHICLE.as_posix())
    written.append(write_text_atomic(root / REPORT, page))
    return written
