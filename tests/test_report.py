"""The HTML report and the plots, with a render check in a real (headless Chromium) browser."""

from __future__ import annotations

import base64
import html
import json
import os
import re
import shutil
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.models.formatting import format_number, format_polynomial
from ident.report.html import build_report
from ident.report.plots import blank_axes, bode, nyquist, svg_text
from ident.source import load_source

from .conftest import ROOT, SHIPPED_DATA

runner = CliRunner()
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM_FLAGS = (
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--window-size=1366,900",
)  # fmt: skip


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    vehicle = ROOT / "cfd_data" / "example_vehicle.yaml"
    return build_report(SHIPPED_DATA, ROOT / "fitted_models", tmp_path_factory.mktemp("report"), vehicle)


def _browser(tmp_path: Path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        message = "headless Chromium is needed: apt-get install chromium chromium-driver"
        if os.environ.get("CI"):
            pytest.fail(f"{message} (.ci/run installs them; CI must not skip this test)")
        pytest.skip(message)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=options)


def test_report_renders_in_a_real_browser(report: Path, tmp_path: Path) -> None:
    browser = _browser(tmp_path)
    try:
        browser.get(report.resolve().as_uri())
        errors = [entry for entry in browser.get_log("browser") if entry["level"] == "SEVERE"]
        assert errors == [], errors
        sizes = browser.execute_script(
            "return Array.from(document.querySelectorAll('figure svg'))"
            ".map(e => { const r = e.getBoundingClientRect(); return [r.width, r.height]; });"
        )
        assert len(sizes) == 25  # a Bode and a Nyquist plot for each of the 12 channels, and the damping curve
        assert all(width > 100 and height > 100 for width, height in sizes), sizes
        sections = browser.execute_script(
            "return Array.from(document.querySelectorAll('section.channel')).map(s => s.id);"
        )
        assert sorted(sections) == sorted(
            f"{tank}-{channel}"
            for tank in ("lox", "kerosene")
            for channel in ("Fsx", "Fsz", "Msy", "Fsy", "Msx", "Msz")
        )
        # self-contained: the page fetched nothing (no CDN, font or image requests)
        assert browser.execute_script("return performance.getEntriesByType('resource').length;") == 0
        ARTIFACTS.mkdir(exist_ok=True)
        assert browser.save_screenshot(str(ARTIFACTS / "report.png"))
        assert (ARTIFACTS / "report.png").stat().st_size > 10_000
        # printing honours the page's @page A4 rule: every page 595 × 842 pt, a channel a page at least
        pdf = base64.b64decode(browser.execute_cdp_cmd("Page.printToPDF", {"preferCSSPageSize": True})["data"])
        (ARTIFACTS / "report.pdf").write_bytes(pdf)
        boxes = re.findall(rb"/MediaBox\s*\[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", pdf)
        assert len(boxes) >= 13
        assert all(abs(float(w) - 595.3) < 1.5 and abs(float(h) - 841.9) < 1.5 for w, h in boxes), set(boxes)
        # nothing is cut off: no horizontal overflow at 1400 px, nor in print at A4's text width
        # (210 mm less 2 × 12 mm of margin = 703 px)
        for width, media in ((1400, "screen"), (703, "print")):
            browser.set_window_size(width, 1000)
            browser.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": media})
            browser.get(report.resolve().as_uri())
            scroll, client = browser.execute_script(
                "return [document.documentElement.scrollWidth, document.documentElement.clientWidth];"
            )
            assert scroll <= client + 1, (width, media, scroll, client)
    finally:
        browser.quit()


def test_report_content(report: Path) -> None:
    html = report.read_text()
    assert html.count("<svg") == 25
    assert "Tank positions are <b>not the paper's</b>" in html and "destabilising band(s)" in html
    assert "are assumed" in html and "CFD means (same geometry)" in html
    for fragment in ("Table 2: the paper's models and ours", "Provenance", "Poles and zeros", "Fitted parameters",
                     load_source(SHIPPED_DATA).sha256, "R printed", "floor"):  # fmt: skip
        assert fragment in html
    assert "<i>s</i><sup>2</sup>" in html and "−" in html  # readable math: superscripts, real minus
    assert "http://" not in html.replace('xmlns="http://www.w3.org/2000/svg"', "").replace(
        'xmlns:xlink="http://www.w3.org/1999/xlink"', ""
    ).replace("http://www.w3.org/1999/xlink", "").replace("http://purl.org/dc", "").replace(
        "http://creativecommons.org/ns#", ""
    ).replace("http://www.w3.org/1999/02/22-rdf-syntax-ns#", "")
    assert "https://" not in html
    assert "@page { size: A4" in html


