"""The README's Python example runs as printed (in a folder of its own: it writes a file)."""

from __future__ import annotations

import re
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
