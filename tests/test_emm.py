"""The equivalent mechanical model: the paper's propellant masses from the loads alone, stable
estimates, known systems recovered, a state space that is the JSON, and a closed loop."""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from ident.cli.main import app
from ident.data.synthetic import simulate_harmonic
from ident.fit.engine import engine
from ident.fit.settings import FitSettings, ModelKind
from ident.models import load_model
from ident.models.document import EmmBlock
from ident.models.mechanical import MechanicalModel, SloshMode
from ident.source import DataSource

from .conftest import ROOT

runner = CliRunner()
EMM = FitSettings(kind=ModelKind.EMM)
#: The propellant the paper's text states (Section 2.2): 500 kg of LOX and 100 kg of kerosene.
PAPER_MASS_KG = {"lox": 500.0, "kerosene": 100.0}


def _emm(source: DataSource, tank: str, motion: str) -> EmmBlock:
    documents = engine(ModelKind.EMM).fit_unit(source, tank, motion, EMM)
    return documents[0].emm


def _without(source: DataSource, tank: str, motion: str, omega: float) -> DataSource:
    table = source.table
    keep = ~((table["tank"] == tank) & (table["motion"] == motion) & np.isclose(table["omega_rad_s"], omega))
    return DataSource(f"{source.path} without {omega}", source.sha256, table[keep].reset_index(drop=True))


@pytest.mark.parametrize("tank", ["lox", "kerosene"])
def test_the_pitch_emm_weighs_the_propellant_the_paper_states(shipped_source: DataSource, tank: str) -> None:
    """Never told the masses, the pitch EMM finds them within 10 % of the paper's 500 and 100 kg,
    and no parameter of it sits on a search bound."""
    block = _emm(shipped_source, tank, "pitch")
    (mode,) = block.modes
    assert mode.mass_kg.value == pytest.approx(PAPER_MASS_KG[tank], rel=0.10)
    assert block.physical and not block.problems


@pytest.mark.parametrize("tank", ["lox", "kerosene"])
def test_the_slosh_mass_moves_at_most_15_percent_when_a_frequency_is_dropped(
    shipped_source: DataSource, tank: str
) -> None:
    full = _emm(shipped_source, tank, "pitch").modes[0].mass_kg.value
    frequencies = sorted(set(shipped_source.rows(tank, "Fsx")["omega_rad_s"]))
    for omega in frequencies[1:-1]:
        reduced = _emm(_without(shipped_source, tank, "pitch", omega), tank, "pitch").modes[0].mass_kg.value
        assert reduced == pytest.approx(full, rel=0.15), omega


PITCH_TRUTH = MechanicalModel(
    "pitch",
    (SloshMode(500.0, 1.7, 0.35, 1.1, {"Msy": 0.8}),),
    {"Fsx": {2: -470.0}, "Fsz": {2: 1186.0, 0: -717.0}, "Msy": {2: 800.0, 0: -4800.0}},
)
ROLL_TRUTH = MechanicalModel(
    "roll",
    (SloshMode(60.0, 4.0, 0.08, 0.2, {"Msx": 0.65, "Msz": -1.2}),),
    {"Fsy": {2: 5.0}, "Msx": {2: -1.0, 0: 300.0}, "Msz": {2: -15.0, 0: -190.0}},
)
OMEGA = {"pitch": [1.05, 1.26, 1.57, 2.09, 2.51, 3.14], "roll": [2.0, 3.0, 3.6, 4.2, 5.0, 6.3]}
AMPLITUDES = {"pitch": [5.0, 10.0, 20.0], "roll": [10.0, 20.0, 30.0]}


def _simulated(truth: MechanicalModel, seed: int) -> DataSource:
    """6 frequencies × 3 amplitudes of every channel, 1 % noise in gain and 0.5° in phase."""
    frames = [
        simulate_harmonic(
            truth.transfer_function(channel),
            OMEGA[truth.motion],
            AMPLITUDES[truth.motion],
            tank="sim",
            channel=channel,
            motion=truth.motion,
            output_unit="N" if channel.startswith("F") else "N*m",
            magnitude_noise=0.01,
            phase_noise_deg=0.5,
            seed=seed + k,
        )
        for k, channel in enumerate(truth.channels)
    ]
    return DataSource("simulated", "0" * 64, pd.concat(frames, ignore_index=True))


