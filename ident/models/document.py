"""The JSON model document, schema version 1.

One file holds one transfer function from an attitude angle (rad) to a load, with the metrics it
scored on its data, how it was obtained (a fit, or the paper's printed model) and provenance.
Keys are named, never positional; coefficients are in descending powers of s; the file is
written with a fixed key order so that the same model always gives the same bytes.

Units: ``num``/``den`` describe G(s) in ``output.unit`` per ``input.unit`` (N/rad or
N*m/rad) with s in rad/s; ``delay_s`` is in seconds; percentages end in ``_pct``.
"""

from __future__ import annotations

import json
import os
import warnings
from collections import Counter
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ident._files import check_nesting, loads_json, read_text, write_text_atomic
from ident._validation import first_error
from ident.errors import DataError, ModelSpecError, ModelWarning, SchemaError
from ident.models.export import DEFAULT_OMEGA_RANGE, mechanical_to_control, to_control, to_scipy
from ident.models.mechanical import CONVENTIONS, GRAVITY, MechanicalModel, SloshMode
from ident.models.tanks import TankSpec
from ident.models.transfer_function import ParallelForm, TransferFunction

SCHEMA_NAME = "ident.transfer_function"
SCHEMA_VERSION = 1


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Signal(_Strict):
    """A named signal and its unit."""

    name: str = Field(min_length=1)
    unit: str = Field(min_length=1)


class Section(_Strict):
    """One term b(s)/a(s) of a parallel form: a monic of order 1 or 2, b of lower order."""

    num: list[float] = Field(min_length=1, description="b, descending powers of s")
    den: list[float] = Field(min_length=2, max_length=3, description="a, descending powers of s, monic")


class ParallelFormBlock(_Strict):
    """The rational part as Σ b_k(s)/a_k(s) + E(s); see :class:`ident.models.transfer_function.ParallelForm`."""

    sections: list[Section]
    polynomial: list[float] = Field(min_length=1, description="E, descending powers of s")

    def parallel_form(self) -> ParallelForm:
        return ParallelForm([(section.num, section.den) for section in self.sections], self.polynomial)

    @classmethod
    def of(cls, parallel: ParallelForm) -> ParallelFormBlock:
        return cls(
            sections=[Section(num=b.tolist(), den=a.tolist()) for b, a in parallel.sections],
            polynomial=parallel.polynomial.tolist(),
        )


class Metrics(_Strict):
    """Figures of merit on the model's data; see :mod:`ident.metrics` for the formulas."""

    R_pct: float | None = Field(
        description="goodness of fit R, Appendix C (root form), on per-frequency complex means, %; "
        "None with a single frequency"
    )
    R_squared_form_pct: float | None = Field(description="R as printed, without the root, %")
    r_sigma_pct: float | None = Field(
        description="magnitude dispersion r̄σ in the convention that reproduces Tables A6/A7, %; "
        "None without repeated amplitudes"
    )
    r_sigma_printed_formula_pct: float | None = Field(description="r̄σ as the Appendix C formula is printed, %")
    rel_err: float = Field(ge=0, description="‖G − Ĝ‖₂/‖G‖₂ over every data row")
    rel_err_means: float = Field(ge=0, description="‖Ḡ − Ĝ‖₂/‖Ḡ‖₂ over the per-frequency complex means")
    nonlinearity_floor: float = Field(ge=0, description="rel_err of the complex means themselves: no model does better")
    rel_err_over_floor: float | None = Field(description="rel_err / nonlinearity_floor (1 is the best possible)")
    n_rows: int = Field(ge=1)
    n_frequencies: int = Field(ge=1)
    cv_rel_err: float | None = Field(
        default=None,
        description="the FIXED-STRUCTURE held-out error ‖Ĝ₋f − Ḡ‖/‖Ḡ‖ over the channel's interior frequencies: "
        "each left out of its whole group in turn and the model refitted from scratch, with its structure held at "
        "the one chosen with every frequency in view, so biased low; the honest figure, with every choice remade "
        "in each fold, is held_out['loo']; None where not computed",
    )
    held_out: dict[str, float | None] | None = Field(
        default=None,
        description="the honest held-out errors by scheme (loo, pairs, edges, amplitude) from ident validate: "
        "every fold refitted from scratch with every choice remade; None where not computed (ident validate "
        "--write)",
    )


