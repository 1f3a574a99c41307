"""The transfer-function model and its JSON document."""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest
from scipy import signal

from ident.errors import ModelSpecError, PadeWarning, SchemaError
from ident.models import TransferFunction, json_schema, load_model, save_model
from ident.models.document import parse_model
from ident.models.export import to_control, to_scipy
from ident.models.formatting import format_transfer_function
from ident.models.transfer_function import PARALLEL_RTOL, ParallelForm

from .conftest import ROOT

EXAMPLE = ROOT / "fitted_models" / "paper" / "lox_Msy.json"


def test_freqresp_matches_scipy_and_python_control() -> None:
    model = TransferFunction([2.0, -1.0, 5.0], [2.0, 1.6, 8.0, 3.0])  # normalised to monic
    assert model.den[0] == 1.0 and model.num[0] == 1.0
    omega = np.geomspace(0.1, 10, 25)
    _, h = signal.freqs(model.num, model.den, worN=omega)
    np.testing.assert_allclose(model.freqresp(omega), h, rtol=1e-12)
    np.testing.assert_allclose(to_control(model)(1j * omega), h, rtol=1e-12)
    _, h_scipy = signal.freqresp(to_scipy(model), omega)
    np.testing.assert_allclose(h_scipy, h, rtol=1e-12)


def test_delay_and_pade() -> None:
    model = TransferFunction([1.0], [1.0, 1.0], delay_s=0.5)
    omega = np.array([0.5, 1.0, 2.0])
    expected = np.exp(-0.5j * omega) / (1j * omega + 1)
    np.testing.assert_allclose(model.freqresp(omega), expected, rtol=1e-14)
    with pytest.raises(ModelSpecError, match="pade_order must be 1 to 20"):
        to_control(model, pade_order=0)  # never drops the delay silently
    with pytest.warns(PadeWarning, match=r"Padé \(6,6\)"):
        approx = to_control(model, pade_order=6)(1j * omega)
    np.testing.assert_allclose(approx, expected, rtol=1e-6)


def test_improper_model_is_evaluated_and_held_by_scipy_and_control() -> None:
    model = TransferFunction([1183.0, 0.0, -722.3])
    assert model.freqresp([1.0])[0] == pytest.approx(-1183.0 - 722.3)  # 1183·(j)² − 722.3, by hand
    assert model.poles.size == 0
    np.testing.assert_allclose(model.zeros, [-np.sqrt(722.3 / 1183), np.sqrt(722.3 / 1183)])
    omega = np.array([0.5, 2.0, 7.0])
    _, via_scipy = signal.freqresp(to_scipy(model), omega)
    np.testing.assert_allclose(via_scipy, -1183.0 * omega**2 - 722.3, rtol=1e-12)
    np.testing.assert_allclose(to_control(model)(1j * omega), -1183.0 * omega**2 - 722.3, rtol=1e-12)


@pytest.mark.parametrize(
    ("num", "den", "delay", "message"),
    [
        ([1.0, np.nan], [1.0], 0.0, r"num\[1\] is nan"),
        ([1.0], [0.0, 0.0], 0.0, "den is all zeros"),
        ([1.0], [1.0, 1.0], -0.1, "delay_s must be"),
        ([], [1.0], 0.0, "non-empty"),
    ],
)
def test_bad_coefficients_are_refused(num, den, delay, message) -> None:
    with pytest.raises(ModelSpecError, match=message):
        TransferFunction(num, den, delay)


def test_parallel_form_expands_to_the_same_num_and_den() -> None:
    # 1/(s+1) + (s+2)/(s²+s+4) + 3, expanded by hand over D = (s+1)(s²+s+4) = s³ + 2s² + 5s + 4
    parallel = ParallelForm([([1.0], [1.0, 1.0]), ([1.0, 2.0], [1.0, 1.0, 4.0])], [3.0])
    model = TransferFunction.from_parallel(parallel, delay_s=0.2)
    np.testing.assert_array_equal(model.den, [1.0, 2.0, 5.0, 4.0])
    np.testing.assert_array_equal(model.num, [3.0, 8.0, 19.0, 18.0])
    s = 1j * np.array([0.1, 2.0, 30.0])
    by_hand = (1 / (s + 1) + (s + 2) / (s**2 + s + 4) + 3) * np.exp(-0.2 * s)
    np.testing.assert_allclose(model.freqresp(s.imag), by_hand, rtol=1e-15)
    np.testing.assert_allclose(np.sort_complex(model.poles), np.sort_complex(np.roots(model.den)), rtol=1e-12)


def test_a_parallel_form_that_disagrees_with_num_den_is_refused() -> None:
    parallel = ParallelForm([([1.0], [1.0, 1.0])])
    assert TransferFunction([1.0], [1.0, 1.0], parallel=parallel).parallel is parallel
    # within the digits a document writes, num/den agree; beyond them, they do not
    assert TransferFunction([1.0 + 0.9 * PARALLEL_RTOL], [1.0, 1.0], parallel=parallel).parallel is parallel
    with pytest.raises(ModelSpecError, match=r"the parallel form disagrees with num"):
        TransferFunction([1.0 + 2 * PARALLEL_RTOL], [1.0, 1.0], parallel=parallel)
    with pytest.raises(ModelSpecError, match=r"sections\[0\] must have a denominator of order 1 or 2"):
        ParallelForm([([1.0], [1.0, 1.0, 1.0, 1.0])])


def test_formatting_uses_real_minus_signs() -> None:
    assert format_transfer_function(TransferFunction([1183.0, 0.0, -722.3])) == "1183 s^2 − 722.3"
    text = format_transfer_function(TransferFunction([-577.0, -1931.0], [1.0, 3.519], 0.5))
    assert text == "e^(−0.5 s) · (−577 s − 1931) / (s + 3.519)"


