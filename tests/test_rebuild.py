"""The shipped outputs are up to date, and fitting gives the same bytes every time.

Staleness is judged by :func:`ident.rebuild.stale_fields`: the same structure, strings and data
hash, and every number within one unit of its last written digit. Another CPU's arithmetic can
flip a digit at a rounding boundary (:mod:`ident.models.rounding`), which is not staleness; a
model refitted to other data, or with another structure, is. On one machine, the bytes agree.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

from ident.models.document import load_model
from ident.rebuild import stale_fields

from .conftest import ROOT


def _shipped(root: Path) -> list[Path]:
    files = [root / "cfd_data" / "appendix_b.csv"]
    files += sorted((root / "fitted_models" / "paper").glob("*.json"))
    files += sorted((root / "fitted_models" / "independent").glob("*.json"))
    files += sorted((root / "fitted_models").glob("*.json"))
    files += sorted((root / "reports").glob("*.html")) + sorted((root / "reports").glob("*.svg"))
    return [f.relative_to(root) for f in files]


def _without_figures(html: str) -> str:
    """The page with each inline SVG reduced to a marker: figures' path data may differ in the
    last digits between matplotlib builds; every table, number and formula must not."""
    return re.sub(r"<svg.*?</svg>", "<svg/>", html, flags=re.DOTALL)


def test_the_same_files_are_shipped(rebuilt: Path) -> None:
    assert _shipped(rebuilt) == _shipped(ROOT)
    assert len(_shipped(ROOT)) == 1 + 12 + 12 + 12 + 1 + 1


def test_shipped_data_is_current(rebuilt: Path) -> None:
    relative = Path("cfd_data") / "appendix_b.csv"  # parsed from text: no arithmetic, so bytes
    assert (rebuilt / relative).read_bytes() == (ROOT / relative).read_bytes(), (
        f"{relative} is stale: run `ident rebuild`"
    )


def test_shipped_models_are_current(rebuilt: Path) -> None:
    for relative in _shipped(rebuilt):
        if relative.suffix == ".json":
            fresh, committed = (json.loads((root / relative).read_text()) for root in (rebuilt, ROOT))
            stale = stale_fields(fresh, committed)
            assert not stale, f"{relative} is stale: run `ident rebuild`\n" + "\n".join(stale[:20])


def test_staleness_tells_a_flipped_digit_from_a_stale_model() -> None:
    committed = json.loads((ROOT / "fitted_models" / "lox_Msy.json").read_text())
    assert stale_fields(committed, committed) == []

    def edited(change) -> dict:
        document = copy.deepcopy(committed)
        change(document)
        return document

    num = committed["num"][0]  # 6 significant digits: one unit of the last is 10^(e − 5)
    unit = 10.0 ** (len(str(int(abs(num)))) - 6)
    flipped = edited(lambda d: d["num"].__setitem__(0, num + unit))
    assert stale_fields(flipped, committed) == []  # noise: another CPU's rounding boundary
    moved = edited(lambda d: d["num"].__setitem__(0, num + 3 * unit))
    assert stale_fields(moved, committed) == [f"num[0]: {num + 3 * unit!r} ≠ {num!r}"]
    other_data = edited(lambda d: d["provenance"].__setitem__("data_sha256", "0" * 64))
    assert stale_fields(other_data, committed) == [
        f"provenance.data_sha256: {'0' * 64!r} ≠ {committed['provenance']['data_sha256']!r}"
    ]
    other_structure = edited(lambda d: d.__setitem__("den", d["den"][:-1]))
    assert stale_fields(other_structure, committed)[0].startswith("den: ")
    other_part = edited(lambda d: d["group"]["part"].__setitem__("poly_order", 7))
    assert stale_fields(other_part, committed) == [
        f"group.part.poly_order: 7 ≠ {committed['group']['part']['poly_order']}"
    ]


def test_shipped_report_is_current(rebuilt: Path) -> None:
    fresh = (rebuilt / "reports" / "index.html").read_text()
    committed = (ROOT / "reports" / "index.html").read_text()
    assert fresh.count("<svg") == committed.count("<svg") == 25
    assert _without_figures(fresh) == _without_figures(committed), "reports/index.html is stale: run `ident rebuild`"


def test_the_readmes_figure_is_current(rebuilt: Path) -> None:
    """Its curves, to a tenth of a point (path data may differ in the last digits between
    matplotlib builds; a refitted model moves them by more; .ci/run checks the bytes)."""
    fresh, committed = ((root / "reports" / "lox_Msy_bode.svg").read_text() for root in (rebuilt, ROOT))

    def coarse(svg: str) -> str:
        return re.sub(r"-?\d+\.\d+", lambda m: f"{float(m[0]):.1f}", svg)

    assert coarse(fresh) == coarse(committed), "reports/lox_Msy_bode.svg is stale: run `ident rebuild`"


def test_fit_all_writes_the_same_bytes_on_two_workers_as_rebuild_on_one(
    rebuilt: Path, cli_fits: dict[str, Path]
) -> None:
    """Two runs on this machine, with 1 and 2 worker processes: the files are byte-identical.
    The quick start and ident.rebuild name `ident fit --all [--model independent]` as what writes them
    (and `ident validate --write` their held-out errors)."""
    for poles, subfolder in (("shared", ""), ("independent", "independent")):
        written = sorted(cli_fits[poles].iterdir())
        assert [p.name for p in written] == sorted(
            p.name for p in (rebuilt / "fitted_models" / subfolder).glob("*.json")
        )
        for path in written:
            shipped = load_model(rebuilt / "fitted_models" / subfolder / path.name)
            if poles == "shared":  # ident validate --write adds the honest held-out errors, and nothing else
                assert shipped.metrics.held_out is not None
                shipped = shipped.model_copy(update={"metrics": shipped.metrics.model_copy(update={"held_out": None})})
            assert path.read_text() == shipped.dumps(), path.name