class Parameter(_Strict):
    """One fitted parameter with its standard error (None where the covariance is unavailable)."""

    name: str
    value: float
    stderr: float | None = None


class Correlation(_Strict):
    """Correlation matrix of the fitted parameters, rows and columns in ``names`` order."""

    names: list[str]
    matrix: list[list[float]]


class ConfidenceBand(_Strict):
    """Delta-method confidence band of |G| and ∠G (from the lmfit covariance)."""

    confidence: float = Field(gt=0, lt=1)
    omega_rad_s: list[float]
    magnitude: list[float] = Field(description="|G|, output unit per rad")
    magnitude_lower: list[float]
    magnitude_upper: list[float]
    phase_deg: list[float]
    phase_lower_deg: list[float]
    phase_upper_deg: list[float]


class DelaySearch(_Strict):
    """The bounded range and grid over which a free delay was searched."""

    range_s: list[float] = Field(min_length=2, max_length=2)
    grid_points: int = Field(ge=1)


class Candidate(_Strict):
    """One structure tried by order selection, with its scores."""

    num_order: int
    den_order: int
    n_parameters: int
    rel_err: float
    aicc: float | None
    bic: float
    cv_rel_err: float | None = Field(description="leave-one-frequency-out prediction error, ‖G−Ĝ‖/‖G‖")


class OrderSelection(_Strict):
    """Why a structure was chosen: every candidate and the rule applied."""

    rule: str
    candidates: list[Candidate]
    chosen: list[int] = Field(min_length=2, max_length=2, description="[num_order, den_order]")


class Bootstrap(_Strict):
    """Spread of the parameters over refits to resampled amplitude groups."""

    replicates: int = Field(ge=1)
    seed: int
    scheme: str
    stderr: dict[str, float]
    percentile_2_5: dict[str, float]
    percentile_97_5: dict[str, float]


class IndependentSettings(_Strict):
    """How an independent fit ran: the structure's origin and every :class:`ident.fit.FitOptions` field."""

    preset: Literal["table2", "user"]
    delay: str | float = Field(description="auto (searched), none, or the fixed delay in s")
    stability: str
    method: str
    refine: bool
    allow_unstable: bool
    random_starts: int
    local_searches: int
    seed: int
    max_delay_s: float | None
    uncertainty: bool
    polish: bool = True  # files written before these options existed were polished, and searched to the end
    stop_stalled: bool = False
    search_effort: int = Field(default=1, ge=1, description="K: each engine's starts and local searches times K")
    starts: int = Field(ge=0, description="starting points scored")


class SharedSettings(_Strict):
    """How a shared-mode group fit ran (:mod:`ident.fit.group`)."""

    stages: str
    stability: str
    credible_poles: str
    max_delay_s: float
    starts: int = Field(ge=0)
    search_effort: int = Field(default=1, ge=1, description="K: the grid's frequencies and short searches times K")


class EmmSettings(_Strict):
    """How an equivalent mechanical model was fitted (:mod:`ident.fit.emm`)."""

    modes: int = Field(ge=1, description="slosh modes K")
    search: str
    starts: int = Field(ge=0, description="grid points scored")
    search_effort: int = Field(default=1, ge=1, description="K: the grid's frequencies and local searches times K")


class FscCandidate(_Strict):
    num_order: int
    den_order: int
    delay: str | float
    rel_err: float


class FscSettings(_Strict):
    """How an FSC model was fitted, and how it scores where it was not fitted."""

    vehicle: str | None = None
    models_dir: str | None = None
    assumptions: str | None = None
    reference_model: str | None = None
    points_rad_s: list[float]
    in_band_rel_err: float
    interpolates: bool = Field(description="as many parameters as points or more: the in-band error checks little")
    unseen_rel_err: float | None
    out_of_band_max_rel_dev: float | None
    candidates: list[FscCandidate]


