"""A fixed corpus of hostile inputs across the commands, and property tests of the readers.

Every corpus case is bad input. The contract: a non-zero exit, exactly one ``error:`` line on
stderr (a campaign adds one per failed run; each corpus campaign has one), no traceback, and
no file changed or left behind in the case's folder. The command runs in-process through the
console script's entry point (:func:`ident.cli.main.run`), as a user's shell would run it.
"""

from __future__ import annotations

import json
import os
import random
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ident.cli.main import run
from ident.data.harmonic import harmonic_csv_text, load_harmonic_csv
from ident.data.schema import COLUMNS
from ident.errors import DataError, SchemaError
from ident.models.document import load_model, parse_model

from .conftest import ROOT, SHIPPED_DATA, TEST_DATA

SEED = 20261216
CSV_HEADER = ",".join(COLUMNS)
GOOD_ROWS = [line for line in SHIPPED_DATA.read_text().splitlines()[1:] if line.startswith("lox,pitch")]
GOOD_MODEL = json.loads((ROOT / "fitted_models" / "lox_Msy.json").read_text())
GOOD_VEHICLE = (ROOT / "cfd_data" / "example_vehicle.yaml").read_text()
GOOD_HISTORY = (TEST_DATA / "generic.csv").read_text()


@dataclass(frozen=True)
class Case:
    name: str
    files: dict[str, bytes]
    argv: list[str]  # "{dir}" stands for the case's folder


def _csv(rows: list[str], header: str = CSV_HEADER) -> bytes:
    return ("\n".join([header, *rows]) + "\n").encode()


def _set_field(row: str, field: str, value: str) -> str:
    cells = row.split(",")
    cells[COLUMNS.index(field)] = value
    return ",".join(cells)


def _other_unit(row: str) -> str:
    return "N" if row.split(",")[COLUMNS.index("output_unit")] == "N*m" else "N*m"