def test_math_formatting() -> None:
    assert format_number(-3.9e-13, html=True) == "−3.9×10<sup>−13</sup>"
    assert format_number(18274.99, html=True) == "18270"
    assert format_polynomial([1183.0, 3.9e-13, -722.3], html=True) == "1183&#8201;<i>s</i><sup>2</sup> − 722.3"


def test_plot_functions_take_axes_and_return_the_figure(shipped_source) -> None:
    rows = shipped_source.rows("lox", "Fsx")
    figure, axes = plt.subplots(2, 1)
    assert bode(rows, ax=axes) is figure
    figure2, axis = plt.subplots()
    assert nyquist(rows, ax=axis) is figure2
    assert len(axis.get_lines()) >= 3
    plt.close("all")


def test_figures_on_reused_axes_are_byte_identical_to_figures_on_new_axes(shipped_source) -> None:
    # the report draws every channel on one pair of wiped axes per process; nothing of the
    # channel drawn before (lines, band, legend, limits, the Nyquist aspect) may show
    from ident.models.document import load_models
    from ident.paper.documents import paper_documents

    papers = {(p.tank, p.channel): p for p in paper_documents(shipped_source)}
    keys = [("lox", "Msy"), ("kerosene", "Fsy"), ("lox", "Msx"), ("kerosene", "Fsz")]

    def figures(key: tuple[str, str], reuse: bool) -> tuple[str, str]:
        rows, paper = shipped_source.rows(*key), papers.get(key)
        ours = load_models(ROOT / "fitted_models", shipped_source, [key])[key]
        bode_axes = blank_axes("bode") if reuse else None
        nyquist_axis = blank_axes("nyquist")[0] if reuse else None
        return (
            svg_text(bode(rows, ours, paper, bode_axes), "b"),
            svg_text(nyquist(rows, ours, paper, nyquist_axis), "n"),
        )

    new = {key: figures(key, reuse=False) for key in keys}
    for key in [*keys, keys[0]]:
        assert figures(key, reuse=True) == new[key], key


@pytest.mark.parametrize("suffix", [".svg", ".png"])
def test_plot_command(tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"msy{suffix}"
    result = runner.invoke(app, ["plot", "--tank", "lox", "--channel", "Msy", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == [out.name]


def test_plot_command_refuses_other_formats(tmp_path: Path) -> None:
    result = runner.invoke(app, ["plot", "--tank", "lox", "--channel", "Msy", "--out", str(tmp_path / "x.jpg")])
    assert result.exit_code == 1 and "must end in .svg or .png" in result.stderr


def _models_copy(tmp_path: Path) -> Path:
    models = tmp_path / "models"
    models.mkdir()
    for path in (ROOT / "fitted_models").glob("*.json"):
        (models / path.name).write_text(path.read_text())
    return models


def test_model_without_matching_data_fails_and_writes_nothing(tmp_path: Path) -> None:
    models = _models_copy(tmp_path)
    (models / "aft_Fz.json").write_text(
        (models / "lox_Fsx.json")
        .read_text()
        .replace('"tank": "lox"', '"tank": "aft"')
        .replace('"channel": "Fsx"', '"channel": "Fz"')
    )
    out = tmp_path / "out"
    result = runner.invoke(app, ["report", "--models", str(models), "--out", str(out)])
    assert result.exit_code == 1
    assert "aft_Fz.json: model of aft/Fz has no matching data in cfd_data/appendix_b.csv" in result.stderr
    assert not out.exists()


def test_corrupt_model_json_fails_and_leaves_the_old_report(tmp_path: Path) -> None:
    models = _models_copy(tmp_path)
    (models / "lox_Msz.json").write_text("{ not json")
    out = tmp_path / "out"
    out.mkdir()
    (out / "index.html").write_text("old report")
    result = runner.invoke(app, ["report", "--models", str(models), "--out", str(out)])
    assert result.exit_code == 1 and "lox_Msz.json, line 1" in result.stderr and "not valid JSON" in result.stderr
    assert (out / "index.html").read_text() == "old report"
    assert [p.name for p in out.iterdir()] == ["index.html"]


def test_a_cached_report_is_the_report_and_a_changed_model_misses_the_cache(tmp_path: Path, monkeypatch) -> None:
    """The cache (ident._cache) saves time only: warm equals cold equals uncached, byte for byte,
    and a model that changed is drawn afresh."""
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path / "cache"))
    vehicle = ROOT / "cfd_data" / "example_vehicle.yaml"
    cold = build_report(SHIPPED_DATA, ROOT / "fitted_models", tmp_path / "cold", vehicle).read_bytes()
    assert len(list((tmp_path / "cache").rglob("*"))) > 12
    warm = build_report(SHIPPED_DATA, ROOT / "fitted_models", tmp_path / "warm", vehicle).read_bytes()
    monkeypatch.setenv("IDENT_CACHE_DIR", "off")
    uncached = build_report(SHIPPED_DATA, ROOT / "fitted_models", tmp_path / "off", vehicle).read_bytes()
    assert cold == warm == uncached
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path / "cache"))
    models = tmp_path / "models"
    shutil.copytree(ROOT / "fitted_models", models, ignore=shutil.ignore_patterns("paper"))
    path = models / "lox_Msy.json"
    path.write_text(path.read_text().replace('"delay_s": 0.', '"delay_s": 0.1', 1))
    changed = build_report(SHIPPED_DATA, models, tmp_path / "changed", vehicle).read_text()
    assert changed != cold.decode()
    assert changed.count("<svg") == cold.decode().count("<svg")