#: The kinds of fitted model (:class:`ident.fit.settings.ModelKind`, and the FSC models of
#: :mod:`ident.analysis.fsc`).
FitKind = Literal["shared", "independent", "emm", "fsc"]


class FitInfo(_Strict):
    """How a fitted model was obtained."""

    kind: FitKind = Field(
        description="shared: a shared-mode group fit (ident.fit.group); independent: one channel alone "
        "(ident.fit.channel); emm: an equivalent mechanical model of the tank (ident.fit.emm); fsc: a low-order "
        "FSC model"
    )
    method: str = Field(description="levy, sk or vf: the linear start of an independent fit; shared; fsc")
    refined: bool = Field(description="whether the start was refined by nonlinear least squares (lmfit)")
    weighting: str
    num_order: int = Field(ge=0)
    den_order: int = Field(ge=0)
    settings: SharedSettings | IndependentSettings | EmmSettings | FscSettings = Field(
        description="the settings of the kind of fit that ``kind`` names"
    )
    success: bool = Field(description="the search converged (its optimality cosine reached its tolerance)")
    message: str = ""
    parameters: list[Parameter] = Field(default_factory=list)
    correlation: Correlation | None = None
    confidence_band: ConfidenceBand | None = None
    phase_step_deg: float | None = Field(
        default=None,
        description="the grid the data's phases lie on (None: none found); its rounding, uniform with σ = step/√12 "
        "and shared by the rows of one frequency that print the same phase, is in the standard errors and the band",
    )
    output_amplitude_step: float | None = Field(
        default=None,
        description="the grid the data's output amplitudes lie on, in their unit (N or N·m; None: none found); its "
        "rounding, uniform with σ = step/√12, is each row's own (the amplitudes of one frequency print different "
        "values), so it is part of the scatter that the standard errors and the band measure, not added to it",
    )
    delay_search: DelaySearch | None = None
    warnings: list[str] = Field(default_factory=list)
    order_selection: OrderSelection | None = None
    bootstrap: Bootstrap | None = None


class ChannelPartBlock(_Strict):
    """A channel's share of a shared-mode group model (see :mod:`ident.fit.group`)."""

    carries_modes: bool = Field(description="the channel has residues on the group's poles")
    poly_order: int = Field(ge=-1, description="order of its polynomial part in s, −1 for none")
    delay: bool = Field(description="a delay τ ≥ 0 is fitted")
    dc_zeros: int = Field(
        0,
        ge=0,
        description="the part is multiplied by s^n, n zeros at s = 0: a load with no static part (the slosh force, "
        "whose weight the loads exclude, vanishes at DC like s^2)",
    )

    @property
    def code(self) -> str:
        """The part in a few characters, for tables: M (modes + a polynomial) or P (a polynomial
        alone), then the polynomial's order (−1: none), then ·s^n for n zeros at DC, then τ if a
        delay is fitted."""
        zeros = f"·s^{self.dc_zeros}" if self.dc_zeros else ""
        return ("M" if self.carries_modes else "P") + str(self.poly_order) + zeros + ("τ" if self.delay else "")

    @property
    def description(self) -> str:
        """The part in words, e.g. "modes + polynomial of order 0 + τ"."""
        poly = "no polynomial" if self.poly_order < 0 else f"polynomial of order {self.poly_order}"
        zeros = f", times s^{self.dc_zeros} (zero at DC)" if self.dc_zeros else ""
        kind = "modes + " if self.carries_modes else "quasi-static, "
        return kind + poly + zeros + (" + τ" if self.delay else "")


class GroupMode(_Strict):
    """A pole pair shared by the channels of a group: s² + 2ζωn s + ωn²."""

    omega_n_rad_s: float = Field(gt=0)
    zeta: float = Field(gt=0, description="damping ratio (> 1: two real poles)")
    channels: list[str] = Field(description="the channels that carry it")