def _csv_cases(rng: random.Random) -> list[Case]:
    """Harmonic CSVs, through ``fit --all`` and ``table``."""
    bodies: dict[str, bytes] = {
        "empty": b"",
        "header only": _csv([]),
        "binary": bytes(rng.randrange(256) for _ in range(400)),
        "utf-16": _csv(GOOD_ROWS[:4]).decode().encode("utf-16"),
        "latin-1 tank": _csv([_set_field(GOOD_ROWS[0], "tank", "lox")]).replace(b"lox", "l\xf6x".encode("latin-1")),
        "extra column": _csv([r + ",1" for r in GOOD_ROWS], CSV_HEADER + ",extra"),
        "short row": _csv([*GOOD_ROWS[:5], ",".join(GOOD_ROWS[5].split(",")[:5])]),
        "long row": _csv([*GOOD_ROWS[:5], GOOD_ROWS[5] + ",9,9"]),
        "duplicate row": _csv([*GOOD_ROWS, GOOD_ROWS[rng.randrange(len(GOOD_ROWS))]]),
        "mixed units": _csv([*GOOD_ROWS[:-1], _set_field(GOOD_ROWS[-1], "output_unit", _other_unit(GOOD_ROWS[-1]))]),
        "unknown motion": _csv([_set_field(r, "motion", "heave") for r in GOOD_ROWS]),
        "all-zero channel": _csv([_set_field(r, "output_amplitude", "0") for r in GOOD_ROWS]),
        "unit kN": _csv([_set_field(r, "output_unit", "kN") for r in GOOD_ROWS]),
        "amplitude 1e308": _csv([_set_field(r, "output_amplitude", "1e308") for r in GOOD_ROWS]),
        "amplitude 1e-300": _csv([_set_field(r, "output_amplitude", "2.3e-300") for r in GOOD_ROWS]),
        "semicolons": _csv([r.replace(",", ";") for r in GOOD_ROWS], CSV_HEADER.replace(",", ";")),
    }
    for column in COLUMNS:
        index = COLUMNS.index(column)
        rows = [",".join(c for k, c in enumerate(r.split(",")) if k != index) for r in GOOD_ROWS]
        bodies[f"no column {column}"] = _csv(rows, ",".join(c for c in COLUMNS if c != column))
    numeric = ("input_amplitude_deg", "omega_rad_s", "output_amplitude", "output_phase_deg")
    for field in numeric:
        for value in ("nan", "inf", "-inf", "abc", ""):
            row = rng.randrange(len(GOOD_ROWS))
            bodies[f"{field} = {value!r}"] = _csv(
                [_set_field(r, field, value) if k == row else r for k, r in enumerate(GOOD_ROWS)]
            )
    out_of_range = [
        ("omega_rad_s", "-1.57"), ("omega_rad_s", "0"), ("input_amplitude_deg", "0"),
        ("input_amplitude_deg", "120"), ("output_amplitude", "-5"), ("output_phase_deg", "720"),
    ]  # fmt: skip
    for field, value in out_of_range:
        bodies[f"{field} = {value}"] = _csv([_set_field(GOOD_ROWS[0], field, value), *GOOD_ROWS[1:]])
    cases = []
    for name, body in bodies.items():
        cases.append(
            Case(
                f"csv {name}: fit",
                {"data.csv": body},
                ["fit", "--all", "--data", "{dir}/data.csv", "--out-dir", "{dir}/out"],
            )
        )
        cases.append(Case(f"csv {name}: table", {"data.csv": body}, ["table", "--data", "{dir}/data.csv"]))
    good = {"data.csv": _csv(GOOD_ROWS)}
    fit = ["fit", "--data", "{dir}/data.csv", "--out-dir", "{dir}/out"]
    cases += [
        Case("unknown channel", good, [*fit, "--tank", "lox", "--channel", "Foo"]),
        Case("unknown tank", good, [*fit, "--tank", "lh2", "--channel", "Fsz"]),
        Case(
            "too few points",
            {"data.csv": _csv([r for r in GOOD_ROWS if ",2.09," in r])},
            [*fit, "--tank", "lox", "--channel", "Fsz", "--num-order", "3", "--den-order", "3"],
        ),
        Case("delay 1e300", good, [*fit, "--tank", "lox", "--channel", "Fsz", "--delay", "1e300"]),
        Case(
            "max delay 1e12",
            good,
            [
                *fit,
                "--tank",
                "lox",
                "--channel",
                "Fsx",
                "--num-order",
                "1",
                "--den-order",
                "2",
                "--delay",
                "auto",
                "--max-delay",
                "1e12",
            ],
        ),
        Case(
            "conflicting weights",
            {**good, "w.csv": b"omega_rad_s,weight\n1.57,1\n1.57,2\n"},
            [
                *fit,
                "--tank",
                "lox",
                "--channel",
                "Fsz",
                "--poles",
                "independent",
                "--weighting",
                "user",
                "--weights",
                "{dir}/w.csv",
            ],
        ),
        Case("missing data file", {}, [*fit, "--all"]),
    ]
    return cases


def _model_cases(rng: random.Random) -> list[Case]:
    """Model JSON files, through ``export`` and ``sample``."""

    def mutated(change: Callable[[dict], None]) -> bytes:
        model = json.loads(json.dumps(GOOD_MODEL))
        change(model)
        return json.dumps(model).encode()

    text = json.dumps(GOOD_MODEL)
    bodies: dict[str, bytes] = {
        "empty": b"",
        "truncated": text[: rng.randrange(10, len(text) - 10)].encode(),
        "a list": b"[]",
        "null": b"null",
        "binary": bytes(rng.randrange(256) for _ in range(300)),
        "latin-1": text.replace('"lox"', '"l\xf6x"').encode("latin-1"),
        "nested 1e5 deep": b"[" * 100_000 + b"]" * 100_000,
        "object nested 1e5 deep": b'{"a":' * 100_000 + b"1" + b"}" * 100_000,
        "NaN coefficient": text.replace('"num": [', '"num": [NaN, ', 1).encode(),
        "10^6 coefficients": mutated(lambda m: m.update(num=[1.0] * 1_000_000)),
        "coefficient 1e308": mutated(lambda m: m.update(num=[1e308, 1.0])),
        "delay 1e300": mutated(lambda m: m.update(delay_s=1e300)),
        "negative delay": mutated(lambda m: m.update(delay_s=-0.5)),
        "den not monic": mutated(lambda m: m.update(den=[2.0, *m["den"][1:]])),
        "den all zero": mutated(lambda m: m.update(den=[0.0, 0.0])),
        "num a string": mutated(lambda m: m.update(num="1, 2")),
        "schema version 2": mutated(lambda m: m.update(schema_version=2)),
        "unknown field": mutated(lambda m: m.update(colour="blue")),
    }
    for field in ("num", "den", "delay_s", "metrics", "provenance", "tank", "channel", "input", "output"):
        bodies[f"no {field}"] = mutated(lambda m, f=field: m.pop(f))
    cases = []
    for name, body in bodies.items():
        cases.append(Case(f"model {name}: export", {"m.json": body}, ["export", "{dir}/m.json", "--format", "scipy"]))
        cases.append(Case(f"model {name}: sample", {"m.json": body}, ["sample", "{dir}/m.json", "--n", "3"]))
    cases += [
        Case("model is a folder", {"m.json/keep": b""}, ["export", "{dir}/m.json", "--format", "scipy"]),
        Case("model missing", {}, ["export", "{dir}/m.json", "--format", "scipy"]),
        Case("export unknown format", {"m.json": text.encode()}, ["export", "{dir}/m.json", "--format", "fortran"]),
    ]
    return cases