def test_table_plot_and_report_run_on_a_users_own_tanks_and_channels(tmp_path: Path) -> None:
    """No paper model for 'aft'/'Fx'/'My': the paper's columns are blank, nothing is refused."""
    from ident.data.synthetic import write_campaign
    from ident.models.transfer_function import TransferFunction

    systems = {"Fx": TransferFunction([50.0, 300.0], [1.0, 0.8, 4.0]),
               "My": TransferFunction([400.0, 900.0], [1.0, 0.8, 4.0], 0.2)}  # fmt: skip
    manifest = write_campaign(tmp_path / "runs", systems, [1.0, 1.5, 2.0, 2.5, 3.0], [5.0, 10.0], {"aft": "starccm"},
                              samples_per_period=40)  # fmt: skip
    data, models = tmp_path / "mine.csv", tmp_path / "models"
    assert runner.invoke(app, ["campaign", str(manifest), "--out", str(data), "--workers", "1"]).exit_code == 0
    fit = runner.invoke(app, ["fit", "--all", "--data", str(data), "--out-dir", str(models)])
    assert fit.exit_code == 0, fit.output
    table = runner.invoke(app, ["table", "--data", str(data), "--models", str(models)])
    assert table.exit_code == 0, table.output
    rows = [line for line in table.stdout.splitlines() if line.startswith("aft/") and " " in line]
    assert len(rows) == 2 and all(line.split()[1:4] == ["—", "—", "—"] for line in rows)  # no paper: no R
    plot = runner.invoke(app, ["plot", "--data", str(data), "--models", str(models), "--tank", "aft",
                               "--channel", "My", "--out", str(tmp_path / "my.svg")])  # fmt: skip
    assert plot.exit_code == 0, plot.output
    report = runner.invoke(app, ["report", "--data", str(data), "--models", str(models), "--out", str(tmp_path)])
    assert report.exit_code == 0, report.output
    page = (tmp_path / "index.html").read_text()
    assert 'id="aft-Fx"' in page or "aft/Fx" in page