class GroupCandidate(_Strict):
    """One group structure tried, with each channel's held-out prediction error."""

    modes: int = Field(ge=0)
    real_poles: int = Field(ge=0)
    parts: dict[str, ChannelPartBlock]
    pole_parts: dict[str, ChannelPartBlock] = Field(description="each channel's part while the poles are fitted")
    n_parameters: int = Field(ge=0)
    cv_rel_err: dict[str, float | None] = Field(
        description="held-out error per channel; None where a fold's search did not converge (see rejected)"
    )
    score: float | None = Field(ge=0, description="Σ over channels of cv_rel_err; None as cv_rel_err")
    rejected: str | None = Field(
        None,
        description="why the candidate may not be chosen: a mode of its fit sits on the damping floor, or its "
        "search did not converge in a fold",
    )


class GroupSelectionBlock(_Strict):
    """Why the group's structure was chosen."""

    rule: str
    folds_omega_rad_s: list[float] = Field(
        description="the frequencies left out, one per fold (dense data: several per fold, as the rule says)"
    )
    candidates: list[GroupCandidate]
    chosen: int = Field(ge=0, description="index into candidates")
    dc_decision: str | None = Field(
        None,
        description="whether the loads with no static part (the slosh force) were given their zeros at DC, and why: "
        "where the data do not resolve a DC gain and the grounded structure predicts within one standard error",
    )


class GroupBlock(_Strict):
    """The shared-mode group a model belongs to: one tank under one motion, fitted jointly."""

    tank: str
    motion: str
    channels: list[str]
    modes: list[GroupMode]
    real_poles_rad_s: list[float] = Field(description="shared real poles at s = −p")
    real_pole_channels: list[str] = Field(description="the channels that carry the real poles")
    part: ChannelPartBlock = Field(description="this channel's part")
    parts: dict[str, ChannelPartBlock] = Field(description="each channel's part in the final models")
    pole_parts: dict[str, ChannelPartBlock] = Field(description="each channel's part while the poles were fitted")
    selection: GroupSelectionBlock | None = None


class Estimate(_Strict):
    """A fitted or derived quantity with its standard error (None where the covariance is unavailable)."""

    value: float
    stderr: float | None = None


class EmmMode(_Strict):
    """One slosh mass of an equivalent mechanical model (spring–mass form)."""

    mass_kg: Estimate
    omega_n_rad_s: Estimate
    zeta: Estimate
    spring_n_per_m: Estimate = Field(description="k = m ωn²")
    damping_n_s_per_m: Estimate = Field(description="c = 2 ζ m ωn")
    depth_below_pivot_m: Estimate = Field(description="Z: the mass's depth below the rotation axis (body z, down)")
    levers_m: dict[str, Estimate] = Field(
        description="per moment channel, the mass's position from the moment reference point P: its depth below P "
        "(the moment across the slosh) or its x ahead of P (the roll's yaw moment)"
    )
    pendulum_length_m: float = Field(description="L = g/ωn², the equivalent pendulum, hinged L above the mass")


class PhysicalCheck(_Strict):
    """A fitted quantity of a mechanical model against what physics or the tank file expects."""

    quantity: str
    fitted: float
    expected: float
    ratio: float = Field(description="fitted / expected")
    flagged: bool = Field(description="further apart than the tolerance: not forced, reported")
    basis: str = Field(description="where the expected value comes from")


class MassBalance(_Strict):
    """Where the propellant is, by the mechanical model and the tank file's propellant mass M:
    the fixed (frozen) mass M − Σ m_k, and the centroid that the rigid terms imply (pitch: the
    s² term of Fsz is M·x̄; the s² term of the slosh force is ∓M·z̄, z̄ the depth below the pivot)."""

    propellant_mass_kg: float
    slosh_mass_kg: Estimate
    fixed_mass_kg: Estimate = Field(description="M − Σ m_k; negative: the slosh masses exceed the propellant")
    centroid_x_m: Estimate | None = Field(description="x̄ ahead of the pivot, from Fsz's s² term (pitch only)")
    centroid_depth_m: Estimate | None = Field(description="z̄ below the pivot, from the slosh force's s² term")