BAD_ROTATION = "[[1, 0, 0], [0, 2, 0], [0, 0, 1]]"


def _vehicle_cases() -> list[Case]:
    """Vehicle files, through ``resultant`` (with the shipped models)."""
    position = "position_m: [2.37, 0.0, 0.0]"
    assert position in GOOD_VEHICLE, "the example vehicle changed: update the corpus"
    bodies = {
        "empty": b"",
        "yaml syntax": b"name: [unclosed\n",
        "duplicate key": (GOOD_VEHICLE + "\nname: again\n").encode(),
        "NaN position": GOOD_VEHICLE.replace(position, "position_m: [.nan, 0.0, 0.0]").encode(),
        "inf position": GOOD_VEHICLE.replace(position, "position_m: [.inf, 0.0, 0.0]").encode(),
        "1e308 position": GOOD_VEHICLE.replace(position, "position_m: [1.0e308, 0.0, 0.0]").encode(),
        "two coordinates": GOOD_VEHICLE.replace(position, "position_m: [2.37, 0.0]").encode(),
        "binary": bytes(range(256)) * 3,
        "latin-1": GOOD_VEHICLE.replace("name:", "name: \xe9t\xe9 #").encode("latin-1"),
        "nested 1e5 deep": b"name: " + b"[" * 100_000 + b"]" * 100_000 + b"\n",
        "a list": b"- 1\n- 2\n",
        "unknown field": (GOOD_VEHICLE + "\ncolour: blue\n").encode(),
        "bad rotation": GOOD_VEHICLE.replace(position, f"{position}\n    rotation_to_body: {BAD_ROTATION}").encode(),
    }
    cases = [
        Case(f"vehicle {name}", {"v.yaml": body}, ["resultant", "--vehicle", "{dir}/v.yaml"])
        for name, body in bodies.items()
    ]
    cases.append(
        Case(
            "resultant bad axis",
            {"v.yaml": GOOD_VEHICLE.encode()},
            ["resultant", "--vehicle", "{dir}/v.yaml", "--axis", "yaw"],
        )
    )
    return cases