@pytest.mark.parametrize("truth", [PITCH_TRUTH, ROLL_TRUTH], ids=["pitch", "roll"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_known_spring_mass_system_is_recovered(truth: MechanicalModel, seed: int) -> None:
    """The issue's tolerances: the mass within 5 %, ωn within 2 %, ζ within 15 %."""
    (mode,) = _emm(_simulated(truth, 10 * seed), "sim", truth.motion).modes
    (true,) = truth.modes
    assert mode.mass_kg.value == pytest.approx(true.mass_kg, rel=0.05)
    assert mode.omega_n_rad_s.value == pytest.approx(true.omega_n, rel=0.02)
    assert mode.zeta.value == pytest.approx(true.zeta, rel=0.15)


def test_the_model_equations_are_the_physics_written_out() -> None:
    """The pitch Fsx and Msy of one mode, by hand from the table of ident.models.mechanical (rigid
    {2: −A} is −A s²)."""
    s = 1j * np.array([0.5, 1.7, 4.0])
    (mode,) = PITCH_TRUTH.modes
    drive = (1.1 * s**2 + 9.80665) / (s**2 + 2 * 0.35 * 1.7 * s + 1.7**2)
    assert np.allclose(PITCH_TRUTH.freqresp("Fsx", s.imag), -470.0 * s**2 + 500.0 * s**2 * drive, rtol=1e-13)
    msy = 800.0 * s**2 - 4800.0 + 500.0 * (0.8 * s**2 + 9.80665) * drive
    assert np.allclose(PITCH_TRUTH.freqresp("Msy", s.imag), msy, rtol=1e-13)
    assert mode.spring_n_per_m == pytest.approx(500.0 * 1.7**2)
    assert mode.damping_n_s_per_m == pytest.approx(2 * 0.35 * 500.0 * 1.7)


@pytest.mark.parametrize("tank,motion", [("lox", "pitch"), ("kerosene", "roll")])
def test_the_state_space_is_the_json_transfer_functions(shipped_source: DataSource, tank: str, motion: str) -> None:
    """to_control() against each channel's num/den, over the data band and a decade around it."""
    documents = engine(ModelKind.EMM).fit_unit(shipped_source, tank, motion, EMM)
    system = documents[0].emm.to_control()
    omega = np.geomspace(0.1 * 1.05, 10 * 6.28, 200)
    response = system(1j * omega)  # (outputs, inputs, frequencies)
    for row, document in enumerate(documents):
        assert system.output_labels[row] == f"{tank}_{document.channel}"
        state_space = response[row, 0] + 1j * omega * response[row, 1] + (1j * omega) ** 2 * response[row, 2]
        json_tf = np.polyval(document.num, 1j * omega) / np.polyval(document.den, 1j * omega)
        assert np.max(np.abs(state_space - json_tf) / np.abs(json_tf)) < 1e-9, document.channel


def test_the_tank_closes_a_loop_with_a_rigid_airframe_through_interconnect(shipped_source: DataSource) -> None:
    """I θ̈ = −Kp θ − Kd θ̇ + Msy(θ): the closed-loop poles from control.interconnect against the
    roots of (I s² + Kd s + Kp) D(s) − N(s), the single mode written out by hand."""
    documents = engine(ModelKind.EMM).fit_unit(shipped_source, "lox", "pitch", EMM)
    msy = next(d for d in documents if d.channel == "Msy")
    inertia, kp, kd = 2.0e4, 8.0e4, 3.0e4
    added = msy.emm.acceleration_feedthrough()["Msy"]  # the propellant's inertia, moved to the airframe
    airframe = control.ss(
        [[0, 1], [0, 0]],
        [[0], [1 / (inertia - added)]],
        [[1, 0], [0, 1], [0, 0]],
        [[0], [0], [1 / (inertia - added)]],
        inputs=["M"],
        outputs=["theta", "theta_dot", "theta_ddot"],
        name="airframe",
    )
    pd_loop = control.ss([], [], [], [[-kp, -kd]], inputs=["theta", "theta_dot"], outputs=["Mc"], name="pd")
    total = control.summing_junction(inputs=["Mc", "lox_Msy", "Md"], output="M", name="sum")
    tank = msy.emm.to_control(acceleration_feedthrough=False)
    closed = control.interconnect(
        [airframe, pd_loop, total, tank], inplist=["Md"], outlist=["theta"], check_unused=False
    )
    (mode,) = msy.emm.modes
    w, z = mode.omega_n_rad_s.value, mode.zeta.value
    by_hand = np.polysub(np.polymul([inertia, kd, kp], [1.0, 2 * z * w, w**2]), msy.num)
    assert np.allclose(np.sort_complex(closed.poles()), np.sort_complex(np.roots(by_hand)), rtol=1e-9)


def test_fit_writes_emm_documents_and_the_schema_is_published(tmp_path: Path) -> None:
    result = runner.invoke(
        app,
        ["fit", "--tank", "kerosene", "--motion", "pitch", "--model", "emm", "--data",
         str(ROOT / "cfd_data" / "appendix_b.csv"), "--out-dir", str(tmp_path)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "slosh mode 1: m 107" in result.output
    document = load_model(tmp_path / "kerosene_Msy.json")
    assert document.kind == "emm" and document.emm.motion == "pitch"
    assert document.emm.modes[0].spring_n_per_m.stderr > 0
    schema = runner.invoke(app, ["schema", "--kind", "emm"])
    assert schema.exit_code == 0 and "mass_kg" in json.loads(schema.output)["$defs"]["EmmMode"]["properties"]


def test_emm_settings_refuse_what_a_mechanical_model_has_not() -> None:
    from ident.errors import ModelSpecError

    with pytest.raises(ModelSpecError, match="no delay"):
        FitSettings(kind="emm", delay=0.3)
    with pytest.raises(ModelSpecError, match="needs kind emm"):
        FitSettings(slosh_modes=2)
    result = runner.invoke(app, ["fit", "--tank", "lox", "--motion", "pitch", "--model", "emm", "--delay", "0.5"])
    assert result.exit_code != 0 and "no delay" in result.output


EMM_MODELS = ROOT / "fitted_models" / "emm"
VEHICLE = ROOT / "cfd_data" / "example_vehicle.yaml"
DATA = ROOT / "cfd_data" / "appendix_b.csv"


def test_resultant_fsc_export_and_report_take_the_shipped_emm_models(tmp_path: Path) -> None:
    common = ["--data", str(DATA), "--models", str(EMM_MODELS)]
    resultant = runner.invoke(app, ["resultant", "--vehicle", str(VEHICLE), *common])
    assert resultant.exit_code == 0 and "G_Ms about the CG" in resultant.output, resultant.output
    fsc = runner.invoke(
        app,
        [
            "fsc",
            "--resultant",
            "pitch",
            "--vehicle",
            str(VEHICLE),
            "--band",
            "1.5:3",
            *common,
            "--out-dir",
            str(tmp_path),
        ],
    )
    assert fsc.exit_code == 0 and (tmp_path / "vehicle_G_Ms.json").exists(), fsc.output
    exported = runner.invoke(app, ["export", str(EMM_MODELS / "lox_Msy.json"), "--format", "statespace"])
    assert exported.exit_code == 0, exported.output
    realisation = json.loads(exported.output)
    a, b, c, d = (np.array(realisation[k], dtype=float) for k in ("A", "B", "C", "D"))
    s = 1j * np.array([1.0, 2.0, 5.0])
    response = np.array([(c @ np.linalg.solve(si * np.eye(a.shape[0]) - a, b)).item() + d.item() for si in s])
    response += sum(g * s ** (k + 1) for k, g in enumerate(realisation["input_derivative_gains"]))
    assert np.allclose(response, load_model(EMM_MODELS / "lox_Msy.json").freqresp(s.imag), rtol=1e-9)
    report = runner.invoke(app, ["report", *common, "--out", str(tmp_path / "report")])
    assert report.exit_code == 0, report.output
    assert "Equivalent mechanical models" in (tmp_path / "report" / "index.html").read_text()


def test_the_classical_formulas_meet_their_textbook_limits() -> None:
    """Shallow water: ω → π√(g h)/a and m₁/M → 8/π²; deep: ω² → πg/a; the upright cylinder's
    deep limit ω² → ξ₁ g/R; a horizontal cylinder's and a sphere's fill heights hold the
    propellant's volume; a shallow sphere's mode is g/R."""
    from ident.models.tanks import TankSpec, classical_first_mode

    def box(height: float) -> TankSpec:
        return TankSpec(geometry="box", propellant_mass_kg=1000.0 * 4.0 * height, density_kg_m3=1000.0,
                        length_m=2.0, width_m=2.0)  # fmt: skip

    shallow = classical_first_mode(box(1e-3), "pitch")
    assert shallow.omega_rad_s == pytest.approx(np.pi * np.sqrt(9.80665 * 1e-3) / 2.0, rel=1e-5)
    assert shallow.slosh_mass_kg / 4.0 == pytest.approx(8 / np.pi**2, rel=1e-5)
    assert classical_first_mode(box(20.0), "roll").omega_rad_s ** 2 == pytest.approx(np.pi * 9.80665 / 2.0)
    upright = TankSpec(
        geometry="vertical_cylinder", propellant_mass_kg=1e6 * np.pi, density_kg_m3=1000.0, diameter_m=2.0
    )
    assert classical_first_mode(upright, "pitch").omega_rad_s ** 2 == pytest.approx(1.8412 * 9.80665, rel=1e-6)
    lying = TankSpec(geometry="horizontal_cylinder", propellant_mass_kg=500.0, density_kg_m3=1141.0,
                     diameter_m=1.4, length_m=3.0)  # fmt: skip
    h, r = lying.fill_height_m(), 0.7
    segment = r**2 * np.arccos((r - h) / r) - (r - h) * np.sqrt(2 * r * h - h**2)
    assert segment * 3.0 == pytest.approx(500.0 / 1141.0, rel=1e-9)
    assert classical_first_mode(lying, "roll").omega_rad_s == pytest.approx(np.sqrt(9.80665 / r))
    # a sphere half full holds h = R; shallow, its liquid is a pendulum of radius R, deep no closed form
    half = TankSpec(geometry="sphere", propellant_mass_kg=2 / 3 * np.pi * 1000.0, density_kg_m3=1000.0, diameter_m=2.0)
    assert half.fill_height_m() == pytest.approx(1.0, rel=1e-9) and classical_first_mode(half, "pitch") is None
    puddle = TankSpec(geometry="sphere", propellant_mass_kg=100.0, density_kg_m3=1000.0, diameter_m=2.0)
    h = puddle.fill_height_m()
    assert np.pi * h**2 * (3 - h) / 3 == pytest.approx(0.1, rel=1e-9)
    mode = classical_first_mode(puddle, "roll")
    assert mode.omega_rad_s == pytest.approx(np.sqrt(9.80665)) and mode.slosh_mass_kg == 100.0


def test_the_tank_file_checks_the_fit_and_a_bad_one_is_refused(shipped_source: DataSource, tmp_path: Path) -> None:
    """With the paper's tanks: the roll frequencies are those of the shallow horizontal cylinder
    (g/R, within 5 %), the pitch ones are not (baffles): flagged, not forced."""
    from ident.models.tanks import load_tanks

    settings = FitSettings(kind=ModelKind.EMM, tanks=load_tanks(ROOT / "cfd_data" / "tanks.yaml"))
    for tank, radius in (("lox", 0.7), ("kerosene", 0.6)):
        roll = engine(ModelKind.EMM).fit_unit(shipped_source, tank, "roll", settings)[0].emm
        frequency = next(c for c in roll.checks if c.quantity == "omega_n_rad_s[0]")
        assert frequency.expected == pytest.approx(np.sqrt(9.80665 / radius), rel=1e-6)
        assert frequency.ratio == pytest.approx(1.0, abs=0.05) and not frequency.flagged
        pitch = engine(ModelKind.EMM).fit_unit(shipped_source, tank, "pitch", settings)[0].emm
        assert next(c for c in pitch.checks if c.quantity == "omega_n_rad_s[0]").flagged
    bad = tmp_path / "tanks.yaml"
    bad.write_text(
        "tanks:\n  lox:\n    geometry: horizontal_cylinder\n    propellant_mass_kg: 500\n    density_kg_m3: 1141\n"
    )
    result = runner.invoke(app, ["fit", "--tank", "lox", "--motion", "pitch", "--model", "emm", "--tanks", str(bad),
                                 "--out-dir", str(tmp_path / "out")])  # fmt: skip
    assert result.exit_code != 0 and str(bad) in result.output and "diameter_m" in result.output
    assert result.output.count("\n") == 1 and not (tmp_path / "out").exists()


def test_two_slosh_modes_are_fitted_where_they_are_propellant_and_refused_where_they_cancel(
    shipped_source: DataSource, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A known two-mode system (400 kg at 1.5 rad/s, 100 kg at 3 rad/s, 10 frequencies) is
    recovered; on the shipped LOX pitch data the 2-mode optimum has masses of opposite sign that
    cancel (−4 t and +5.8 t), and the fit is refused, saying why."""
    from ident.errors import ModelSpecError

    truth = MechanicalModel(
        "pitch",
        (SloshMode(400.0, 1.5, 0.2, 1.0, {"Msy": 0.8}), SloshMode(100.0, 3.0, 0.2, 0.6, {"Msy": 0.5})),
        PITCH_TRUTH.rigid,
    )
    monkeypatch.setitem(OMEGA, "pitch", list(np.geomspace(0.8, 5.0, 10)))
    two = FitSettings(kind=ModelKind.EMM, slosh_modes=2)
    modes = engine(ModelKind.EMM).fit_unit(_simulated(truth, 5), "sim", "pitch", two)[0].emm.modes
    for fitted, true in zip(modes, truth.modes, strict=True):
        assert fitted.mass_kg.value == pytest.approx(true.mass_kg, rel=0.10)
        assert fitted.omega_n_rad_s.value == pytest.approx(true.omega_n, rel=0.02)
    with pytest.raises(ModelSpecError, match=r"no physical fit with 2 slosh modes.*not positive"):
        engine(ModelKind.EMM).fit_unit(shipped_source, "lox", "pitch", two)


def test_the_pitch_emm_predicts_missing_runs_within_the_issues_targets(shipped_source: DataSource) -> None:
    """Over the four dynamic pitch channels (LOX and kerosene Fsx and Msy), every choice remade
    in each fold (ident validate): one missing interior frequency sums to at most 0.65, a
    missing adjacent pair to at most 1.0 (the shared default before the EMM: 0.64 and 1.43)."""
    from ident.holdout import validate

    pitch = shipped_source.table[shipped_source.table["motion"] == "pitch"].reset_index(drop=True)
    scored = validate(DataSource("pitch", shipped_source.sha256, pitch), ["emm"], ["loo", "pairs"]).errors["emm"]
    dynamic = ["lox/Fsx", "lox/Msy", "kerosene/Fsx", "kerosene/Msy"]
    assert sum(scored["loo"][c] for c in dynamic) <= 0.65
    assert sum(scored["pairs"][c] for c in dynamic) <= 1.0


def test_no_shipped_model_has_a_parameter_on_a_search_bound() -> None:
    """Every fitted model in fitted_models/ (the default, the independent fits, the mechanical
    models): no warning of a pole or parameter held by a bound of its search."""
    paths = sorted((ROOT / "fitted_models").glob("*.json")) + sorted((ROOT / "fitted_models").glob("*/*.json"))
    fitted = [load_model(p) for p in paths if p.parent.name != "paper"]
    assert len(fitted) == 36
    for document in fitted:
        notes = [*document.fit.warnings, *(document.emm.problems if document.emm else [])]
        assert not [n for n in notes if "bound" in n], (document.tank, document.channel, document.kind)


def test_the_mass_balance_follows_from_the_masses_and_the_rigid_terms(shipped_source: DataSource) -> None:
    """fixed = M − Σm; x̄ = B/M from Fsz's s² term; z̄ = A/M from Fsx's −A s² (by hand from the block)."""
    from ident.models.tanks import load_tanks

    settings = FitSettings(kind=ModelKind.EMM, tanks=load_tanks(ROOT / "cfd_data" / "tanks.yaml"))
    block = engine(ModelKind.EMM).fit_unit(shipped_source, "lox", "pitch", settings)[0].emm
    balance = block.mass_balance
    assert balance.fixed_mass_kg.value == pytest.approx(500.0 - block.modes[0].mass_kg.value, rel=1e-5)
    assert balance.fixed_mass_kg.stderr == pytest.approx(block.modes[0].mass_kg.stderr, rel=1e-5)
    assert balance.centroid_x_m.value == pytest.approx(block.rigid["Fsz"]["s^2"].value / 500.0, rel=1e-5)
    assert balance.centroid_depth_m.value == pytest.approx(-block.rigid["Fsx"]["s^2"].value / 500.0, rel=1e-5)


def test_a_tank_position_checks_the_total_mass_that_fsz_implies(shipped_source: DataSource) -> None:
    """Fsz = B s² + …, B = M x. At the x the example vehicle gives for LOX (2.37 m; itself derived
    from B and the paper's 500 kg, so this half is circular), B/x is the paper's 500 kg within
    the 25 % tolerance; at half that x the implied mass doubles, and the check is flagged."""
    from ident.models.tanks import TankFile, TankSpec, load_tanks

    shipped = load_tanks(ROOT / "cfd_data" / "tanks.yaml")
    assert all(spec.position_x_m is None for spec in shipped.tanks.values())  # the paper gives no position

    def total_mass_check(x: float):
        lox = shipped.tanks["lox"].model_copy(update={"position_x_m": x})
        settings = FitSettings(kind=ModelKind.EMM, tanks=TankFile(tanks={"lox": lox}))
        block = engine(ModelKind.EMM).fit_unit(shipped_source, "lox", "pitch", settings)[0].emm
        check = next(c for c in block.checks if c.quantity.startswith("total mass"))
        assert check.fitted == pytest.approx(block.rigid["Fsz"]["s^2"].value / x, rel=1e-5)  # both rounded
        return check

    placed = total_mass_check(2.37)
    assert placed.expected == 500.0 and placed.ratio == pytest.approx(1.0, abs=0.25) and not placed.flagged
    misplaced = total_mass_check(2.37 / 2)
    assert misplaced.ratio == pytest.approx(2 * placed.ratio, rel=1e-5) and misplaced.flagged
    with pytest.raises(ValueError, match="position_x_m"):
        TankSpec.model_validate({**shipped.tanks["lox"].model_dump(), "position_x_m": 0.0})


def test_the_pendulum_form_gives_the_spring_mass_loads() -> None:
    """The documented conversion, L = g/ωn² and a hinge damper c L², worked from the pendulum's
    own equations: one mass m at depth Z on a massless rod hinged L above it, P at the pivot.
    Its swing ψ about the hinge: m L² ψ̈ + c L² ψ̇ + m g L ψ = m L (Z θ̈ + g θ). The tank feels the
    rod's force at the hinge and the damper's torque; the frozen weight is taken out, as in the
    CFD. Forces and moments equal the spring–mass model's (A = m Z, J = m Z², K = 0)."""
    m, w, zeta, depth = 400.0, 1.6, 0.3, 0.9
    spring = MechanicalModel(
        "pitch", (SloshMode(m, w, zeta, depth, {"Msy": depth}),), {"Fsx": {2: -m * depth}, "Msy": {2: -m * depth**2}}
    )
    (mode,) = spring.modes
    g, length = 9.80665, mode.pendulum_length_m
    rotary = mode.damping_n_s_per_m * length**2
    omega = np.geomspace(0.2, 20.0, 25)
    s = 1j * omega  # θ = 1 rad at each ω
    psi = m * length * (depth * s**2 + g) / (m * length**2 * s**2 + rotary * s + m * g * length)
    swing = length * psi  # the mass's displacement, aft (−x) for ψ > 0
    acceleration_x = -(s**2) * swing + depth * s**2  # inertial, in body axes
    weight_x = -g  # gravity along body x of a tank tilted nose up by 1 rad
    hinge_force_x = -m * (acceleration_x - weight_x)  # the massless rod passes the mass's load on
    fsx = hinge_force_x - m * weight_x  # the frozen (undisplaced) weight is not in the loads
    damper_torque_y = -rotary * s * psi  # ψ > 0 swings the mass aft: a rotation about −y
    msy = (depth - length) * hinge_force_x + damper_torque_y - depth * m * weight_x
    assert np.allclose(spring.freqresp("Fsx", omega), fsx, rtol=1e-12)
    assert np.allclose(spring.freqresp("Msy", omega), msy, rtol=1e-12)