class EmmBlock(_Strict):
    """An equivalent mechanical model of one tank under one motion, written into the model
    document of each of its channels (schema ``ident.emm``, version 1); the document's num/den
    are the transfer function it implies for that channel."""

    schema_name: Literal["ident.emm"] = Field(default="ident.emm", alias="schema")
    schema_version: Literal[1] = 1
    tank: str
    motion: Literal["pitch", "roll"]
    channels: list[str]
    roles: dict[str, str] = Field(description="what each channel is to the model (ident.models.mechanical.ROLES)")
    conventions: str = CONVENTIONS
    gravity_m_s2: float = GRAVITY
    modes: list[EmmMode] = Field(min_length=1)
    rigid: dict[str, dict[str, Estimate]] = Field(
        description="each channel's rigid part by power of s ('s^2', 's^0'): −A, B, C, −J, K of the equations, in "
        "the channel's unit per rad (s² terms in unit·s²/rad)"
    )
    state_space: str = Field(
        default="states (q_k, dq_k/dt) per mode; inputs (alpha, dalpha/dt, d2alpha/dt2), rad, rad/s, rad/s²; "
        "outputs the channels, in order; EmmBlock.to_control()",
    )
    physical: bool = Field(description="every slosh mass positive and no nonlinear unknown on a search bound")
    problems: list[str] = Field(default_factory=list, description="why the model is not physical, if it is not")
    tank_spec: TankSpec | None = Field(default=None, description="the tank file's entry, where one was given")
    checks: list[PhysicalCheck] = Field(
        default_factory=list, description="the fit against the classical first mode of the tank file's geometry"
    )
    mass_balance: MassBalance | None = Field(default=None, description="with a tank file: the fixed mass, the centroid")

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    def mechanical_model(self) -> MechanicalModel:
        """The model as :class:`ident.models.mechanical.MechanicalModel`, from the values written here."""
        modes = tuple(
            SloshMode(
                m.mass_kg.value,
                m.omega_n_rad_s.value,
                m.zeta.value,
                m.depth_below_pivot_m.value,
                {name: lever.value for name, lever in m.levers_m.items()},
            )
            for m in self.modes
        )
        rigid = {
            name: {int(power.removeprefix("s^")): e.value for power, e in terms.items()}
            for name, terms in self.rigid.items()
        }
        return MechanicalModel(self.motion, modes, rigid)

    def to_control(self, acceleration_feedthrough: bool = True) -> Any:
        """The tank as a python-control ``StateSpace`` (see ``state_space``), its signals named
        for ``control.interconnect``: inputs ``<alpha>``, ``<alpha>_dot``, ``<alpha>_ddot``
        (``theta`` in pitch, ``phi`` in roll), outputs ``<tank>_<channel>``. See
        :func:`ident.models.export.mechanical_to_control` for ``acceleration_feedthrough``, which
        an airframe that computes α̈ from its loads needs False (and the inertia it leaves out)."""
        return mechanical_to_control(self.mechanical_model(), self.tank, acceleration_feedthrough)

    def acceleration_feedthrough(self) -> dict[str, float]:
        """Each channel's direct load per unit α̈ (N·s²/rad or N·m·s²/rad): what
        ``to_control(acceleration_feedthrough=False)`` leaves out, for the airframe's mass matrix."""
        d = self.mechanical_model().state_space_matrices()[3]
        return {name: float(d[row, 2]) for row, name in enumerate(self.channels)}


class PaperReference(_Strict):
    """Where a model printed in the paper comes from and how its text was read."""

    citation: str
    table: str
    extracted_text: str
    restored_signs: str = Field(description="how the signs lost in extraction were restored")
    printed_R_pct: float
    printed_r_sigma_pct: float


class Provenance(_Strict):
    """What the numbers in this file were computed from."""

    data_file: str
    data_sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    ident_version: str


