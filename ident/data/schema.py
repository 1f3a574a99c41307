"""The harmonic data format: one row per (tank, channel, input amplitude, frequency).

Conventions
-----------
The tank is rocked as :math:`\\theta(t) = A\\sin\\omega t` (pitch) or :math:`\\phi(t) = A\\sin\\omega t`
(roll), with ``A = input_amplitude_deg`` in degrees and ``ω = omega_rad_s`` in rad/s. The load is
:math:`F(t) = A_F\\sin(\\omega t + \\varphi)` with ``A_F = output_amplitude`` in ``output_unit``
and ``φ = output_phase_deg`` in degrees: the paper's Equation (5) convention, phase lead
positive.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints, field_validator

COLUMNS: tuple[str, ...] = (
    "tank",
    "motion",
    "input_amplitude_deg",
    "omega_rad_s",
    "channel",
    "output_amplitude",
    "output_phase_deg",
    "output_unit",
    "source_table",
)

#: Output amplitudes beyond these overflow or underflow the fits' sums of squares; no load in N
#: or N·m comes near them, so such a value is a unit or export error.
AMPLITUDE_RANGE = (1e-100, 1e100)

#: Excitation frequencies, rad/s: periods of 6 µs to 73 days hold every CFD run; beyond them a
#: value is a unit error, and ω = 5e-324 would make the fits' bases singular.
OMEGA_RANGE = (1e-6, 1e6)

#: Input amplitudes, degrees: a rocking of less than 10⁻⁶° moves no propellant that CFD can
#: resolve, and A = 5e-324 makes every gain, output/A, infinite; beyond 90° is no small motion.
INPUT_AMPLITUDE_RANGE_DEG = (1e-6, 90.0)

Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1)]


class HarmonicRow(BaseModel):
    """One validated row of harmonic data (see the module docstring for conventions)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    tank: Name
    motion: Literal["pitch", "roll", "yaw"]
    input_amplitude_deg: float = Field(
        ge=INPUT_AMPLITUDE_RANGE_DEG[0],
        le=INPUT_AMPLITUDE_RANGE_DEG[1],
        description="input amplitude A, degrees: 10⁻⁶ to 90",
    )
    omega_rad_s: float = Field(
        ge=OMEGA_RANGE[0],
        le=OMEGA_RANGE[1],
        description="excitation frequency ω, rad/s: 10⁻⁶ to 10⁶ (periods of 6 µs to 73 days)",
    )
    channel: Name
    output_amplitude: float = Field(ge=0, description="amplitude of the load, in output_unit")
    output_phase_deg: float = Field(ge=-360, le=360, description="phase of the load, degrees")
    output_unit: Literal["N", "N*m"]
    source_table: Name

    @field_validator("input_amplitude_deg", "omega_rad_s", "output_amplitude", "output_phase_deg")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError("must be a finite number")
        return value

    @field_validator("output_amplitude")
    @classmethod
    def _representable(cls, value: float) -> float:
        if value != 0 and not AMPLITUDE_RANGE[0] <= value <= AMPLITUDE_RANGE[1]:
            raise ValueError(f"must be 0 or within {AMPLITUDE_RANGE[0]:g}…{AMPLITUDE_RANGE[1]:g}: a unit error?")
        return value
