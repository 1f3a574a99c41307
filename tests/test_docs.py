"""The documentation site builds with warnings as errors, and every Python example in it runs."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import ROOT

PAGES = sorted((ROOT / "docs").glob("*.md"))
EXAMPLES = [p for p in PAGES if "```python" in p.read_text(encoding="utf-8")]


def test_the_site_builds_with_warnings_as_errors(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    cli = (tmp_path / "site" / "cli" / "index.html").read_text(encoding="utf-8")
    assert cli.count("Options:") >= 13 and "--search-effort" in cli  # generated from typer, not typed in
    api = (tmp_path / "site" / "api" / "index.html").read_text(encoding="utf-8")
    assert "fit_all" in api and "load_source" in api and "Raises" in api  # from the docstrings


def test_every_page_is_in_the_navigation() -> None:
    navigation = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert [p.name for p in PAGES if f" {p.name}" not in navigation] == []


@pytest.mark.parametrize("page", EXAMPLES, ids=lambda p: p.name)
def test_the_python_examples_of_a_page_run_in_order(page: Path, tmp_path: Path, monkeypatch) -> None:
    """A page's blocks share one namespace, as a reader runs them; in an empty folder, with the
    repository's cfd_data/ beside them."""
    shutil.copytree(ROOT / "cfd_data", tmp_path / "cfd_data")
    shutil.copytree(ROOT / "fitted_models", tmp_path / "fitted_models")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), re.DOTALL):
        exec(compile(block, page.name, "exec"), namespace)