class ModelDocument(_Strict):
    """A transfer-function model as stored in JSON (schema version 1)."""

    schema_name: Literal["ident.transfer_function"] = Field(default=SCHEMA_NAME, alias="schema")
    schema_version: Literal[1] = SCHEMA_VERSION
    tank: str = Field(min_length=1)
    channel: str = Field(min_length=1)
    input: Signal
    output: Signal
    num: list[float] = Field(min_length=1, description="numerator, descending powers of s")
    den: list[float] = Field(min_length=1, description="denominator, descending powers of s, monic")
    delay_s: float = Field(ge=0, description="input delay τ in s: G(s) = e^{-τs} N(s)/D(s)")
    parallel_form: ParallelFormBlock | None = Field(
        default=None,
        description="the same N/D as a sum of sections and a polynomial, written by high-order fits: "
        "the response and poles are computed from it, exact to round-off where num/den lose digits",
    )
    metrics: Metrics
    fit: FitInfo | None = None
    group: GroupBlock | None = Field(
        default=None, description="the shared-mode group of a model fitted with --poles shared"
    )
    emm: EmmBlock | None = Field(default=None, description="the mechanical model of a model fitted with --model emm")
    reference: PaperReference | None = None
    provenance: Provenance

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    @field_validator("num", "den")
    @classmethod
    def _finite(cls, values: list[float]) -> list[float]:
        if not all(np.isfinite(values)):
            raise ValueError("coefficients must be finite numbers")
        return values

    @model_validator(mode="after")
    def _consistent(self) -> ModelDocument:
        if self.den[0] != 1.0:
            raise ValueError("den must be monic (den[0] == 1)")
        if self.fit is None and self.reference is None:
            raise ValueError("a model needs a 'fit' or a 'reference' block saying where it comes from")
        try:
            self.transfer_function  # noqa: B018 - checks that the parallel form agrees with num/den
        except ModelSpecError as exc:
            raise ValueError(str(exc)) from None
        return self

    @cached_property
    def transfer_function(self) -> TransferFunction:
        """The model as a :class:`TransferFunction`."""
        parallel = None if self.parallel_form is None else self.parallel_form.parallel_form()
        return TransferFunction(self.num, self.den, self.delay_s, parallel)

    @property
    def kind(self) -> str:
        """How the model was obtained: ``shared``, ``independent`` or ``fsc`` (``fit.kind``), or
        ``paper`` for a model printed in the paper."""
        return "paper" if self.fit is None else self.fit.kind

    @property
    def delay_stderr(self) -> float | None:
        """Standard error of a fitted delay (s); None for a fixed delay or without covariance."""
        if self.fit is None:
            return None
        return next((p.stderr for p in self.fit.parameters if p.name == "delay_s"), None)

    def freqresp(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """Complex response at ``omega`` (rad/s), in ``output.unit`` per rad."""
        return self.transfer_function.freqresp(omega)

    def __repr__(self) -> str:
        """Two lines, as python-control prints a system: what it is, and its transfer function."""
        error = "" if self.metrics.rel_err is None else f", rel_err {self.metrics.rel_err:.3g}"
        return (
            f"ModelDocument({self.tank}/{self.channel}, {self.kind}, {self.input.unit} → {self.output.unit}{error})\n"
            f"  G(s) = {self.transfer_function}"
        )

    __str__ = __repr__

    def _repr_html_(self) -> str:
        return (
            f"<p>{self.tank}/{self.channel} ({self.kind}), {self.input.unit} → {self.output.unit}: "
            f"G(s) = {self.transfer_function._repr_html_()}</p>"
        )

    @property
    def poles(self) -> NDArray[np.complex128]:
        """The model's poles, rad/s (:attr:`TransferFunction.poles`)."""
        return self.transfer_function.poles

    @property
    def zeros(self) -> NDArray[np.complex128]:
        """The finite zeros of its rational part, rad/s."""
        return self.transfer_function.zeros

    @property
    def schema(self) -> str:  # type: ignore[override]
        """The document's ``schema`` field (``ident.transfer_function``), not pydantic's old method."""
        return self.schema_name

    def omega_range(self) -> tuple[float, float]:
        """The band (rad/s) of the model's confidence band, else the default Padé band."""
        band = self.fit.confidence_band if self.fit else None
        if band is not None and band.omega_rad_s:
            return float(min(band.omega_rad_s)), float(max(band.omega_rad_s))
        return DEFAULT_OMEGA_RANGE

    def to_scipy(self, pade_order: int | None = None) -> Any:
        """``scipy.signal.TransferFunction``, the delay as a Padé approximation bounded on :meth:`omega_range`."""
        return to_scipy(self.transfer_function, pade_order, self.omega_range())

    def to_control(self, pade_order: int | None = None) -> Any:
        """python-control model, the delay as in :meth:`to_scipy`."""
        return to_control(self.transfer_function, pade_order, self.omega_range())

    def dumps(self) -> str:
        """JSON text with a fixed key order and a final newline."""
        data = self.model_dump(mode="json", by_alias=True)
        return json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def load_model(path: str | os.PathLike[str]) -> ModelDocument:
    """Load and validate a model JSON file.

    Raises
    ------
    SchemaError
        naming the file and the offending field, for unreadable, corrupt or invalid JSON.
    """
    source = str(path)
    text = read_text(path, SchemaError)
    check_nesting(text, source, SchemaError)
    document = parse_model(loads_json(text, source, SchemaError), source)
    check_poles(document, source)
    return document


#: A pole closer than this (relative to its size, or absolutely at 0) to the imaginary axis is undamped.
UNDAMPED = 1e-9


def check_poles(document: ModelDocument, source: str) -> None:
    """Refuse a model with an undamped pole (on the imaginary axis: its response is infinite at
    that frequency, and every command that evaluates it there would print nan), and name a pole
    in the right half-plane (:class:`ident.errors.ModelWarning`): the model is unstable.

    Raises
    ------
    SchemaError
        for an undamped pole, naming the file and the frequency.
    """
    poles = document.poles
    undamped = [p for p in poles if abs(p.real) <= UNDAMPED * max(abs(p), 1.0)]
    if undamped:
        where = ", ".join(dict.fromkeys(f"{abs(p.imag):.6g}" for p in undamped))  # a pair is one frequency
        raise SchemaError(
            f"{source}: a pole lies on the imaginary axis (undamped), so the response is infinite at ω = {where} "
            "rad/s: ident refuses such a model"
        )
    unstable = [p for p in poles if p.real > 0]
    if unstable:
        where = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in unstable)
        warnings.warn(
            f"{source}: pole {where} rad/s lies in the right half-plane: the model is unstable", ModelWarning, 2
        )


