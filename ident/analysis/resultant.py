"""Resultant sloshing moments about the vehicle CG, and what they do to pitch damping.

Frames and signs
----------------
The vehicle body frame has x forward, y to the right (starboard) and z down, with its origin at
the CG; moments are positive by the right-hand rule (pitch positive nose-up about +y, roll
positive right wing down about +x). Each tank's loads are given in its own frame, whose
orientation to the body frame is the rotation ``rotation_to_body`` of the vehicle file (the
identity when the tank frame is parallel to the body frame), at the position ``position_m``
of the tank-frame origin relative to the CG. A tank force F and moment M about the tank
origin then give, about the CG,

.. math:: M_{CG} = R M + r \\times (R F), \\qquad
          G_{Ms} = \\sum_k \\left(R_k M_k + r_k \\times R_k F_k\\right)_y, \\quad
          G_{Ls} = \\sum_k \\left(R_k M_k + r_k \\times R_k F_k\\right)_x,

with pitch loads (Fsx, Fsz, Msy; Fsy = Msx = Msz = 0) responding to θ for :math:`G_{Ms}` and
roll loads (Fsy, Msx, Msz) responding to ϕ for :math:`G_{Ls}`. For a tank on the x axis at
:math:`x_k` with a parallel frame, :math:`G_{Ms} = \\sum_k M_{sy,k} - x_k F_{sz,k}`: a
downward force forward of the CG pitches the nose down.

Equivalent pitch damping
------------------------
With θ = A sin ωt, the part of the moment in phase with the pitch rate q = θ̇ is
:math:`\\mathrm{Im}\\,G_M(j\\omega)\\,A\\cos\\omega t = (\\mathrm{Im}\\,G_M/\\omega)\\,q`, so

.. math:: M_{q,eq}(\\omega) = \\mathrm{Im}\\,G_M(j\\omega)/\\omega \\quad [\\mathrm{N\\,m\\,s/rad}].

A stable airframe has :math:`M_q < 0`; sloshing with :math:`M_{q,eq} > 0` adds negative
damping: it is destabilising there. For roll the same formula on :math:`G_{Ls}` gives the
equivalent roll damping :math:`L_{p,eq}`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator

from ident._validation import load_yaml_document
from ident.errors import ModelSpecError
from ident.models.document import ModelDocument, Signal

Axis = Literal["pitch", "roll"]
#: A tank further than this from the CG is a typo or a unit error (mm for m), not a vehicle.
MAX_POSITION_M = 1000.0
#: A tank's propellant mass above this (kg) is a unit error: a Saturn V's first stage held 2·10⁶ kg.
MAX_PROPELLANT_KG = 1e7
CHANNELS = {"pitch": ("Fsx", "Fsz", "Msy"), "roll": ("Fsy", "Msx", "Msz")}
OUTPUT = {"pitch": 1, "roll": 0}  # the body axis of G_Ms (y) and G_Ls (x)


class Tank(BaseModel):
    """One tank: where its frame sits relative to the CG, and how it is turned."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    position_m: list[float] = Field(min_length=3, max_length=3, description="tank-frame origin from the CG, body axes")
    rotation_to_body: list[list[float]] = Field(default=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    propellant_mass_kg: float | None = Field(
        default=None,
        gt=0,
        le=MAX_PROPELLANT_KG,
        allow_inf_nan=False,
        description="liquid mass, kg (at most 10⁷); with it the Fsz model's inertia term gives the lever arm",
    )
    note: str = ""

    @field_validator("position_m")
    @classmethod
    def _plausible_position(cls, value: list[float]) -> list[float]:
        if not all(np.isfinite(value)) or max(map(abs, value)) > MAX_POSITION_M:
            raise ValueError(f"must be finite coordinates within {MAX_POSITION_M:g} m of the CG")
        return value

    @field_validator("rotation_to_body")
    @classmethod
    def _orthonormal(cls, value: list[list[float]]) -> list[list[float]]:
        matrix = np.asarray(value, dtype=float)
        if matrix.shape != (3, 3) or not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-9):
            raise ValueError("must be a 3×3 rotation matrix (orthonormal rows)")
        if np.linalg.det(matrix) < 0:
            raise ValueError("must be a proper rotation (determinant +1)")
        return value


