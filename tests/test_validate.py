"""``ident validate``: folds refitted from scratch, scored as a user would score them by hand."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.data.harmonic import complex_response, load_harmonic_csv
from ident.data.synthetic import simulate_harmonic
from ident.holdout import amplitude_floor, folds, validate
from ident.models.document import load_model
from ident.models.transfer_function import TransferFunction
from ident.source import load_source
from tests.conftest import SHIPPED_DATA

runner = CliRunner()


def _group_csv(tmp_path: Path, tank: str, motion: str) -> Path:
    table = load_harmonic_csv(SHIPPED_DATA)
    path = tmp_path / f"{tank}_{motion}.csv"
    table[(table["tank"] == tank) & (table["motion"] == motion)].to_csv(path, index=False)
    return path


@pytest.mark.parametrize(("scheme", "deleted"), [("edges", [1.57, 6.28]), ("loo", [2.09, 3.14, 3.7])])
def test_a_scheme_is_what_deleting_its_runs_from_the_csv_and_running_ident_fit_gives(
    tmp_path: Path, scheme: str, deleted: list[float]
) -> None:
    """LOX roll: each band edge (edges), or each interior frequency (loo), deleted from the CSV in
    turn, ``ident fit --all`` run on what is left (every choice its own), the deleted runs
    predicted by the written models: the errors are those of ``ident validate --schemes``."""
    data = _group_csv(tmp_path, "lox", "roll")
    table = load_harmonic_csv(data)
    assert [w for w in sorted(table["omega_rad_s"].unique()) if (w in deleted)] == deleted
    pairs: dict[str, list[tuple[complex, complex]]] = {}
    for omega in deleted:
        reduced, out = tmp_path / f"without_{omega}.csv", tmp_path / f"models_{omega}"
        table[table["omega_rad_s"] != omega].to_csv(reduced, index=False)
        result = runner.invoke(app, ["fit", "--all", "--data", str(reduced), "--out-dir", str(out), "--jobs", "1"])
        assert result.exit_code == 0, result.output
        for channel, rows in table[table["omega_rad_s"] == omega].groupby("channel", sort=False):
            predicted = load_model(out / f"lox_{channel}.json").freqresp(np.array([omega]))[0]
            pairs.setdefault(str(channel), []).append((predicted, complex(complex_response(rows).mean())))
    result = runner.invoke(app, ["validate", "--data", str(data), "--schemes", scheme, "--json", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    scored = json.loads(result.output)["shared"][scheme]
    assert sorted(scored) == sorted(f"lox/{c}" for c in pairs)
    for channel, points in pairs.items():
        predicted, measured = np.array(points).T
        by_hand = np.linalg.norm(predicted - measured) / np.linalg.norm(measured)
        assert scored[f"lox/{channel}"] == pytest.approx(by_hand, rel=1e-9), channel


def test_a_scheme_without_folds_or_a_fold_that_cannot_be_fitted_scores_null_with_the_reason(tmp_path: Path) -> None:
    """Four frequencies at one amplitude: the amplitude scheme has no fold, and the one pairs fold
    leaves two frequencies, which nothing can be fitted to. The JSON says, per channel, null and why."""
    rows = simulate_harmonic(TransferFunction([50.0, 400.0], [1.0, 0.6, 4.0]), [1.0, 1.5, 2.0, 3.0], [5.0])
    data = tmp_path / "four.csv"
    rows.to_csv(data, index=False)
    result = runner.invoke(app, ["validate", "--data", str(data), "--schemes", "pairs,amplitude", "--json"])
    assert result.exit_code == 0, result.output
    record = json.loads(result.output)
    assert record["shared"]["amplitude"] == {"sim/F": None}
    assert "too few frequencies or amplitudes" in record["notes"]["shared"]["amplitude"]["sim/F"]
    assert record["summary"]["shared"]["amplitude"] == {"median": None, "worst": None}
    # pairs holds out 1.5 and 2.0 rad/s: two frequencies are left, which no model of the search can be fitted to
    assert record["shared"]["pairs"] == {"sim/F": None}
    assert "without ω = 1.5, 2 rad/s" in record["notes"]["shared"]["pairs"]["sim/F"]
    assert record["provenance"]["data_sha256"] == load_source(data).sha256


def test_the_amplitude_floor_is_the_error_of_predicting_each_amplitude_by_the_others_mean(tmp_path: Path) -> None:
    """Two amplitudes with responses 1 and 1.2 N/rad (real) at every frequency: each row predicted
    by the other's value, so e = √(n·0.2² + n·0.2²)/√(n·1² + n·1.2²) = 0.2·√2/√2.44."""
    rows = []
    for amplitude, gain in ((5.0, 1.0), (10.0, 1.2)):
        for omega in (1.0, 2.0, 3.0):
            rows.append(("t", "pitch", amplitude, omega, "F", gain * np.radians(amplitude), 0.0, "N", "x"))
    columns = ["tank", "motion", "input_amplitude_deg", "omega_rad_s", "channel", "output_amplitude",
               "output_phase_deg", "output_unit", "source_table"]  # fmt: skip
    data = tmp_path / "two_amplitudes.csv"
    pd.DataFrame(rows, columns=columns).to_csv(data, index=False)
    assert amplitude_floor(load_source(data)) == {"t/F": pytest.approx(0.2 * np.sqrt(2) / np.sqrt(2.44), rel=1e-12)}


