"""The JSON records that ``ident resultant`` and ``ident sample`` write, as typed models.

Each record is validated against its model before it is written, so a file always follows the
schema that ``ident schema --kind resultant`` or ``--kind model-set`` publishes. Units are in
the field names: rad/s, N·m/rad, N·m·s/rad, s, m.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VehicleRef(_Record):
    file: str
    sha256: str
    assumptions: str


class RationalFit(_Record):
    """A rational fit of the resultant over the band, descending powers of s."""

    num: list[float]
    den: list[float]
    delay_s: float
    num_order: int
    den_order: int
    rel_err_over_band: float
    stable: bool


class DampingCheck(_Record):
    """The model's equivalent damping beside the CFD means' at one data frequency."""

    omega_rad_s: float
    damping_model: float
    damping_data: float
    data_im_over_abs: float = Field(description="|Im G| / |G| of the CFD means: below 0.05 the sign is no finding")
    signs_agree: bool
    damping_data_low: float | None = Field(
        default=None, description="the CFD means' damping with every phase anywhere within half its grid step: lowest"
    )
    damping_data_high: float | None = Field(default=None, description="… and highest")
    data_sign: Literal["stabilising", "destabilising", "not resolved by the data"] | None = Field(
        default=None, description="the sign of the damping the data resolve: that of the whole interval, if it has one"
    )


class LeverArm(_Record):
    """A tank's position beside the lever arm that its Fsz inertia term implies (x = c₂/m)."""

    tank: str
    position_x_m: float
    implied_x_m: float
    deviation: float = Field(description="(position − implied) / |implied|")


class ModeRow(_Record):
    omega_rad_s: float
    magnitude: float
    damping: float


class ResultantRecord(_Record):
    """``ident resultant --out``: the resultant moment about the CG, its damping and the checks."""

    schema_name: Literal["ident.resultant"] = Field(default="ident.resultant", alias="schema")
    schema_version: Literal[1] = 1
    axis: Literal["pitch", "roll"]
    moment: Literal["G_Ms", "G_Ls"]
    conventions: str
    vehicle: VehicleRef
    models_dir: str
    ident_version: str
    omega_rad_s: list[float]
    magnitude_N_m_per_rad: list[float]
    phase_deg: list[float]
    damping_N_m_s_per_rad: list[float]
    destabilising_bands_rad_s: list[tuple[float, float]]
    strongest_adverse_damping_rad_s: list[float]
    rational_fit: RationalFit
    # with the harmonic data (the default data file): what the data support
    data_band_rad_s: tuple[float, float] | None = None
    damping_check: list[DampingCheck] | None = None
    lever_arms: list[LeverArm] | None = None
    warnings: list[str] | None = None
    destabilising_bands_in_data_rad_s: list[tuple[float, float]] | None = None
    destabilising_bands_extrapolated_rad_s: list[tuple[float, float]] | None = None
    phase_step_deg: float | None = Field(default=None, description="the grid the data's phases lie on, if any")
    assumptions_used: list[str] | None = Field(
        default=None, description="what follows from the vehicle file alone (zero offsets), not from the data"
    )
    # with --modes
    modes: list[ModeRow] | None = None
    ssf_rad_s: float | None = None

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class BaseModelRef(_Record):
    file: str
    sha256: str
    tank: str
    channel: str


class SampleStatistics(_Record):
    delta_mean: float
    delta_std: float
    tau_mean_s: float
    tau_std_s: float


class SampleRecord(_Record):
    """One member of the set: G̃ = (1 + Δ)G with the delay τ where ``applies_to`` says."""

    index: int
    delta: float
    tau_s: float
    applies_to: Literal["sloshing", "compensation"]
    compensation_delay_s: float
    num: list[float]
    den: list[float]
    delay_s: float


class ModelSet(_Record):
    """``ident sample``: a Monte Carlo model set per Eqs. 15–16 of the paper."""

    schema_name: Literal["ident.model_set"] = Field(default="ident.model_set", alias="schema")
    schema_version: Literal[1] = 1
    base_model: BaseModelRef
    method: str
    seed: int
    n: int
    amplitude_3sigma: float
    delay_3sigma_s: float
    statistics: SampleStatistics
    samples: list[SampleRecord]

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


def checked(model: type[_Record], record: dict) -> dict:
    """``record`` validated against ``model`` and dumped back in the schema's key order; fields
    that do not apply (None) are left out, as they were before."""
    return model.model_validate(record).model_dump(mode="json", by_alias=True, exclude_none=True)


def record_schema(kind: str) -> dict:
    """The JSON Schema of a record: ``resultant`` or ``model-set``."""
    return {"resultant": ResultantRecord, "model-set": ModelSet}[kind].model_json_schema(by_alias=True)
