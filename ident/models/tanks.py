r"""Tank files, and the first slosh mode that the classical formulas give for a tank's geometry.

A tank file (YAML or JSON; ``ident fit --model emm --tanks FILE``) states, per tank, the
propellant mass, its density and the geometry; the fill height follows from them. The
mechanical model is then checked against the classical first mode of that geometry, and
disagreements of more than :data:`TOLERANCE` are flagged, not forced away: baffles, domes and
the CFD's own damping move the frequency and the slosh mass, and the data win.

The formulas (g standard gravity; M the propellant mass; h the fill height):

box, slosh along a side of length a (NASA SP-106, Abramson 1966, ch. 6; Ibrahim 2005, §1.3)
    :math:`\omega_1^2 = \frac{\pi g}{a}\tanh\frac{\pi h}{a}`,
    :math:`m_1 = M\,\frac{8a}{\pi^3 h}\tanh\frac{\pi h}{a}`.
vertical cylinder of radius R (SP-106, ch. 6), with :math:`\xi_1 = 1.8412`, the first zero of
:math:`J_1'`
    :math:`\omega_1^2 = \frac{\xi_1 g}{R}\tanh\frac{\xi_1 h}{R}`,
    :math:`m_1 = M\,\frac{2R}{\xi_1(\xi_1^2-1)h}\tanh\frac{\xi_1 h}{R}`.
horizontal cylinder of radius R and length L, its axis along x
    along the axis (pitch): the box formulas with a = L and the liquid's mean depth
    :math:`\bar h = A/b` (cross-section A of the liquid over the free surface's width b), the
    equivalent-canal approximation of shallow fills (Dodge 2000, ch. 3);
    across it (roll): the low-fill limit :math:`\omega_1^2 = g/R`, the whole liquid moving as a
    pendulum of radius R on the circular bottom, with :math:`m_1 = M` (Budiansky 1960, J. Aerospace
    Sci. 27, 161–173; Dodge 2000, ch. 3), stated only for fills below :data:`SHALLOW_FILL` of the
    diameter: deeper, the frequency rises and the slosh mass falls, and no closed form is used.
sphere of radius R
    the same low-fill limit, :math:`\omega_1^2 = g/R` and :math:`m_1 = M` (the frequency
    parameter :math:`\omega_1^2 R/g` tends to 1 as the fill vanishes; Budiansky 1960; SP-106
    ch. 2, whose charts give deeper fills), below :data:`SHALLOW_FILL` of the diameter only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ident._validation import load_yaml_document
from ident.models.mechanical import GRAVITY

__all__ = ["ClassicalMode", "TankFile", "TankSpec", "classical_first_mode", "load_tanks"]

#: A fitted frequency or mass further than this fraction from the classical one is flagged.
TOLERANCE = 0.25
#: The transverse mode of a horizontal cylinder is stated up to this fill height over the diameter.
SHALLOW_FILL = 0.2
XI_1 = 1.8412


class TankSpec(BaseModel):
    """One tank: its propellant and its geometry (lengths in m, the cylinder's axis along body x)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    geometry: Literal["horizontal_cylinder", "vertical_cylinder", "sphere", "box"]
    propellant_mass_kg: float = Field(gt=0, le=1e7, allow_inf_nan=False)
    density_kg_m3: float = Field(gt=0, le=3e4, allow_inf_nan=False, description="kg/m³; osmium is 22 590")
    diameter_m: float | None = Field(default=None, gt=0, le=1e3, allow_inf_nan=False, description="cylinders")
    length_m: float | None = Field(
        default=None, gt=0, le=1e3, allow_inf_nan=False, description="horizontal cylinder (its axis) and box: along x"
    )
    width_m: float | None = Field(default=None, gt=0, le=1e3, allow_inf_nan=False, description="box: along y")
    position_x_m: float | None = Field(
        default=None,
        description="the propellant's centroid ahead of the pitch axis (the point the moments are taken about), "
        "body x forward, m; with it, the total mass that Fsz's s² term implies is checked",
    )
    note: str = ""

    @model_validator(mode="after")
    def _dimensions(self) -> TankSpec:
        if self.position_x_m is not None and (not np.isfinite(self.position_x_m) or self.position_x_m == 0):
            raise ValueError("position_x_m must be a finite, non-zero distance: at x = 0 Fsz carries no mass")
        needed = {
            "horizontal_cylinder": ("diameter_m", "length_m"),
            "vertical_cylinder": ("diameter_m",),
            "sphere": ("diameter_m",),
            "box": ("length_m", "width_m"),
        }[self.geometry]
        missing = [name for name in needed if getattr(self, name) is None]
        if missing:
            raise ValueError(f"a {self.geometry} needs {', '.join(missing)}")
        if self.fill_height_m() is None:
            raise ValueError("the propellant does not fit in the tank (mass / density exceeds its volume)")
        return self

    @property
    def volume_m3(self) -> float:
        return self.propellant_mass_kg / self.density_kg_m3

    def _size(self, name: str) -> float:
        """A dimension the geometry has (validated present), in m."""
        value = getattr(self, name)
        assert value is not None, name
        return float(value)

    def _segment_angle(self) -> float | None:
        """θ of the circular segment the liquid fills in a horizontal cylinder, A = R²(θ − sin θ)/2,
        by bisection (θ − sin θ increases on [0, 2π]); None if the liquid does not fit."""
        radius, area = self._size("diameter_m") / 2, self.volume_m3 / self._size("length_m")
        if area >= np.pi * radius**2:
            return None
        target, low, high = 2 * area / radius**2, 0.0, 2 * np.pi
        for _ in range(60):  # 2π/2⁶⁰: below a double's resolution of θ
            middle = (low + high) / 2
            low, high = (middle, high) if middle - np.sin(middle) < target else (low, middle)
        return (low + high) / 2

    def fill_height_m(self) -> float | None:
        """h, from the propellant's volume and the geometry; None if it does not fit."""
        if self.geometry == "horizontal_cylinder":
            theta = self._segment_angle()
            return None if theta is None else self._size("diameter_m") / 2 * (1 - float(np.cos(theta / 2)))
        if self.geometry == "vertical_cylinder":
            return self.volume_m3 / (np.pi * (self._size("diameter_m") / 2) ** 2)
        if self.geometry == "sphere":
            return self._cap_height()
        return self.volume_m3 / (self._size("length_m") * self._size("width_m"))

    def _cap_height(self) -> float | None:
        """h of the spherical cap the liquid fills, V = π h² (3R − h)/3, by bisection (V increases
        with h on [0, 2R]); None if the liquid does not fit."""
        radius = self._size("diameter_m") / 2
        if self.volume_m3 >= 4 / 3 * np.pi * radius**3:
            return None
        low, high = 0.0, 2 * radius
        for _ in range(60):
            middle = (low + high) / 2
            low, high = (
                (middle, high) if np.pi * middle**2 * (3 * radius - middle) / 3 < self.volume_m3 else (low, middle)
            )
        return (low + high) / 2


class TankFile(BaseModel):
    """A tank file: a name, where its numbers come from, and the tanks by name."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = ""
    sources: str = ""
    tanks: dict[str, TankSpec]


def load_tanks(path: str | os.PathLike[str]) -> TankFile:
    """Read and validate a tank file (YAML or JSON).

    Raises
    ------
    DataError
        naming the file and the field, for a missing or invalid file.
    """
    return load_yaml_document(path, TankFile)


@dataclass(frozen=True)
class ClassicalMode:
    """The classical first slosh mode of a tank under a motion: ω₁ (rad/s), m₁ (kg), the fill
    height (m), and the formula used, with its reference."""

    omega_rad_s: float
    slosh_mass_kg: float
    fill_height_m: float
    formula: str


def _canal(length: float, depth: float, mass: float) -> tuple[float, float]:
    ratio = np.tanh(np.pi * depth / length)
    return float(np.sqrt(np.pi * GRAVITY / length * ratio)), float(mass * 8 * length / (np.pi**3 * depth) * ratio)


def classical_first_mode(tank: TankSpec, motion: str) -> ClassicalMode | None:
    """The first mode of ``tank`` rocked in ``motion`` (pitch: slosh along x; roll: along y) by
    the formulas above; None where none applies (a deep transverse fill of a horizontal cylinder,
    a deep fill of a sphere)."""
    h, mass = tank.fill_height_m(), tank.propellant_mass_kg
    assert h is not None  # validated
    if tank.geometry == "box":
        omega, slosh = _canal(tank._size("length_m" if motion == "pitch" else "width_m"), h, mass)
        return ClassicalMode(omega, slosh, h, "rectangular tank, first mode (SP-106 ch. 6; Ibrahim 2005 §1.3)")
    radius = tank._size("diameter_m") / 2
    if tank.geometry == "vertical_cylinder":
        ratio = np.tanh(XI_1 * h / radius)
        omega = float(np.sqrt(XI_1 * GRAVITY / radius * ratio))
        slosh = float(mass * 2 * radius / (XI_1 * (XI_1**2 - 1) * h) * ratio)
        return ClassicalMode(omega, slosh, h, "upright circular cylinder, first mode (SP-106 ch. 6)")
    if tank.geometry == "sphere":
        if h > SHALLOW_FILL * 2 * radius:
            return None
        return ClassicalMode(float(np.sqrt(GRAVITY / radius)), mass, h, "sphere, low-fill limit g/R (Budiansky 1960)")
    if motion == "pitch":
        theta = tank._segment_angle()
        assert theta is not None
        width = 2 * radius * np.sin(theta / 2)
        mean_depth = tank.volume_m3 / tank._size("length_m") / width
        omega, slosh = _canal(tank._size("length_m"), mean_depth, mass)
        return ClassicalMode(
            omega,
            slosh,
            h,
            f"horizontal cylinder along its axis: a canal of mean depth {mean_depth:.3g} m (Dodge 2000 ch. 3)",
        )
    if h > SHALLOW_FILL * 2 * radius:
        return None
    return ClassicalMode(
        float(np.sqrt(GRAVITY / radius)),
        mass,
        h,
        "horizontal cylinder across its axis, low-fill limit g/R (Budiansky 1960)",
    )