def test_loo_folds_are_the_interior_frequencies_and_validate_scores_every_channel(tmp_path: Path) -> None:
    """The independent kind on LOX roll: three loo folds (2.09, 3.14, 3.7 rad/s), every channel scored."""
    source = load_source(_group_csv(tmp_path, "lox", "roll"))
    assert [f.omega_rad_s for f in folds(source, "loo")] == [(2.09,), (3.14,), (3.7,)]
    result = validate(source, kinds=["independent"], schemes=["loo"])
    scored = result.errors["independent"]["loo"]
    assert sorted(scored) == ["lox/Fsy", "lox/Msx", "lox/Msz"]
    assert all(e is not None and 0.0 < e < 2.0 for e in scored.values()), scored


def test_a_fold_fits_its_independent_models_without_their_own_held_out_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``validate`` scores a fold's predictions and discards its documents: it does not refit the
    fold's folds for their ``cv_rel_err`` (``FitSettings.held_out_error``), and the models are the
    ones a fit with that error gives."""
    from ident.fit.channel import documents
    from ident.fit.settings import FitSettings

    source = load_source(_group_csv(tmp_path, "lox", "roll"))
    with_error = documents.fit_channel_document(source, "lox", "Fsy", FitSettings(kind="independent"))
    without = documents.fit_channel_document(
        source, "lox", "Fsy", FitSettings(kind="independent", held_out_error=False)
    )
    assert with_error.metrics.cv_rel_err is not None and without.metrics.cv_rel_err is None
    assert (without.num, without.den, without.delay_s) == (with_error.num, with_error.den, with_error.delay_s)

    def refused(*_: object, **__: object) -> None:
        raise AssertionError("a fold refitted its own folds")

    monkeypatch.setattr(documents, "independent_cv", refused)
    scored = validate(source, kinds=["independent"], schemes=["edges"]).errors["independent"]["edges"]
    assert all(e is not None for e in scored.values()), scored


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--schemes", "loo,bogus"], "--schemes takes a comma-separated list of loo, pairs, edges, amplitude"),
        (["--model", "paper"], "--model takes a comma-separated list of shared, independent"),
        (["--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"], "give --jobs or --scheduler, not both"),
    ],
)
def test_a_bad_validate_option_is_one_message_and_a_nonzero_exit(args: list[str], message: str) -> None:
    result = runner.invoke(app, ["validate", *args])
    assert result.exit_code != 0
    assert message in result.output
    assert "Traceback" not in result.output


def test_validate_write_stores_the_errors_by_scheme_in_the_models(tmp_path: Path) -> None:
    """--write puts each channel's errors into its model's metrics.held_out; the numbers are those
    validate prints, and a folder of another kind is refused before any work."""
    import shutil

    data = _group_csv(tmp_path, "kerosene", "pitch")
    models = tmp_path / "emm"
    fitted = runner.invoke(app, ["fit", "--all", "--model", "emm", "--data", str(data), "--out-dir", str(models)])
    assert fitted.exit_code == 0, fitted.output
    result = runner.invoke(app, ["validate", "--data", str(data), "--model", "emm", "--schemes", "loo,pairs",
                                 "--json", "--write", str(models)])  # fmt: skip
    assert result.exit_code == 0, result.output
    printed = json.loads(result.stdout)["emm"]
    for channel in ("Fsx", "Fsz", "Msy"):
        held = load_model(models / f"kerosene_{channel}.json").metrics.held_out
        assert held == {s: pytest.approx(printed[s][f"kerosene/{channel}"], rel=1e-5) for s in ("loo", "pairs")}
    shared = tmp_path / "shared"
    shutil.copytree(models, shared)
    again = runner.invoke(app, ["validate", "--data", str(data), "--model", "shared", "--schemes", "loo",
                                "--write", str(shared)])  # fmt: skip
    assert again.exit_code != 0 and "of kind emm, not shared" in again.output
    two = runner.invoke(app, ["validate", "--data", str(data), "--model", "shared,emm", "--write", str(shared)])
    assert two.exit_code != 0 and "give one --model" in two.output
