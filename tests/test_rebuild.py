"""The shipped outputs are up to date, and fitting is reproducible to the byte."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.rebuild import rebuild

from .conftest import ROOT

runner = CliRunner()


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("rebuilt")
    rebuild(root, inputs=ROOT)
    return root


def _shipped(root: Path) -> list[Path]:
    files = [root / "cfd_data" / "appendix_b.csv"]
    files += sorted((root / "fitted_models" / "paper").glob("*.json"))
    files += sorted((root / "fitted_models" / "independent").glob("*.json"))
    files += sorted((root / "fitted_models").glob("*.json"))
    files += sorted((root / "reports").glob("*.html"))
    return [f.relative_to(root) for f in files]


def _without_figures(html: str) -> str:
    """The page with each inline SVG reduced to a marker: figures' path data may differ in the
    last digits between matplotlib builds; every table, number and formula must not."""
    return re.sub(r"<svg.*?</svg>", "<svg/>", html, flags=re.DOTALL)


def _assert_same_document(fresh: object, committed: object, where: str) -> None:
    """Equal, with floats compared to 1e-9 relative to the largest number of their list or value.

    Bit-level noise from another BLAS build must not fail the check; a stale model must.
    """
    if isinstance(fresh, dict):
        assert isinstance(committed, dict) and list(fresh) == list(committed), where
        for key in fresh:
            _assert_same_document(fresh[key], committed[key], f"{where}.{key}")
    elif isinstance(fresh, list) and fresh and all(isinstance(v, float) for v in fresh):
        assert isinstance(committed, list) and len(fresh) == len(committed), where
        scale = max(abs(v) for v in fresh) or 1.0
        np.testing.assert_allclose(fresh, committed, rtol=0, atol=1e-9 * scale, err_msg=where)
    elif isinstance(fresh, list):
        assert isinstance(committed, list) and len(fresh) == len(committed), where
        for k, (a, b) in enumerate(zip(fresh, committed, strict=True)):
            _assert_same_document(a, b, f"{where}[{k}]")
    elif isinstance(fresh, float) and not isinstance(committed, bool):
        assert committed == pytest.approx(fresh, rel=1e-9, abs=1e-12), where
    elif where.endswith(".nfev") or where.endswith(".message"):
        pass  # optimiser bookkeeping, not a number of the model
    else:
        assert fresh == committed, where


def test_the_same_files_are_shipped(rebuilt: Path) -> None:
    assert _shipped(rebuilt) == _shipped(ROOT)
    assert len(_shipped(ROOT)) == 1 + 12 + 12 + 12 + 1


def test_shipped_data_and_paper_models_are_current(rebuilt: Path) -> None:
    for relative in _shipped(rebuilt):
        if relative.parts[1:2] != ("paper",) and relative.suffix in (".json", ".html"):
            continue
        assert (rebuilt / relative).read_text() == (ROOT / relative).read_text(), (
            f"{relative} is stale: run `ident rebuild`"
        )


def test_shipped_fitted_models_are_current(rebuilt: Path) -> None:
    for relative in _shipped(rebuilt):
        if relative.suffix == ".json" and "paper" not in relative.parts:
            fresh = json.loads((rebuilt / relative).read_text())
            committed = json.loads((ROOT / relative).read_text())
            _assert_same_document(fresh, committed, str(relative))


def test_shipped_report_is_current(rebuilt: Path) -> None:
    fresh = (rebuilt / "reports" / "index.html").read_text()
    committed = (ROOT / "reports" / "index.html").read_text()
    assert fresh.count("<svg") == committed.count("<svg") == 25
    assert _without_figures(fresh) == _without_figures(committed), "reports/index.html is stale: run `ident rebuild`"


def test_fit_all_twice_gives_byte_identical_files(rebuilt: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(rebuilt)
    for run in ("first", "second"):
        result = runner.invoke(app, ["fit", "--all", "--out-dir", str(tmp_path / run)], catch_exceptions=False)
        assert result.exit_code == 0, result.output
    first = sorted((tmp_path / "first").iterdir())
    assert len(first) == 12
    for path in first:
        assert path.read_bytes() == (tmp_path / "second" / path.name).read_bytes(), path.name
        assert path.read_bytes() == (rebuilt / "fitted_models" / path.name).read_bytes(), path.name


def test_shipped_independent_fits_are_what_fit_all_poles_independent_writes(tmp_path: Path, monkeypatch) -> None:
    # the README and ident.rebuild name this command as the one that makes them
    monkeypatch.chdir(ROOT)
    out = tmp_path / "independent"
    result = runner.invoke(app, ["fit", "--all", "--poles", "independent", "--out-dir", str(out)])
    assert result.exit_code == 0, result.output
    shipped = sorted((ROOT / "fitted_models" / "independent").glob("*.json"))
    assert [p.name for p in shipped] == sorted(p.name for p in out.glob("*.json"))
    for path in shipped:
        fresh = json.loads((out / path.name).read_text())
        _assert_same_document(fresh, json.loads(path.read_text()), path.name)