class Vehicle(BaseModel):
    """The vehicle file: its tanks, and a statement of where the numbers come from."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    assumptions: str = Field(min_length=1, description="what in this file is assumed rather than known")
    length_unit: Literal["m"] = "m"
    frame: Literal["body: x forward, y right, z down; origin at the CG"]
    tanks: dict[str, Tank] = Field(min_length=1)


def load_vehicle(path: str | os.PathLike[str]) -> Vehicle:
    """Read and validate a vehicle YAML or JSON file."""
    return load_yaml_document(path, Vehicle)


@dataclass(frozen=True)
class Resultant:
    """The resultant moment about the CG on a frequency grid, and its parts per tank and load."""

    axis: Axis
    omega: NDArray[np.float64]
    response: NDArray[np.complex128]
    contributions: dict[str, NDArray[np.complex128]]

    @property
    def damping(self) -> NDArray[np.float64]:
        """:math:`M_{q,eq} = \\mathrm{Im}\\,G/\\omega` (N·m·s/rad); > 0 is destabilising."""
        return self.response.imag / self.omega


def resultant_response(
    vehicle: Vehicle, models: dict[tuple[str, str], ModelDocument], axis: Axis, omega: ArrayLike
) -> Resultant:
    """:math:`G_{Ms}` (``axis="pitch"``) or :math:`G_{Ls}` (``"roll"``) at ``omega`` (rad/s).

    ``models`` maps (tank, channel) to a model; every tank of the vehicle needs the three
    channels of the axis (see :data:`CHANNELS`), and every force or moment must carry its unit.
    """
    if axis not in CHANNELS:
        raise ModelSpecError(f"axis must be pitch or roll, got {axis!r}")
    forgotten = sorted({tank for tank, channel in models if channel in CHANNELS[axis]} - set(vehicle.tanks))
    if forgotten:
        raise ModelSpecError(
            f"the vehicle has no position for tank(s) {', '.join(map(repr, forgotten))}, whose {axis} models are "
            "given: their loads would be left out of the resultant; add them to the vehicle file"
        )
    w = np.asarray(omega, dtype=float)
    total = np.zeros(w.size, dtype=complex)
    contributions = {}
    for name, tank in vehicle.tanks.items():
        force = np.zeros((3, w.size), dtype=complex)
        moment = np.zeros((3, w.size), dtype=complex)
        for channel in CHANNELS[axis]:
            document = models.get((name, channel))
            if document is None:
                raise ModelSpecError(f"tank {name!r} of the vehicle has no model for {channel} ({axis})")
            expected = "N" if channel.startswith("F") else "N*m"
            if document.output.unit != expected or document.input.unit != "rad":
                raise ModelSpecError(
                    f"{name}/{channel}: expected {expected} per rad, the model is {document.output.unit} per "
                    f"{document.input.unit}"
                )
            target = force if channel.startswith("F") else moment
            target["xyz".index(channel[-1])] = document.freqresp(w)
        rotation = np.asarray(tank.rotation_to_body)
        lever = np.asarray(tank.position_m, dtype=float)
        body_force, body_moment = rotation @ force, rotation @ moment
        about_cg = body_moment + np.cross(lever[:, None], body_force, axis=0)
        contributions[name] = about_cg[OUTPUT[axis]]
        total = total + contributions[name]
    return Resultant(axis=axis, omega=w, response=total, contributions=contributions)


def resultant_weights(vehicle: Vehicle, axis: Axis) -> dict[tuple[str, str], float]:
    """The real weight of each (tank, channel) in the resultant: G = Σ w·G_channel, from each
    tank's rotation and lever arm (:func:`resultant_response` is this sum over models)."""
    weights = {}
    for name, tank in vehicle.tanks.items():
        rotation, lever = np.asarray(tank.rotation_to_body, dtype=float), np.asarray(tank.position_m, dtype=float)
        for channel in CHANNELS[axis]:
            column = rotation[:, "xyz".index(channel[-1])]
            body = np.cross(lever, column) if channel.startswith("F") else column
            weights[name, channel] = float(body[OUTPUT[axis]])
    return weights


