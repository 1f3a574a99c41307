"""Regenerate every output that ships with the project, from the paper's text alone.

``ident rebuild`` writes, below the project root:

* ``cfd_data/appendix_b.csv`` — Tables A2–A5 parsed from the extracted text;
* ``fitted_models/paper/<tank>_<channel>.json`` — the paper's 12 models, signs restored;
* ``fitted_models/<tank>_<channel>.json`` — our fits of the 12 channels (``ident fit --all``), with
  their honest held-out errors by scheme (``ident validate --write fitted_models``; so too the
  mechanical models);
* ``fitted_models/independent/<tank>_<channel>.json`` — the paper's structures fitted channel by
  channel at their optimum (``ident fit --all --poles independent``), which ``ident table`` and
  the report compare with (not the default models);
* ``fitted_models/emm/<tank>_<channel>.json`` — the equivalent mechanical model of each tank
  under each motion, checked against the tank file (``ident fit --all --model emm --tanks
  cfd_data/tanks.yaml``), which ``ident table`` and the report show beside the rational models;
* ``reports/index.html`` — the fit report (``ident report --vehicle cfd_data/example_vehicle.yaml
  --tanks cfd_data/tanks.yaml``);
* ``reports/lox_Msy_bode.svg`` — the README's figure (``ident plot --tank lox --channel Msy``).

The test suite rebuilds into a temporary folder and fails when the committed copies are stale
(:func:`stale_fields`): another structure, another data hash, or a number more than one unit of
its last written digit away. A single digit's flip at a rounding boundary, the one trace another
CPU's arithmetic can leave (:mod:`ident.models.rounding`), is not staleness.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from ident._files import write_text_atomic
from ident._parallel import available_cores, local_executor
from ident.comparison import EMM_SUBDIR, INDEPENDENT_SUBDIR, emm_fits, independent_fits
from ident.documents import model_filename
from ident.fit import fit_all
from ident.holdout import SCHEMES, validate, with_held_out
from ident.models.document import ModelDocument
from ident.models.rounding import SIGNIFICANT_DIGITS
from ident.models.tanks import TankFile, load_tanks
from ident.paper.appendix_b import appendix_b_csv_text
from ident.paper.documents import paper_documents
from ident.report.html import render_report
from ident.report.plots import save_bode
from ident.source import DataSource, load_source

SHIPPED_DATA = Path("cfd_data") / "appendix_b.csv"
MODELS_DIR = Path("fitted_models")
PAPER_MODELS_DIR = MODELS_DIR / "paper"
INDEPENDENT_MODELS_DIR = MODELS_DIR / INDEPENDENT_SUBDIR
EMM_MODELS_DIR = MODELS_DIR / EMM_SUBDIR
REPORT = Path("reports") / "index.html"
#: The README's figure: a channel with a mode, a delay and a paper model that predicts it poorly.
FIGURE = Path("reports") / "lox_Msy_bode.svg"
EXAMPLE_VEHICLE = Path("cfd_data") / "example_vehicle.yaml"
TANKS = Path("cfd_data") / "tanks.yaml"
#: The kinds whose honest held-out errors (ident validate, every scheme) the shipped models carry.
SHIPPED_KINDS = ("shared", "emm")


def model_outputs(source: DataSource, tanks: TankFile | None = None) -> dict[Path, ModelDocument]:
    """The paper's models, ours, our independent fits and the mechanical models (checked against
    ``tanks``) of every channel of ``source``, by relative output path."""
    outputs: dict[Path, ModelDocument] = {}
    for document in paper_documents(source):
        outputs[PAPER_MODELS_DIR / model_filename(document.tank, document.channel)] = document
    validation = validate(source, SHIPPED_KINDS, SCHEMES, local_executor(available_cores()))
    for document in with_held_out(fit_all(source), validation, "shared"):
        outputs[MODELS_DIR / model_filename(document.tank, document.channel)] = document
    for document in independent_fits(source).values():
        outputs[INDEPENDENT_MODELS_DIR / model_filename(document.tank, document.channel)] = document
    for document in with_held_out(list(emm_fits(source, tanks=tanks).values()), validation, "emm"):
        outputs[EMM_MODELS_DIR / model_filename(document.tank, document.channel)] = document
    return outputs


def rebuild(root: str | os.PathLike[str] = ".", inputs: str | os.PathLike[str] | None = None) -> list[Path]:
    """Write every shipped output below ``root``; returns the paths written.

    ``inputs`` is the project root holding the input files that are not generated (the example
    vehicle); by default ``root`` itself. Each file is written atomically; the models are all
    computed before the first is written.
    """
    root = Path(root)
    vehicle = Path(inputs or root) / EXAMPLE_VEHICLE
    tanks = load_tanks(Path(inputs or root) / TANKS)
    data_path = write_text_atomic(root / SHIPPED_DATA, appendix_b_csv_text())
    source = load_source(data_path, name=SHIPPED_DATA.as_posix())
    outputs = model_outputs(source, tanks)
    written = [data_path]
    for relative, document in outputs.items():
        written.append(write_text_atomic(root / relative, document.dumps()))
    page = render_report(source, root / MODELS_DIR, vehicle, vehicle_label=EXAMPLE_VEHICLE.as_posix(), tanks=tanks)
    written.append(write_text_atomic(root / REPORT, page))
    written.append(save_bode(source, root / MODELS_DIR, "lox", "Msy", root / FIGURE))
    return written


def stale_fields(fresh: Any, committed: Any, where: str = "") -> list[str]:
    """Where two decoded JSON documents differ beyond noise, as ``"field: fresh ≠ committed"``.

    Keys, list lengths, strings, integers and booleans must be equal; floats may differ by one
    unit in their last written digit, :math:`10^{\\lfloor\\log_{10}m\\rfloor - (d-1)}` with m the
    larger magnitude and d = :data:`~ident.models.rounding.SIGNIFICANT_DIGITS`.

    Examples
    --------
    >>> stale_fields({"num": [1183.05, -722.3]}, {"num": [1183.06, -722.3]})
    []
    >>> stale_fields({"num": [1183.05], "n": 18}, {"num": [1183.07], "n": 17})
    ['num[0]: 1183.05 ≠ 1183.07', 'n: 18 ≠ 17']
    """
    if isinstance(fresh, dict) and isinstance(committed, dict):
        if list(fresh) != list(committed):
            return [f"{where or '(document)'}: keys {list(fresh)} ≠ {list(committed)}"]
        return [line for key in fresh for line in stale_fields(fresh[key], committed[key], _join(where, key))]
    if isinstance(fresh, list) and isinstance(committed, list):
        if len(fresh) != len(committed):
            return [f"{where}: {len(fresh)} entries ≠ {len(committed)}"]
        return [
            line
            for k, (a, b) in enumerate(zip(fresh, committed, strict=True))
            for line in stale_fields(a, b, f"{where}[{k}]")
        ]
    floats = isinstance(fresh, float) or isinstance(committed, float)
    if floats and _is_number(fresh) and _is_number(committed) and _within_last_digit(fresh, committed):
        return []
    if not floats and type(fresh) is type(committed) and fresh == committed:
        return []
    return [f"{where}: {fresh!r} ≠ {committed!r}"]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _within_last_digit(a: float, b: float) -> bool:
    largest = max(abs(a), abs(b))
    if a == b or largest == 0.0:
        return a == b
    unit = 10.0 ** (math.floor(math.log10(largest)) - (SIGNIFICANT_DIGITS - 1))
    return abs(a - b) <= unit * (1 + 1e-9)