def test_json_round_trip(tmp_path: Path) -> None:
    document = load_model(EXAMPLE)
    path = save_model(document, tmp_path / "copy.json")
    again = load_model(path)
    assert again == document
    assert path.read_text() == EXAMPLE.read_text()
    assert list(json.loads(path.read_text())) == [
        "schema", "schema_version", "tank", "channel", "input", "output", "num", "den", "delay_s",
        "parallel_form", "metrics", "fit", "group", "emm", "reference", "provenance",
    ]  # fmt: skip


def test_document_delegates_to_the_model() -> None:
    document = load_model(EXAMPLE)
    assert document.delay_s == 1.0
    np.testing.assert_allclose(document.freqresp([1.0]), document.transfer_function.freqresp([1.0]))
    assert np.all(document.poles.real < 0)
    with pytest.warns(PadeWarning):
        assert isinstance(document.to_control(pade_order=4), control.TransferFunction)
    assert document.schema == "ident.transfer_function"  # the field, not pydantic's method


def _mutated(change) -> dict:
    raw = json.loads(EXAMPLE.read_text())
    change(raw)
    return raw


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("num"), r"field num: Field required"),
        (lambda d: d.update(schema_version=2), r"field schema_version: 2 is not supported"),
        (lambda d: d.update(den=[2.0, 1.0]), r"den must be monic"),
        (lambda d: d.update(delay_s=-1), r"field delay_s"),
        (lambda d: d.update(colour="red"), r"field colour: Extra inputs are not permitted"),
        (lambda d: d["provenance"].update(data_sha256="abc"), r"field provenance.data_sha256"),
        (lambda d: d.update(reference=None), r"needs a 'fit' or a 'reference'"),
        (
            lambda d: d.update(parallel_form={"sections": [{"num": [1.0], "den": [1.0, 2.0]}], "polynomial": [0.0]}),
            r"field \(document\): .*parallel form disagrees with num",
        ),
        (
            lambda d: d.update(parallel_form={"sections": [{"num": [1.0, 2.0], "den": [1.0, 2.0]}], "polynomial": [0]}),
            r"sections\[0\] must have a denominator of order 1 or 2 and a numerator of lower order",
        ),
    ],
)
def test_invalid_documents_are_refused(change, message) -> None:
    with pytest.raises(SchemaError, match=message):
        parse_model(_mutated(change), "model.json")


def test_corrupt_json_names_file_line_and_column(tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text('{\n  "schema": "ident.transfer_function",\n  "num": [1, 2,\n')
    with pytest.raises(SchemaError, match=r"broken.json, line \d+, column \d+: not valid JSON"):
        load_model(path)


def test_json_schema_is_published() -> None:
    schema = json_schema()
    assert schema["title"] == "ModelDocument"
    assert {"num", "den", "delay_s", "metrics", "provenance"} <= set(schema["properties"])


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "fitted_models").glob("*.json")))
def test_every_shipped_model_goes_to_scipy_and_control_with_its_delay(name: str) -> None:
    """load_model(p).to_scipy()/.to_control() against freqresp: 1e-9 without a delay, improper
    models included; with a delay, within the Padé bound that the warning states."""
    import re
    import warnings

    document = load_model(ROOT / "fitted_models" / name)
    low, high = document.omega_range()
    omega = np.geomspace(low, high, 60)
    exact = document.freqresp(omega)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        via_scipy = signal.freqresp(document.to_scipy(), omega)[1]
        via_control = document.to_control()(1j * omega)
    stated = [w for w in caught if issubclass(w.category, PadeWarning)]
    if document.delay_s == 0:
        assert stated == []
        bound = 1e-9
    else:
        assert len(stated) == 2
        bound = float(re.search(r"≤ ([0-9.e-]+)", str(stated[0].message)).group(1))
        assert bound <= 1e-3
    for approximated in (via_scipy, via_control):
        assert np.max(np.abs(approximated - exact) / np.abs(exact)) <= bound * (1 + 1e-6)


def test_fit_settings_are_typed_by_the_kind_of_fit() -> None:
    from ident.models.document import SharedSettings

    shared = load_model(ROOT / "fitted_models" / "lox_Msy.json")
    assert isinstance(shared.fit.settings, SharedSettings) and shared.fit.kind == "shared"
    raw = json.loads((ROOT / "fitted_models" / "lox_Msy.json").read_text())
    raw["fit"]["settings"]["colour"] = "blue"  # fits none of the three kinds
    with pytest.raises(SchemaError, match=r"fit\.settings"):
        parse_model(raw, "m.json")


def test_a_model_prints_in_two_lines_and_its_poles_are_a_property() -> None:
    """Printing a model dumped 21,462 characters; python-control prints a short transfer function
    (issue #23). poles and zeros are properties, as numbers are."""
    document = load_model(ROOT / "fitted_models" / "lox_Msy.json")
    text = repr(document)
    assert text == str(document) and text.count("\n") == 1 and len(text) < 300
    assert text.startswith("ModelDocument(lox/Msy, shared, rad → N*m, rel_err ")
    assert "G(s) = (1252 s^5 + " in text
    assert repr(document.transfer_function).startswith("TransferFunction((1252 s^5")
    np.testing.assert_allclose(np.sort_complex(document.poles), np.sort_complex(np.roots(document.den)), rtol=1e-6)
    np.testing.assert_allclose(np.sort_complex(document.zeros), np.sort_complex(np.roots(document.num)), rtol=1e-6)
    assert '<span class="frac">' in document._repr_html_()