class MeasuredChannel:
    """The per-frequency complex means of one channel's CFD rows, in the place of a model: its
    response exists at those frequencies only (:func:`measured_resultant`)."""

    def __init__(self, channel: str, omega: ArrayLike, means: ArrayLike, unit: str) -> None:
        self.values = dict(zip(np.asarray(omega, dtype=float).tolist(), np.asarray(means, dtype=complex), strict=True))
        self.output = Signal(name=channel, unit=unit)
        self.input = Signal(name="attitude", unit="rad")

    def freqresp(self, omega: ArrayLike) -> NDArray[np.complex128]:
        return np.array([self.values[w] for w in np.asarray(omega, dtype=float).tolist()])


def measured_resultant(
    vehicle: Vehicle, measured: dict[tuple[str, str], MeasuredChannel], axis: Axis
) -> Resultant | None:
    """The resultant moment from the CFD means themselves, at every frequency where each channel
    of each tank has data; None where they share none."""
    common: set[float] | None = None
    for name in vehicle.tanks:
        for channel in CHANNELS[axis]:
            found = measured.get((name, channel))
            frequencies = set(found.values) if found else set()
            common = frequencies if common is None else common & frequencies
    if not common:
        return None
    return resultant_response(vehicle, measured, axis, np.array(sorted(common)))  # type: ignore[arg-type]


def implied_lever_arm(tank: Tank, fsz: ModelDocument) -> float | None:
    """The x position (m, forward of the CG) implied by the rigid inertia term of Fsz.

    A tank of liquid mass m at x on the body axis, rocked in pitch, feels the inertial load
    :math:`F_{sz} = m x \\ddot\\theta`, so :math:`G_{F_{sz}} \\approx m x s^2 + \\dots` and
    :math:`x = c_2/m`, :math:`c_2` the coefficient of :math:`s^2` of a quasi-static (polynomial)
    Fsz model. None without a propellant mass, or where Fsz is not a polynomial of order ≥ 2.
    """
    model = fsz.transfer_function
    if tank.propellant_mass_kg is None or model.den_order != 0 or model.num_order < 2:
        return None
    return float(model.num[-3] / tank.propellant_mass_kg)


def destabilising_bands(omega: NDArray, damping: NDArray) -> list[tuple[float, float]]:
    """Frequency intervals where :math:`M_{q,eq} > 0`, ends found by linear interpolation."""
    positive = damping > 0
    bands = []
    k = 0
    while k < omega.size:
        if not positive[k]:
            k += 1
            continue
        start = k
        while k < omega.size and positive[k]:
            k += 1
        low = omega[start] if start == 0 else np.interp(0.0, [damping[start - 1], damping[start]],
                                                         [omega[start - 1], omega[start]])  # fmt: skip
        high = omega[k - 1] if k == omega.size else np.interp(0.0, [damping[k], damping[k - 1]],
                                                              [omega[k], omega[k - 1]])  # fmt: skip
        bands.append((float(low), float(high)))
    return bands


def local_maxima(omega: NDArray, values: NDArray) -> list[float]:
    """Frequencies of the interior local maxima of ``values`` (the strongest adverse damping)."""
    inner = (values[1:-1] > values[:-2]) & (values[1:-1] >= values[2:]) & (values[1:-1] > 0)
    return [float(w) for w in omega[1:-1][inner]]


def susceptible_frequency(resultant: Resultant, modes_rad_s: ArrayLike) -> tuple[float, list[dict[str, float]]]:
    """The SSF among the closed-loop mode frequencies, and the sloshing moment at each mode.

    The SSF is the mode frequency where the sloshing moment is largest among those where it
    is destabilising (:math:`M_{q,eq} > 0`); with none destabilising, where it is largest.
    """
    modes = np.atleast_1d(np.asarray(modes_rad_s, dtype=float))
    if modes.size == 0 or np.any(~np.isfinite(modes)) or np.any(modes <= 0):
        raise ModelSpecError("mode frequencies must be finite numbers > 0 (rad/s)")
    log_w = np.log(resultant.omega)
    magnitude = np.interp(np.log(modes), log_w, np.abs(resultant.response))
    damping = np.interp(np.log(modes), log_w, resultant.damping)
    table = [{"omega_rad_s": float(w), "magnitude": float(m), "damping": float(d)}
             for w, m, d in zip(modes, magnitude, damping, strict=True)]  # fmt: skip
    adverse = [row for row in table if row["damping"] > 0] or table
    return max(adverse, key=lambda row: row["magnitude"])["omega_rad_s"], table