def test_the_shipped_independent_fits_stand_for_refits(tmp_path: Path) -> None:
    """The report reads fitted_models/independent/ rather than refitting: the page is the one a
    refit gives (that folder left out of the copy); a file there is used only when it is an
    independent fit of the same data by this version, and anything else there is refitted, not an error."""
    models = _models_copy(tmp_path)
    refitted = build_report(SHIPPED_DATA, models, tmp_path / "refit").read_text()
    assert build_report(SHIPPED_DATA, ROOT / "fitted_models", tmp_path / "shipped").read_text() == refitted
    held = json.loads((ROOT / "fitted_models" / "independent" / "lox_Fsx.json").read_text())["metrics"]["cv_rel_err"]
    assert f"<td>{format_number(held, 3, html=True)}</td>" in refitted  # LOX Fsx: its independent fit

    (models / "independent").mkdir()
    original = (ROOT / "fitted_models" / "independent" / "lox_Fsx.json").read_text()
    held_out = f'"cv_rel_err": {json.loads(original)["metrics"]["cv_rel_err"]}'
    assert held_out in original
    edited = models / "independent" / "lox_Fsx.json"
    edited.write_text(original.replace(held_out, '"cv_rel_err": 7.7776', 1))
    assert "<td>7.78</td>" in build_report(SHIPPED_DATA, models, tmp_path / "read").read_text()

    sha = json.loads(original)["provenance"]["data_sha256"]
    stale = original.replace(held_out, '"cv_rel_err": 7.7776', 1).replace(sha, "0" * 64)
    msy = (ROOT / "fitted_models" / "independent" / "lox_Msy.json").read_text()
    rel_err = f'"rel_err": {json.loads(msy)["metrics"]["rel_err"]}'
    assert rel_err in msy
    other_version = msy.replace('"ident_version": "', '"ident_version": "0.0.1+', 1).replace(rel_err, '"rel_err": 7.70')
    for name, text in {"kerosene_Fsy.json": stale, "lox_Fsy.json": "{ not json", "lox_Msy.json": other_version,
                       "lox_Fsx.json": "[" * 100_000 + "]" * 100_000,
                       "lox_Msz.json": (ROOT / "fitted_models" / "lox_Msz.json").read_text()}.items():  # fmt: skip
        (models / "independent" / name).write_text(text)
    assert build_report(SHIPPED_DATA, models, tmp_path / "ignored").read_text() == refitted


def test_a_bad_vehicle_file_fails_the_report_with_one_line_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "vehicle.yaml"
    bad.write_text("tanks: {lox: {position_m: [1, 2]}}\n")
    out = tmp_path / "out"
    result = runner.invoke(app, ["report", "--vehicle", str(bad), "--out", str(out)])
    assert result.exit_code == 1
    assert result.stderr.strip() == f"error: {bad}, field name: Field required"
    assert not out.exists()


def test_the_report_lists_each_groups_candidates_with_the_chosen_and_the_rejected(tmp_path: Path) -> None:
    """Every structure a group's selection tried, with its held-out errors as its JSON has them,
    the chosen one marked, and a rejected one named with the reason (as `ident fit` prints them)."""
    page = build_report(SHIPPED_DATA, ROOT / "fitted_models", tmp_path / "shipped").read_text()
    assert page.count('<table class="candidates">') == 4  # one per tank and motion
    selection = json.loads((ROOT / "fitted_models" / "kerosene_Fsy.json").read_text())["group"]["selection"]
    chosen = selection["candidates"][selection["chosen"]]
    section = page[page.index("Structures tried for kerosene / roll") :]
    row = section[section.index('<tr class="chosen">') :]
    row = row[: row.index("</tr>")]
    assert f"<td>{chosen['n_parameters']}</td>" in row and "<b>chosen</b>" in row
    assert f"<td>{format_number(chosen['score'], 3, html=True)}</td>" in row  # the held-out score, as ident prints it
    rejections = [
        c["rejected"]
        for name in ("lox_Fsx", "kerosene_Fsx", "lox_Fsy", "kerosene_Fsy")  # one channel of each group
        for c in json.loads((ROOT / "fitted_models" / f"{name}.json").read_text())["group"]["selection"]["candidates"]
        if c["rejected"]
    ]
    assert page.count("rejected: ") == len(rejections)  # each with its reason, as the JSON has it
    assert all(f"rejected: {html.escape(reason)}" in page for reason in rejections)

    reason = "a mode of its fit to all rows sits on the damping floor (ωn 4.11 rad/s, ζ 0.118)"
    models = _models_copy(tmp_path)
    for name in ("kerosene_Fsy.json", "kerosene_Msx.json", "kerosene_Msz.json"):
        document = json.loads((models / name).read_text())
        document["group"]["selection"]["candidates"][1]["rejected"] = reason
        (models / name).write_text(json.dumps(document))
    edited = build_report(SHIPPED_DATA, models, tmp_path / "edited").read_text()
    assert edited.count(f"rejected: {reason}") == 1