def _history_cases() -> list[Case]:
    """Histories through ``ingest``, and manifests through ``campaign``."""
    lines = GOOD_HISTORY.splitlines()
    ingest = [
        "ingest",
        "{dir}/h.csv",
        "--format",
        "csv",
        "--column",
        "Fz",
        "--tank",
        "lox",
        "--channel",
        "Fsz",
        "--omega-rad-s",
        "2.09",
        "--amplitude-deg",
        "10",
        "--unit",
        "N",
        "--out",
        "{dir}/out.csv",
    ]
    bodies = {
        "truncated": GOOD_HISTORY[: len(GOOD_HISTORY) // 2 + 5].encode(),
        "backwards time": ("\n".join([*lines[:50], lines[20], *lines[50:]]) + "\n").encode(),
        "a word": ("\n".join([*lines[:30], "1.0,oops,0", *lines[31:]]) + "\n").encode(),
        "two periods": ("\n".join(lines[:40]) + "\n").encode(),
        "no such column": GOOD_HISTORY.replace("time,Fz", "time,Fx", 1).encode(),
        "binary": bytes(range(256)) * 4,
    }
    cases = [Case(f"history {name}", {"h.csv": body}, ingest) for name, body in bodies.items()]
    good = {"h.csv": GOOD_HISTORY.encode()}
    for option, value in (
        ("--format", "fluent"),
        ("--omega-rad-s", "-1"),
        ("--amplitude-deg", "0"),
        ("--motion-unit", "grad"),
    ):
        argv = list(ingest)
        if option in argv:
            argv[argv.index(option) + 1] = value
        else:
            argv += [option, value]
        cases.append(Case(f"ingest {option} {value}", good, argv))
    header = "run,format,tank,motion,amplitude_deg,omega_rad_s,Fsz"
    manifests = {
        "missing run": f"{header}\nnothere.csv,csv,lox,pitch,10,2.09,Fz\n",
        "truncated run": f"{header}\nh.csv,csv,lox,pitch,10,2.09,Fz\n",
        "bad format": f"{header}\nh.csv,fluent,lox,pitch,10,2.09,Fz\n",
        "negative omega": f"{header}\nh.csv,csv,lox,pitch,10,-2.09,Fz\n",
        "nan amplitude": f"{header}\nh.csv,csv,lox,pitch,nan,2.09,Fz\n",
        "no channel": f"{header}\nh.csv,csv,lox,pitch,10,2.09,\n",
        "no run column": "format,tank,motion,amplitude_deg,omega_rad_s,Fsz\ncsv,lox,pitch,10,2.09,Fz\n",
        "empty": "",
        "twice": f"{header}\nh.csv,csv,lox,pitch,10,2.09,Fz\nh.csv,csv,lox,pitch,10,2.09,Fz\n",
        "no unit": f"{header}\nh.csv,csv,lox,pitch,10,2.09,Fz\n",
    }
    for name, manifest in manifests.items():
        history = bodies["truncated"] if name == "truncated run" else GOOD_HISTORY.encode()
        files = {"m.csv": manifest.encode(), "h.csv": history}
        cases.append(
            Case(f"manifest {name}", files, ["campaign", "{dir}/m.csv", "--out", "{dir}/out.csv", "--workers", "1"])
        )
    return cases


def _second_round_cases() -> list[Case]:
    """Issue #24's classes, in variants of their own: a key given twice, absurd poles, names that
    share a file, frequencies at the edge of float, manifest fields out of range, vehicle keys."""
    model = json.dumps(GOOD_MODEL, indent=1)
    twice = model.replace('"tank": "lox"', '"tank": "lox", "tank": "kerosene"', 1)
    assert twice != model, "the model's tank field changed: update the corpus"
    on_axis = json.dumps(dict(GOOD_MODEL, num=[4.0], den=[1.0, 0.0, 1.57**2], parallel_form=None))
    models = {"tank given twice": twice.encode(), "undamped pole at 1.57 rad/s": on_axis.encode()}
    cases = [
        Case(f"model {name}: {command}", {"m.json": body}, [command, "{dir}/m.json", *extra])
        for name, body in models.items()
        for command, extra in (("export", ["--format", "control"]), ("sample", ["--n", "3"]))
    ]
    fit_all = ["fit", "--all", "--data", "{dir}/data.csv", "--out-dir", "{dir}/out"]
    for value in ("1e-320", "4e6"):  # a subnormal ω, and one past the stated range
        body = _csv([_set_field(GOOD_ROWS[0], "omega_rad_s", value), *GOOD_ROWS[1:]])
        cases.append(Case(f"csv omega_rad_s = {value}: fit", {"data.csv": body}, fit_all))
    # "fwd" + "lox_Fsz" and "fwd_lox" + "Fsz" both make fwd_lox_Fsz.json
    rows = [_set_field(_set_field(r, "tank", "fwd"), "channel", "lox_" + r.split(",")[4]) for r in GOOD_ROWS]
    rows += [_set_field(r, "tank", "fwd_lox") for r in GOOD_ROWS]
    cases.append(Case("csv two channels, one file name: fit", {"data.csv": _csv(rows)}, fit_all))
    header = "run,format,tank,motion,amplitude_deg,omega_rad_s,time_origin_s,transient_s,Fsz"
    manifests = {
        "omega 1e300": "h.csv,csv,lox,pitch,10,1e300,0,,Fz",
        "time origin inf": "h.csv,csv,lox,pitch,10,2.09,inf,,Fz",
        "time origin 1e12": "h.csv,csv,lox,pitch,10,2.09,1e12,,Fz",
        "transient nan": "h.csv,csv,lox,pitch,10,2.09,0,nan,Fz",
        "motion surge": "h.csv,csv,lox,surge,10,2.09,0,,Fz",
    }
    for name, line in manifests.items():
        files = {"m.csv": f"{header}\n{line}\n".encode(), "h.csv": GOOD_HISTORY.encode()}
        campaign = ["campaign", "{dir}/m.csv", "--out", "{dir}/out.csv", "--workers", "1"]
        cases.append(Case(f"manifest {name}", files, campaign))
    mass = "propellant_mass_kg: 500"
    assert mass in GOOD_VEHICLE, "the example vehicle changed: update the corpus"
    vehicles = {
        "a mapping as a key": GOOD_VEHICLE + "\n? {a: 1}\n: 2\n",
        "mass -inf": GOOD_VEHICLE.replace(mass, "propellant_mass_kg: -.inf"),
        "mass nan": GOOD_VEHICLE.replace(mass, "propellant_mass_kg: .nan"),
    }
    for name, body in vehicles.items():
        cases.append(Case(f"vehicle {name}", {"v.yaml": body.encode()}, ["resultant", "--vehicle", "{dir}/v.yaml"]))
    return cases


def _third_round_cases() -> list[Case]:
    """Issue #24's classes in further variants: stored metrics that no longer describe the
    coefficients (a model edited after its fit: its poles moved, its gain ×3), and a subnormal
    input amplitude."""
    shipped = {f"models/{p.name}": p.read_bytes() for p in sorted((ROOT / "fitted_models").glob("*.json"))}
    edited = {
        "gain ×3": dict(GOOD_MODEL, num=[3 * c for c in GOOD_MODEL["num"]], parallel_form=None),
        "poles moved": dict(GOOD_MODEL, den=[c * 1.5**k for k, c in enumerate(GOOD_MODEL["den"])], parallel_form=None),
    }
    table = ["table", "--models", "{dir}/models"]
    cases = []
    for name, body in edited.items():
        files = {**shipped, "models/lox_Msy.json": json.dumps(body).encode()}
        cases.append(Case(f"model edited after its fit ({name}): table", files, table))
    fit_all = ["fit", "--all", "--data", "{dir}/data.csv", "--out-dir", "{dir}/out"]
    body = _csv([_set_field(GOOD_ROWS[1], "input_amplitude_deg", "5e-324"), *GOOD_ROWS[2:]])
    cases.append(Case("csv input_amplitude_deg = 5e-324: fit", {"data.csv": body}, fit_all))
    return cases


def corpus() -> list[Case]:
    rng = random.Random(SEED)
    rounds = [*_second_round_cases(), *_third_round_cases()]
    return [*_csv_cases(rng), *_model_cases(rng), *_vehicle_cases(), *_history_cases(), *rounds]


CORPUS = corpus()


def test_the_corpus_is_large_enough() -> None:
    assert len(CORPUS) >= 100
    assert len({case.name for case in CORPUS}) == len(CORPUS)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _invoke(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[object, str]:
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    saved = sys.argv
    sys.argv = ["ident", *argv]
    try:
        run()
        code: object = 0
    except SystemExit as stop:
        code = stop.code
    finally:
        sys.argv = saved
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("case", CORPUS, ids=[case.name for case in CORPUS])
def test_hostile_input_gets_one_error_line_and_changes_nothing(
    case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(ROOT)  # the commands' defaults (fitted_models/, cfd_data/) are the shipped ones
    for name, body in case.files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(body)
    before = _snapshot(tmp_path)
    code, stderr = _invoke([arg.replace("{dir}", str(tmp_path)) for arg in case.argv], capsys)
    assert code not in (0, None), f"accepted: {stderr}"
    assert "Traceback" not in stderr
    errors = [line for line in stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, stderr
    assert _snapshot(tmp_path) == before, "a file was changed or left behind"


# --- what cannot be refused is warned about ------------------------------------------------------


def _warning_cases() -> list[tuple[Case, str]]:
    """Input that may be real but reads as a mistake (issue #24, point 4): the command runs, and
    one warning names it."""
    phases, amplitudes = [], []
    for row in [r for r in GOOD_ROWS if r.split(",")[COLUMNS.index("channel")] == "Fsz"]:  # one warning each
        phase = float(row.split(",")[COLUMNS.index("output_phase_deg")])
        phases.append(_set_field(row, "output_phase_deg", repr(round(float(np.radians(phase % 360.0)), 4))))
        amplitude = float(row.split(",")[COLUMNS.index("input_amplitude_deg")])
        amplitudes.append(_set_field(row, "input_amplitude_deg", repr(round(float(np.radians(amplitude)), 5))))
    fit = ["fit", "--tank", "lox", "--channel", "Fsz", "--poles", "independent", "--data", "{dir}/data.csv"]
    fit += ["--out-dir", "{dir}/out"]
    lines = GOOD_HISTORY.splitlines()
    stepped = [lines[0]]
    for line in lines[1:]:  # the signal ×500 from the middle of the run on: another quantity or unit
        t, value, theta = line.split(",")
        late = float(t) > float(lines[-1].split(",")[0]) / 2
        stepped.append(f"{t},{float(value) * 500 if late else value},{theta}")
    ingest = ["ingest", "{dir}/h.csv", "--format", "csv", "--column", "Fz", "--tank", "lox", "--channel", "Fsz"]
    ingest += ["--omega-rad-s", "2.09", "--motion-column", "theta_deg", "--unit", "N", "--out", "{dir}/out.csv"]
    return [
        (Case("phases in radians over a full turn", {"data.csv": _csv(phases)}, fit), "0…2π"),
        (Case("amplitudes in radians", {"data.csv": _csv(amplitudes)}, fit), "are they radians?"),
        (Case("a signal that steps ×500", {"h.csv": ("\n".join(stepped) + "\n").encode()}, ingest), "level steps"),
    ]


WARNING_CASES = _warning_cases()


@pytest.mark.parametrize(("case", "needle"), WARNING_CASES, ids=[case.name for case, _ in WARNING_CASES])
def test_what_reads_as_a_mistake_runs_with_one_warning_naming_it(
    case: Case, needle: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(ROOT)
    for name, body in case.files.items():
        (tmp_path / name).write_bytes(body)
    code, stderr = _invoke([arg.replace("{dir}", str(tmp_path)) for arg in case.argv], capsys)
    assert code in (0, None), stderr
    assert "Traceback" not in stderr
    named = [line for line in stderr.splitlines() if line.lstrip().startswith("warning: ") and needle in line]
    assert len(named) == 1, stderr


# --- the cache as hostile input ------------------------------------------------------------------

#: Ways to spoil a cache entry beyond tests/test_cache.py's (cut, emptied, edited, unsigned,
#: symlink, FIFO): each is a miss, the value is recomputed, and nothing planted is served or
#: written through.
CACHE_POISONS = (
    "another key's signed entry",
    "a folder",
    "bytes that are not UTF-8",
    "larger than an entry may be",
    "a CRLF header",
    "a hard link to another file",
)


@pytest.mark.parametrize("poison", CACHE_POISONS)
def test_a_cache_entry_spoiled_another_way_is_recomputed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, poison: str
) -> None:
    from ident import _cache

    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    for key in ("mine", "theirs"):
        _cache.cached_text("fit", [key], lambda key=key: f'{{"num": "{key}"}}')
    mine, theirs = (p for key in ("mine", "theirs") for p in (tmp_path / _cache.OWN_FOLDER / "fit").iterdir()
                    if _cache._read_entry(p) == f"{{\"num\": \"{key}\"}}")  # fmt: skip
    signed = mine.read_bytes()
    other = tmp_path / "other.txt"
    other.write_text("PLANTED another file")
    mine.unlink()
    if poison == "another key's signed entry":
        mine.write_bytes(theirs.read_bytes())
    elif poison == "a folder":
        mine.mkdir()
    elif poison == "bytes that are not UTF-8":
        mine.write_bytes(signed[:30] + b"\xff\xfePLANTED" + signed[30:])
    elif poison == "larger than an entry may be":
        mine.write_bytes(signed)
        with open(mine, "r+b") as handle:
            handle.truncate(_cache.MAX_ENTRY_BYTES + 1)  # sparse: costs no disk
    elif poison == "a CRLF header":
        mine.write_bytes(signed.replace(b"\n", b"\r\n", 1))
    else:
        os.link(other, mine)
    served = _cache.cached_text("fit", ["mine"], lambda: '{"num": "recomputed"}')
    assert served == '{"num": "recomputed"}'
    assert other.read_text() == "PLANTED another file"  # never written through
    if poison != "a folder":  # a folder in its place is left; the value is computed each time
        assert _cache._read_entry(mine) == served


# --- property tests -----------------------------------------------------------------------------

NAMES = st.text(min_size=1, max_size=12).filter(lambda s: s.strip() == s and s.strip() != "")
ROWS = st.fixed_dictionaries(
    {
        "tank": NAMES,
        "motion": st.sampled_from(["pitch", "roll", "yaw"]),
        "input_amplitude_deg": st.floats(0.01, 90),
        "omega_rad_s": st.floats(1e-3, 1e3),
        "channel": NAMES,
        "output_amplitude": st.just(0.0) | st.floats(1e-100, 1e9),
        "output_phase_deg": st.floats(-360, 360),
        "output_unit": st.sampled_from(["N", "N*m"]),
        "source_table": NAMES,
    }
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(ROWS, min_size=1, max_size=6, unique_by=lambda r: (r["tank"], r["channel"])))
def test_csv_written_by_ident_reads_back_the_same_whatever_the_names(rows: list[dict], tmp_path: Path) -> None:
    """Commas, quotes, line breaks and any Unicode in names survive the round trip, numbers bit for bit."""
    import pandas as pd

    rows = [r for r in rows if r["output_amplitude"] > 0]
    if not rows:
        return
    path = tmp_path / "h.csv"
    path.write_text(harmonic_csv_text(pd.DataFrame(rows, columns=list(COLUMNS))), encoding="utf-8")
    loaded = load_harmonic_csv(path)
    assert loaded.to_dict("records") == rows


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=st.binary(max_size=400) | st.text(max_size=400).map(str.encode))
def test_the_csv_reader_accepts_or_names_the_fault_never_crashes(body: bytes, tmp_path: Path) -> None:
    path = tmp_path / "h.csv"
    path.write_bytes(_csv(GOOD_ROWS[:2]) + body)
    try:
        table = load_harmonic_csv(path)
    except DataError as exc:
        assert str(exc).startswith(str(path))
    else:
        assert list(table.columns) == list(COLUMNS) and len(table) >= 2


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


@settings(max_examples=200, deadline=None)
@given(
    value=JSON_VALUES,
    field=st.sampled_from(["num", "den", "delay_s", "metrics", "fit", "tank", "input", "provenance", "group"]),
)
def test_the_json_loader_accepts_or_names_the_field_never_crashes(value: object, field: str) -> None:
    document = dict(GOOD_MODEL, **{field: value})
    try:
        parse_model(document, "m.json")
    except SchemaError as exc:
        assert str(exc).startswith("m.json")


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, len(json.dumps(GOOD_MODEL)) - 1))
def test_a_model_file_cut_anywhere_is_a_schema_error(cut: int, tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    path.write_text(json.dumps(GOOD_MODEL)[:cut])
    with pytest.raises(SchemaError, match=r"m\.json"):
        load_model(path)


def test_a_bug_is_one_error_line_too_and_its_traceback_is_there_on_request(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import ident.comparison

    def broken(*_args: object, **_kwargs: object) -> None:
        raise ZeroDivisionError("a bug\nover two lines")

    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(ident.comparison, "table2_comparison", broken)
    code, stderr = _invoke(["table"], capsys)
    assert code == 70 and stderr.splitlines() == [
        "error: internal error (ZeroDivisionError: a bug over two lines); rerun with IDENT_DEBUG=1 for the "
        "traceback and please report it"
    ]
    monkeypatch.setenv("IDENT_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        _invoke(["table"], capsys)
