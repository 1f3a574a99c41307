"""Shared fixtures: paths into the repository and the shipped data."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ident.models.rounding import SIGNIFICANT_DIGITS
from ident.source import DataSource, load_source

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_DATA = ROOT / "cfd_data" / "appendix_b.csv"
TEST_DATA = Path(__file__).resolve().parent / "data"
#: Relative tolerance of a number as a model document writes it: one unit in its last digit.
WRITTEN = 10.0 ** (1 - SIGNIFICANT_DIGITS)

# Printed in Tables A6/A7 of the paper: (tank, channel) -> (R %, r̄σ %). Typed in from the paper.
PRINTED_R_AND_R_SIGMA = {
    ("lox", "Fsx"): (86.6, 1.16),
    ("lox", "Fsz"): (94.1, 0.89),
    ("lox", "Msy"): (78.9, 1.81),
    ("lox", "Fsy"): (93.8, 2.37),
    ("lox", "Msx"): (93.7, 0.54),
    ("lox", "Msz"): (96.1, 1.83),
    ("kerosene", "Fsx"): (88.1, 1.55),
    ("kerosene", "Fsz"): (88.1, 2.28),
    ("kerosene", "Msy"): (75.4, 3.58),
    ("kerosene", "Fsy"): (94.9, 1.61),
    ("kerosene", "Msx"): (97.7, 0.50),
    ("kerosene", "Msz"): (91.9, 1.57),
}
PAPER_CHANNELS = list(PRINTED_R_AND_R_SIGMA)


@pytest.fixture(scope="session")
def shipped_source() -> DataSource:
    return load_source(SHIPPED_DATA, name="cfd_data/appendix_b.csv")


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tests' own figure and fit cache (see ident._cache), not the user's; subprocesses inherit it."""
    folder = tmp_path_factory.mktemp("ident-cache")
    os.environ["IDENT_CACHE_DIR"] = str(folder)
    return folder


@pytest.fixture(scope="session")
def rebuilt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every shipped output rebuilt into a temporary project root (``ident.rebuild``, one process)."""
    from ident.rebuild import rebuild

    root = tmp_path_factory.mktemp("rebuilt")
    rebuild(root, inputs=ROOT)
    return root


@pytest.fixture(scope="session")
def cli_fits(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The models folders that ``ident fit --all`` writes from the command line, on two workers:
    ``shared`` (the default) and ``independent`` (``--poles independent``)."""
    from typer.testing import CliRunner

    from ident.cli.main import app

    folders, here = {}, os.getcwd()
    os.chdir(ROOT)  # the README's command, run where it says: the default data, named as shipped
    try:
        for poles in ("shared", "independent"):
            out = tmp_path_factory.mktemp(f"fit-all-{poles}")
            result = CliRunner().invoke(app, ["fit", "--all", "--poles", poles, "--jobs", "2", "--out-dir", str(out)])
            assert result.exit_code == 0, result.output
            folders[poles] = out
    finally:
        os.chdir(here)
    return folders
