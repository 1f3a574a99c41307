"""The README and the quick start run as printed: their Python examples, and their commands in
order (in folders of their own: they write files). The other pages' examples: tests/test_docs.py."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from .conftest import ROOT

QUICKSTART = ROOT / "docs" / "quickstart.md"


def test_the_readme_fits_on_about_one_screen() -> None:
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 120


def test_the_python_example_of_the_readme_runs_outside_the_repository(tmp_path: Path, monkeypatch) -> None:
    """Its `cfd_data/appendix_b.csv` is the package's copy in a folder that has none."""
    block = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.DOTALL)
    assert block, "the README has a Python example"
    assert len(block[1].strip().splitlines()) <= 6
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block[1], "README.md", "exec"), namespace)
    assert (tmp_path / "lox_Msy.json").is_file() and namespace["model"].kind == "shared"
    assert namespace["system"].ninputs == 1


#: Commands run elsewhere in the suite, and too slow to run again here.
RUN_ELSEWHERE = ("ident rebuild", "ident validate", "--num-order auto")


def _readme_commands() -> list[str]:
    """The first cell of each row of the README's command table."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"^\| `(ident [^`]*)` \|", text[text.index("## Commands") :], re.MULTILINE)


def _quickstart_commands() -> list[str]:
    text = QUICKSTART.read_text(encoding="utf-8")
    block = text[text.index("## Commands") :]
    block = block[block.index("```\n") + 4 :]
    lines = block[: block.index("```")].replace("\\\n", "").splitlines()
    return [line.split("  #")[0].strip() for line in lines if line.startswith("ident ")]


def _run_in_order(commands: list[str], folder: Path) -> None:
    """Each command exits 0, and none after the first `ident fit --all` touches fitted_models/."""
    shutil.copytree(ROOT / "cfd_data", folder / "cfd_data")
    shutil.copytree(ROOT / "fitted_models", folder / "fitted_models")
    shipped = None
    for command in commands:
        if any(skip in command for skip in RUN_ELSEWHERE):
            continue
        args = shlex.split(command)[1:]
        result = subprocess.run([sys.executable, "-m", "ident", *args], cwd=folder, capture_output=True, text=True,
                                timeout=300)  # fmt: skip
        assert result.returncode == 0, (command, result.stderr[-2000:])
        snapshot = {p.relative_to(folder): p.read_bytes() for p in (folder / "fitted_models").rglob("*.json")}
        if shipped is None:
            shipped = snapshot
        assert snapshot == shipped, command


def test_the_commands_of_the_readme_run_in_order_and_leave_the_shipped_models(tmp_path: Path) -> None:
    commands = _readme_commands()
    assert len(commands) >= 8 and commands[0] == "ident fit --all"
    _run_in_order(commands, tmp_path)


def test_the_commands_of_the_quick_start_run_in_order_and_leave_the_shipped_models(tmp_path: Path) -> None:
    """Issue #23: run in the order printed, every command exits 0 (the ingest → campaign → fit
    chain included), and none after `ident fit --all` touches fitted_models/."""
    commands = _quickstart_commands()
    assert len(commands) >= 20 and commands[0] == "ident fit --all"
    _run_in_order(commands, tmp_path)
    too_few = subprocess.run([sys.executable, "-m", "ident", "fit", "--all", "--data", "my_runs.csv", "--out-dir",
                              "models/few"], cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert too_few.returncode != 0 and "pitch has 2 frequencies (1.57, 2.09 rad/s)" in too_few.stderr
