"""Start-up stays short: importing ident, or asking the command for help, loads no heavy library."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from .conftest import ROOT

HEAVY = ("lmfit", "matplotlib", "pandas", "scipy.stats")
PROBE = "import sys; {code}\nprint('loaded:' + ','.join(m for m in {heavy!r} if m in sys.modules))"


def _loaded(code: str, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    script = PROBE.format(code=code, heavy=heavy)
    result = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True)
    line = next(line for line in result.stdout.splitlines() if line.startswith("loaded:"))
    return [m for m in line.removeprefix("loaded:").split(",") if m]


@pytest.mark.parametrize(
    "code",
    [
        "import ident",
        "import ident.cli.main",
        "from ident.cli.main import app; sys.argv = ['ident', '--help']\ntry:\n    app()\nexcept SystemExit:\n    pass",
    ],
    ids=["import ident", "import the CLI", "ident --help"],
)
def test_start_up_loads_no_heavy_library(code: str) -> None:
    assert _loaded(code) == []


def test_the_public_names_load_when_used() -> None:
    assert _loaded("import ident; ident.TransferFunction") == []
    assert "lmfit" in _loaded("import ident; ident.fit_rational([1.0, 2.0], [1.0, 2.0], ident.Structure(0, 0))")


def test_python_dash_m_ident_is_the_command() -> None:
    result = subprocess.run([sys.executable, "-m", "ident", "--version"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.startswith("ident "), result.stderr


def test_the_report_process_loads_no_fitter() -> None:
    # the report's parent process reads models and hands figures to workers: the fitters
    # (scipy.optimize 0.3 s, lmfit 0.4 s) load only where a fit runs, in a worker, and only
    # when the models folder does not ship the independent fits or a vehicle section is asked for
    fitters = ("lmfit", "scipy.optimize", "scipy.stats", "ident.fit.engine", "ident.fit.channel.optimize")
    assert _loaded("import ident.report.html, ident.comparison, ident.analysis.resultant", fitters) == []
    render = "from ident.report.html import render_report; from ident.source import load_source\n" \
             "from ident.models.tanks import load_tanks\n" \
             "render_report(load_source('cfd_data/appendix_b.csv'), 'fitted_models', " \
             "tanks=load_tanks('cfd_data/tanks.yaml'))"  # fmt: skip
    assert _loaded(render, fitters) == []  # the shipped models: figures in workers, fits read
    assert _loaded("from ident.fit.channel.structure import Structure, table2_preset", fitters) == []
    assert "ident.fit.channel.optimize" in _loaded("from ident.fit import fit_rational", fitters)


BLAS_THREADS = (
    "import json, os, numpy, scipy.linalg, threadpoolctl\n"
    "print(json.dumps({'env': os.environ.get('OPENBLAS_NUM_THREADS'), "
    "'threads': [i['num_threads'] for i in threadpoolctl.threadpool_info() if i['user_api'] == 'blas']}))"
)


def _blas_threads(first: str, **env: str) -> dict:
    """The BLAS threads of a fresh interpreter that runs ``first``, then loads numpy and scipy."""
    environment = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")} | env
    script = f"{first}\n{BLAS_THREADS}"
    result = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True, env=environment
    )
    return json.loads(result.stdout.splitlines()[-1])


def test_the_command_runs_blas_on_one_thread_and_keeps_a_users_choice() -> None:
    """The command's process starts OpenBLAS on one thread (``ident/cli/__init__.py``), before
    numpy loads it; ``import ident`` alone, a library use, changes nothing; a user's own
    setting is kept."""
    command = _blas_threads("import ident.cli.main")
    assert command["env"] == "1" and command["threads"] and set(command["threads"]) == {1}
    library = _blas_threads("import ident")
    assert library["env"] is None
    if (os.cpu_count() or 1) > 1:  # OpenBLAS's own default (a thread a core, at most), which the command's changes
        assert max(library["threads"]) > 1
        assert set(_blas_threads("import ident.cli.main", OPENBLAS_NUM_THREADS="2")["threads"]) == {2}
