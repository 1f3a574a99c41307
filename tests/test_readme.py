"""The README runs as printed: its Python example, and its commands in order (in folders of
their own: they write files)."""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

from .conftest import ROOT, SHIPPED_DATA


def test_the_python_example_of_the_readme_runs(tmp_path: Path, monkeypatch) -> None:
    block = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.DOTALL)
    assert block, "the README has a Python example"
    (tmp_path / "cfd_data").mkdir()
    shutil.copy(SHIPPED_DATA, tmp_path / "cfd_data" / "appendix_b.csv")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block[1], "README.md", "exec"), namespace)
    assert (tmp_path / "lox_Msy.json").is_file() and len(namespace["models"]) == 12
    assert namespace["model"].kind == "shared" and namespace["alone"].kind == "independent"


#: README commands run elsewhere in the suite, and too slow to run again here.
RUN_ELSEWHERE = ("ident rebuild", "ident validate", "--num-order auto")


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text[text.index("## Commands") :]
    block = block[block.index("```\n") + 4 :]
    lines = block[: block.index("```")].replace("\\\n", "").splitlines()
    return [line.split("  #")[0].strip() for line in lines if line.startswith("ident ")]


def test_the_commands_of_the_readme_run_in_order_and_leave_the_shipped_models(tmp_path: Path) -> None:
    """Issue #23: run in the order printed, every command exits 0 (the ingest → campaign → fit
    chain included), and none after `ident fit --all` touches fitted_models/."""
    import subprocess
    import sys

    commands = _readme_commands()
    assert len(commands) >= 20 and commands[0] == "ident fit --all"
    shutil.copytree(ROOT / "cfd_data", tmp_path / "cfd_data")
    shutil.copytree(ROOT / "fitted_models", tmp_path / "fitted_models")
    shipped = None
    for command in commands:
        if any(skip in command for skip in RUN_ELSEWHERE):
            continue
        args = shlex.split(command)[1:]
        result = subprocess.run([sys.executable, "-m", "ident", *args], cwd=tmp_path, capture_output=True, text=True,
                                timeout=300)  # fmt: skip
        assert result.returncode == 0, (command, result.stderr[-2000:])
        snapshot = {p.relative_to(tmp_path): p.read_bytes() for p in (tmp_path / "fitted_models").rglob("*.json")}
        if shipped is None:
            shipped = snapshot
        assert snapshot == shipped, command
    too_few = subprocess.run([sys.executable, "-m", "ident", "fit", "--all", "--data", "my_runs.csv", "--out-dir",
                              "models/few"], cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert too_few.returncode != 0 and "pitch has 2 frequencies (1.57, 2.09 rad/s)" in too_few.stderr