class FittedOn(Protocol):
    """The data a folder of models should have been fitted on (an :class:`ident.source.DataSource`)."""

    path: str
    sha256: str

    def channels(self) -> list[tuple[str, str]]: ...


def load_models(
    folder: str | os.PathLike[str],
    fitted_on: FittedOn | None = None,
    channels: Sequence[tuple[str, str]] | None = None,
    exhaustive: bool = False,
) -> dict[tuple[str, str], ModelDocument]:
    """The model JSON files of a folder (not its subfolders), by (tank, channel), the folder read
    once: the one loader of every command that reads a folder of models.

    Parameters
    ----------
    folder
        The folder.
    fitted_on
        The data the models must have been fitted on: each model returned is checked against it
        (the sha256 in its provenance), since scoring a model on runs it never saw misleads.
    channels
        The (tank, channel) wanted, each of which must have a model; default: every model there.
    exhaustive
        With ``fitted_on``, a model of a channel that the data do not have is an error too.

    Raises
    ------
    SchemaError
        for a missing folder, a file that does not load, or two files that claim the same
        tank and channel (a stale copy beside the current model): both are named.
    DataError
        for a wanted channel without a model, or a model fitted on other data.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SchemaError(f"{folder}: no such folder of models")
    models: dict[tuple[str, str], ModelDocument] = {}
    paths: dict[tuple[str, str], Path] = {}
    for path in sorted(folder.glob("*.json")):
        document = load_model(path)
        key = (document.tank, document.channel)
        if key in models:
            raise SchemaError(
                f"{paths[key]} and {path} are both models of {key[0]}/{key[1]}; keep one (move the other away)"
            )
        models[key], paths[key] = document, path
    if exhaustive and fitted_on is not None:
        known = set(fitted_on.channels())
        for key, path in paths.items():
            if key not in known:
                raise DataError(f"{path}: model of {key[0]}/{key[1]} has no matching data in {fitted_on.path}")
    wanted = list(models) if channels is None else list(channels)
    for key in wanted:
        if key not in models:
            raise DataError(f"{folder}: no fitted model for {key[0]}/{key[1]}; run `ident fit --all` first")
        provenance = models[key].provenance
        if fitted_on is not None and provenance.data_sha256 != fitted_on.sha256:
            raise DataError(
                f"{paths[key]}: {key[0]}/{key[1]} was fitted on {provenance.data_file} (sha256 "
                f"{provenance.data_sha256[:12]}…), not on {fitted_on.path} ({fitted_on.sha256[:12]}…): give {{d}} "
                f"the file it was fitted on, or refit with `ident fit --all --data {fitted_on.path}`",
                d="data",
            )
    return {key: models[key] for key in wanted}


def parse_model(raw: Any, source: str = "<model>") -> ModelDocument:
    """Validate an already decoded JSON value as a :class:`ModelDocument`."""
    if not isinstance(raw, dict):
        raise SchemaError(f"{source}: a model must be a JSON object, got {type(raw).__name__}")
    if raw.get("schema_version") not in (None, SCHEMA_VERSION):
        raise SchemaError(
            f"{source}, field schema_version: {raw['schema_version']!r} is not supported (expected {SCHEMA_VERSION})"
        )
    try:
        return ModelDocument.model_validate(raw)
    except ValidationError as exc:
        field, message = first_error(exc, "(document)")
        raise SchemaError(f"{source}, field {field}: {message}") from None


def describe_models(folder: str | os.PathLike[str], models: Mapping[tuple[str, str], ModelDocument]) -> list[str]:
    """What a command reads from a folder of models, in words: one line naming the folder, how
    many models of which kinds, and the data they were fitted on; then one line per mix that a
    user should know of (kinds or data from different commands), naming the odd ones out.

    Examples
    --------
    >>> describe_models("empty", {})
    ['models: empty (none)']
    """
    where = Path(folder).as_posix()
    if not models:
        return [f"models: {where} (none)"]
    kinds = Counter(document.kind for document in models.values())
    data = Counter(document.provenance.data_file for document in models.values())
    listed = ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items(), key=lambda item: (-item[1], item[0])))
    lines = [f"models: {where} ({listed}; fitted on {', '.join(sorted(data))})"]
    facets = (("kinds", kinds, lambda d: d.kind), ("data files", data, lambda d: d.provenance.data_file))
    for what, counts, of in facets:
        if len(counts) > 1:
            usual = counts.most_common(1)[0][0]
            odd = sorted(f"{t}/{c} ({of(d)})" for (t, c), d in models.items() if of(d) != usual)
            lines.append(f"note: {where} mixes {what}: {', '.join(odd)} beside {counts[usual]} {usual}; "
                         "each was written by another command")  # fmt: skip
    return lines


def save_model(document: ModelDocument, path: str | os.PathLike[str]) -> Path:
    """Write a model document atomically (temporary file, then rename)."""
    return write_text_atomic(path, document.dumps())


def json_schema() -> dict[str, Any]:
    """The published JSON Schema of the model document."""
    return ModelDocument.model_json_schema(by_alias=True)


def emm_json_schema() -> dict[str, Any]:
    """The published JSON Schema of an equivalent mechanical model (the ``emm`` block)."""
    return EmmBlock.model_json_schema(by_alias=True)