def test_the_shipped_report_leaks_no_raw_value_and_marks_where_the_paper_is_closer() -> None:
    """Issue #23: "structure None" was printed, and kerosene Fsx's 0.43× (the paper closer to
    the data than ident) was shown like any other cell."""
    page = (ROOT / "reports" / "index.html").read_text(encoding="utf-8")
    assert "None" not in re.sub(r"<[^>]+>", " ", page).replace("Nonetheless", "")
    assert re.search(r'class="worse">0\.\d+× \(paper closer\)', page)


def test_a_nyquist_plot_labels_the_data_frequencies_and_shows_the_way_omega_grows(shipped_source) -> None:
    """Issue #23: each data frequency on the model's curve is labelled (in rad/s), points closer
    than the labels' room share one label, and an arrow points the way ω grows."""
    from ident.models.document import load_models

    rows = shipped_source.rows("lox", "Msy")
    ours = load_models(ROOT / "fitted_models", shipped_source, [("lox", "Msy")])["lox", "Msy"]
    axis = nyquist(rows, ours).axes[0]
    labels = [t.get_text() for t in axis.texts if t.get_text()]
    assert labels[0] == "1.05 rad/s"
    assert sorted(w for label in labels for w in label.replace(" rad/s", "").split(", ")) == sorted(
        f"{w:g}" for w in sorted(set(rows["omega_rad_s"]))
    )
    (arrow,) = [t for t in axis.texts if not t.get_text()]
    tail, tip = (complex(*xy) for xy in (arrow.xyann, arrow.xy))
    grid = np.geomspace(rows["omega_rad_s"].min(), rows["omega_rad_s"].max(), 200)
    g = ours.freqresp(grid)
    k = int(np.argmin(abs(g - tail)))
    assert abs(g[k + 1] - tip) < 1e-9 * abs(tip)  # tail → tip is ω → the next larger ω
    assert "ω increasing" in [t.get_text() for t in axis.get_legend().get_texts()]


def test_the_band_past_the_data_is_labelled_extrapolated_and_hatched(shipped_source) -> None:
    from ident.models.document import load_models

    rows = shipped_source.rows("lox", "Msy")
    ours = load_models(ROOT / "fitted_models", shipped_source, [("lox", "Msy")])["lox", "Msy"]
    magnitude = bode(rows, ours).axes[0]
    legend = [t.get_text() for t in magnitude.get_legend().get_texts()]
    assert "95 % band" in legend and "95 % band, extrapolated" in legend
    hatched = [c for c in magnitude.collections if c.get_hatch()]
    shaded = [c for c in magnitude.collections if not c.get_hatch() and c.get_label() == "95 % band"]
    assert len(hatched) == 1 and len(shaded) == 1
    low, high = rows["omega_rad_s"].min(), rows["omega_rad_s"].max()
    hatched_x = np.concatenate([p.vertices[:, 0] for p in hatched[0].get_paths()])
    shaded_x = np.concatenate([p.vertices[:, 0] for p in shaded[0].get_paths()])
    assert shaded_x.min() > low * 0.95 and shaded_x.max() < high * 1.05  # within the data, to a sample
    assert hatched_x.min() < low * 0.9 and hatched_x.max() > high * 1.1


def test_the_report_leads_with_held_out_prediction(report: Path) -> None:
    """Issue #23: the first cards are the shipped models' held-out errors (the numbers of their
    JSON), and closeness to the fitted data is labelled in-sample, with the paper's wins named."""
    import statistics

    from ident.models.document import load_models

    page = report.read_text()
    cards = re.findall(r'<div class="card[^"]*"><span>(.*?)</span><b>(.*?)</b>', page[: page.index("<nav>")])
    assert cards[0][0].startswith("held-out error, each interior frequency held out")
    assert cards[1][0].startswith("held-out error, a band edge held out")
    models = load_models(ROOT / "fitted_models", load_source(SHIPPED_DATA), None)
    median = statistics.median(m.metrics.held_out["loo"] for m in models.values())
    assert cards[0][1] == format_number(median, 3)
    assert cards[-1][0].startswith("in-sample, not a prediction")
    assert re.search(r'class="note worse">the paper is closer on kerosene/Fsx', page)
