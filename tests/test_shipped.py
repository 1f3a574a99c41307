"""ident runs from any folder: the package carries its inputs, and an installed wheel does the job.

The repository's ``cfd_data/`` and the package's ``ident/cfd_data/`` must hold the same bytes; a
command with ``--data`` at its default reads the package's copy where the folder has none, and
records it under its repository path, so that the JSON is the checkout's.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.rebuild import stale_fields
from ident.shipped import NAMES, recorded_path, shipped_path
from ident.source import load_source

from .conftest import ROOT

runner = CliRunner()


@pytest.mark.parametrize("name", NAMES)
def test_the_package_carries_the_repositorys_inputs_byte_for_byte(name: str) -> None:
    assert shipped_path(name).read_bytes() == (ROOT / "cfd_data" / name).read_bytes(), (
        f"ident/cfd_data/{name} differs from cfd_data/{name}: copy the repository's file into the package"
    )


def test_the_packages_copy_is_recorded_under_its_repository_path(tmp_path: Path) -> None:
    assert load_source(shipped_path("appendix_b.csv")).path == "cfd_data/appendix_b.csv"
    twin = tmp_path / "appendix_b.csv"  # the same name and bytes elsewhere is another file
    twin.write_bytes(shipped_path("appendix_b.csv").read_bytes())
    assert recorded_path(twin) == twin.as_posix()


def test_a_folder_without_cfd_data_reads_the_shipped_copy_and_says_so(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["fit", "--tank", "lox", "--channel", "Fsz"])
    assert result.exit_code == 0, result.output
    assert "note: no cfd_data/appendix_b.csv in this folder: reading the copy shipped with ident" in result.output
    fresh = json.loads((tmp_path / "fitted_models" / "lox_Fsz.json").read_text())
    assert fresh["provenance"]["data_file"] == "cfd_data/appendix_b.csv"


def test_a_missing_file_that_is_not_a_shipped_input_is_still_an_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["fit", "--all", "--data", "cfd_data/appendix_c.csv"])
    assert result.exit_code == 1
    assert "cfd_data/appendix_c.csv" in result.output and "shipped" not in result.output


def _venv_with_wheel(tmp_path: Path) -> Path:
    """A fresh venv holding only the wheel built from a copy of the sources; its dependencies
    come from this interpreter's site-packages, added after its own (no download)."""
    source = tmp_path / "source"
    shutil.copytree(ROOT / "ident", source / "ident", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(tmp_path / "dist"),
                    str(source)], check=True, capture_output=True)  # fmt: skip
    (wheel,) = (tmp_path / "dist").glob("ident-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    own = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                         check=True, capture_output=True, text=True).stdout.strip()  # fmt: skip
    # the wheel first, into the bare venv: with the dependencies' path already added, pip would
    # see this interpreter's own ident (installed by `pip install '.[test]'`) and skip the wheel
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index",
                    "--ignore-installed", "--quiet", str(wheel)], check=True, capture_output=True)  # fmt: skip
    outer = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    Path(own, "outer_dependencies.pth").write_text("".join(f"{p}\n" for p in outer))
    return env_dir / "bin"


def test_a_wheel_in_a_fresh_venv_fits_reports_and_validates_from_an_empty_folder(tmp_path: Path) -> None:
    bin_dir = _venv_with_wheel(tmp_path)
    work = tmp_path / "anywhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")} | {"IDENT_CACHE_DIR": "off"}

    def ident(*arguments: str) -> subprocess.CompletedProcess[str]:
        done = subprocess.run([bin_dir / "ident", *arguments], cwd=work, env=env, capture_output=True, text=True)
        assert done.returncode == 0, f"ident {' '.join(arguments)}: {done.stderr[-2000:]}"
        return done

    where = subprocess.run([bin_dir / "python", "-c", "import ident; print(ident.__file__)"], cwd=work, env=env,
                           check=True, capture_output=True, text=True).stdout.strip()  # fmt: skip
    assert Path(where).is_relative_to(tmp_path / "venv"), where  # the wheel, not the checkout
    ident("fit", "--all")
    ident("report")
    validated = json.loads(ident("validate", "--schemes", "edges", "--json").stdout)
    assert set(validated["shared"]["edges"]) >= {"lox/Fsz", "kerosene/Msz"}
    assert (work / "reports" / "index.html").stat().st_size > 100_000
    # the same models as the checkout's, but for the held-out errors that ident rebuild adds
    for committed_path in sorted((ROOT / "fitted_models").glob("*.json")):
        committed = json.loads(committed_path.read_text())
        committed["metrics"]["held_out"] = None
        fresh = json.loads((work / "fitted_models" / committed_path.name).read_text())
        assert not stale_fields(fresh, committed), committed_path.name
