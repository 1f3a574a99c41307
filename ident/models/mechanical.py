r"""The equivalent mechanical model (EMM) of one tank under one motion, and the loads it implies.

Conventions
-----------
Body axes: x forward, y right, z down. The tank is rocked about an axis through the vehicle's
centre of gravity (the CFD's pivot): in pitch by θ (nose up positive, about +y), in roll by ϕ
(right wing down positive, about +x); α stands for either, in rad. Forces are in the tank's
axes (parallel to the body axes), moments about the tank's moment reference point P, fixed in
the tank; as in the CFD of Appendix B, the loads exclude the propellant's weight (a frozen
tank tilted statically feels no load). g is standard gravity, the CFD's.

The model (spring–mass form; NASA SP-106, Abramson 1966; Dodge 2000; Ibrahim 2005)
-----------------------------------------------------------------------------------
The propellant is a fixed (frozen) mass, rigid with the tank, and K slosh masses :math:`m_k`,
each on a spring :math:`k_k = m_k\omega_k^2` and a dashpot :math:`c_k = 2\zeta_k m_k\omega_k`
that let it slide along the slosh direction (x in pitch, y in roll) at a depth :math:`Z_k` below
the pivot. Projected on its rail, with :math:`q_k` the slosh coordinate (the mass's
displacement is :math:`\eta_k = -q_k` in pitch along x, :math:`+q_k` in roll along y),

.. math:: \ddot q_k + 2\zeta_k\omega_k\dot q_k + \omega_k^2 q_k = Z_k\ddot\alpha + g\,\alpha,
          \qquad q_k = D_k(s) H_k(s)\,\alpha,\quad D_k = Z_k s^2 + g,\quad
          H_k = \frac{1}{s^2 + 2\zeta_k\omega_k s + \omega_k^2}:

the tilt drives it through gravity (g α) and the rotation through the acceleration of the
rail (:math:`Z_k\ddot\alpha`). The load on the tank is minus the propellant's inertial force,
:math:`-\sum m_i a_i`, applied where each mass is, and its moment about P. To first order:

=========  ===================================================================================
pitch
Fsx        :math:`-A\,s^2 + \sum_k m_k s^2 D_k H_k`
Fsz        :math:`B\,s^2 + C`
Msy        :math:`-J\,s^2 + K + \sum_k m_k (h_k s^2 + g) D_k H_k`
roll
Fsy        :math:`A\,s^2 - \sum_k m_k s^2 D_k H_k`
Msx        :math:`-J\,s^2 + K + \sum_k m_k (h_k s^2 + g) D_k H_k`
Msz        :math:`-J_z s^2 + K_z - \sum_k m_k x_k s^2 D_k H_k`
=========  ===================================================================================

with :math:`h_k` the slosh mass's depth below P (the lever of the slosh force, whose moment
is :math:`h_k` times it; the :math:`g` term is the moment of the weight of the displaced mass)
and :math:`x_k` its position ahead of P (roll: the slosh force's yaw lever). The rigid terms
are what the fixed mass and the rigid motion of the slosh masses add: :math:`A = \sum_i m_i z_i`
(the propellant's first moment in depth about the pivot, kg·m), :math:`B = \sum_i m_i x_i`
(in x, kg·m: B = M·x for a tank of mass M at x ahead of the CG), J (kg·m²) the inertia about P
that moves rigidly, and the static stiffnesses C and K (N/rad, N·m/rad), which a frozen liquid
whose weight is excluded would not have: the fit keeps them, free, so that what the mechanical
part cannot explain does not bend it, and reports them.

The pendulum form is equivalent: a massless rod of length :math:`L_k = g/\omega_k^2`, hinged
:math:`L_k` above the slosh mass (at depth :math:`Z_k - L_k`), with a rotary damper
:math:`c_k L_k^2` at the hinge, swings by :math:`\psi_k = q_k/L_k` with
:math:`m_k L_k^2\ddot\psi_k + c_k L_k^2\dot\psi_k + m_k g L_k\psi_k = m_k L_k (Z_k\ddot\alpha + g\alpha)`,
the slosh equation above times :math:`m_k L_k`. The rod passes the mass's load to the hinge
together with the moment that load has about the hinge (the damper's torque included), so the
tank feels the same forces and the same moments about any point: m, ωn, ζ, Z and the levers
carry over unchanged (``tests/test_emm.py`` works it from the pendulum's own equations).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import ModelSpecError
from ident.models.transfer_function import TransferFunction

__all__ = ["CONVENTIONS", "GRAVITY", "ROLES", "MechanicalModel", "SloshMode", "channel_role", "dc_zeros"]

#: The conventions above in one line, written into every mechanical model's JSON.
CONVENTIONS = (
    "body axes x forward, y right, z down; rotation about the vehicle CG (pitch theta nose up +, roll phi right "
    "wing down +, rad); forces in the tank's axes, moments about the tank's moment reference point P; loads exclude "
    "the propellant's weight; spring-mass form, each slosh mass sliding along the slosh direction (x in pitch, y in "
    "roll) at depth Z below the pivot (ident.models.mechanical)"
)

#: Standard gravity, m/s² (the CFD's g).
GRAVITY = 9.80665

#: What each channel of a motion is to the model (see the table above): the force along the
#: slosh, the moment across it (about the horizontal axis of the motion), the roll's yaw
#: moment, and the pitch's normal force, which no slosh mass drives to first order.
ROLES: dict[str, dict[str, str]] = {
    "pitch": {"Fsx": "slosh_force", "Fsz": "normal_force", "Msy": "slosh_moment"},
    "roll": {"Fsy": "slosh_force", "Msx": "slosh_moment", "Msz": "yaw_moment"},
}
#: The sign of the slosh force in the table: +1 in pitch (Fsx), −1 in roll (Fsy).
FORCE_SIGN = {"pitch": 1.0, "roll": -1.0}
#: The powers of s of each role's rigid part (the slosh force has no static term: the weight
#: is excluded, so it vanishes at DC like s²).
RIGID_POWERS: dict[str, tuple[int, ...]] = {
    "slosh_force": (2,),
    "normal_force": (2, 0),
    "slosh_moment": (2, 0),
    "yaw_moment": (2, 0),
}


def dc_zeros(motion: str, channel: str) -> int:
    """The zeros at s = 0 that the physics gives ``channel``'s load under ``motion``: 2 for the
    slosh force (its rigid and slosh parts both go like s², the weight being excluded), else 0,
    also for a channel the model does not describe."""
    role = ROLES.get(motion, {}).get(channel)
    return 2 if role == "slosh_force" else 0


def channel_role(motion: str, channel: str) -> str:
    """The role of ``channel`` under ``motion`` (:data:`ROLES`).

    Raises
    ------
    ModelSpecError
        for a motion or a channel the mechanical model does not describe.
    """
    if motion not in ROLES:
        raise ModelSpecError(f"the mechanical model describes pitch and roll, not {motion!r}")
    if channel not in ROLES[motion]:
        raise ModelSpecError(
            f"the mechanical model of {motion} has channels {', '.join(ROLES[motion])}, not {channel!r}"
        )
    return ROLES[motion][channel]


@dataclass(frozen=True)
class SloshMode:
    """One slosh mass: m (kg), ωn (rad/s), ζ, its depth Z below the pivot (m), and its lever
    to P for each moment channel (m): the depth h for the moment across the slosh, the x
    position for the roll's yaw moment."""

    mass_kg: float
    omega_n: float
    zeta: float
    depth_m: float
    levers_m: dict[str, float] = field(default_factory=dict)

    @property
    def spring_n_per_m(self) -> float:
        """k = m ωn², N/m."""
        return self.mass_kg * self.omega_n**2

    @property
    def damping_n_s_per_m(self) -> float:
        """c = 2 ζ m ωn, N·s/m."""
        return 2.0 * self.zeta * self.mass_kg * self.omega_n

    @property
    def pendulum_length_m(self) -> float:
        """L = g/ωn², the length of the equivalent pendulum, m."""
        return GRAVITY / self.omega_n**2

    def drive(self, s: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """q/α = D(s) H(s) = (Z s² + g)/(s² + 2ζωn s + ωn²)."""
        return (self.depth_m * s**2 + GRAVITY) / (s**2 + 2.0 * self.zeta * self.omega_n * s + self.omega_n**2)


def lever_polynomial(motion: str, channel: str, mode: SloshMode) -> NDArray[np.float64]:
    """Λ(s), descending powers, such that the mode's share of the channel is Λ(s)·q: σ m s² for
    the slosh force, m (h s² + g) for the moment across it, −m x s² for the yaw moment, and
    three zeros for the normal force."""
    role = channel_role(motion, channel)
    m = mode.mass_kg
    if role == "slosh_force":
        return np.array([FORCE_SIGN[motion] * m, 0.0, 0.0])
    if role == "slosh_moment":
        return np.array([m * mode.levers_m[channel], 0.0, m * GRAVITY])
    if role == "yaw_moment":
        return np.array([-m * mode.levers_m[channel], 0.0, 0.0])
    return np.zeros(3)


@dataclass(frozen=True)
class MechanicalModel:
    """An EMM of one tank under one motion: its slosh modes and each channel's rigid part.

    ``rigid[channel]`` holds the channel's rigid polynomial by power of s (``{2: −A}`` for the
    pitch Fsx, ``{2: B, 0: C}`` for Fsz, ``{2: −J, 0: K}`` for a moment), in the channel's unit
    per rad.
    """

    motion: str
    modes: tuple[SloshMode, ...]
    rigid: dict[str, dict[int, float]]

    @property
    def channels(self) -> list[str]:
        return list(self.rigid)

    def _rigid_polynomial(self, channel: str) -> NDArray[np.float64]:
        terms = self.rigid[channel]
        coefficients = np.zeros(3)
        for power, value in terms.items():
            coefficients[2 - power] = value
        return coefficients

    def freqresp(self, channel: str, omega: ArrayLike) -> NDArray[np.complex128]:
        """The channel's response at ``omega`` (rad/s), in its unit per rad, from the physics."""
        s = 1j * np.asarray(omega, dtype=float)
        response = np.polyval(self._rigid_polynomial(channel), s).astype(complex)
        for mode in self.modes:
            response = response + np.polyval(lever_polynomial(self.motion, channel, mode), s) * mode.drive(s)
        return response

    def transfer_function(self, channel: str) -> TransferFunction:
        r"""The channel as N(s)/D(s): :math:`D = \prod_k (s^2 + 2\zeta_k\omega_k s + \omega_k^2)`,
        :math:`N = R(s) D(s) + \sum_k \Lambda_k(s)(Z_k s^2 + g)\prod_{j\ne k} d_j(s)`, over the modes
        that drive the channel (none drives the pitch Fsz: it is the polynomial R alone)."""
        modes = [m for m in self.modes if np.any(lever_polynomial(self.motion, channel, m))]  # Fsz carries none
        sections = [np.array([1.0, 2.0 * m.zeta * m.omega_n, m.omega_n**2]) for m in modes]
        den = np.array([1.0])
        for section in sections:
            den = np.polymul(den, section)
        num = np.polymul(self._rigid_polynomial(channel), den)
        for k, mode in enumerate(modes):
            term = np.polymul(lever_polynomial(self.motion, channel, mode), [mode.depth_m, 0.0, GRAVITY])
            for j, section in enumerate(sections):
                if j != k:
                    term = np.polymul(term, section)
            num = np.polyadd(num, term)
        return TransferFunction(num, den)

    def state_space_matrices(self) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        r"""(A, B, C, D) of the tank: states :math:`(q_k, \dot q_k)` per mode, inputs
        :math:`(\alpha, \dot\alpha, \ddot\alpha)`, outputs the channels in :attr:`channels`.

        With :math:`\ddot q_k = -\omega_k^2 q_k - 2\zeta_k\omega_k\dot q_k + g\alpha + Z_k\ddot\alpha`,
        a channel's :math:`\Lambda(s) q = \lambda_2\ddot q + \lambda_0 q` is a state output plus a
        feedthrough of α and α̈."""
        n = len(self.modes)
        a, b = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, 3))
        c, d = np.zeros((len(self.channels), 2 * n)), np.zeros((len(self.channels), 3))
        for k, mode in enumerate(self.modes):
            w, z = mode.omega_n, mode.zeta
            a[2 * k, 2 * k + 1] = 1.0
            a[2 * k + 1, 2 * k : 2 * k + 2] = [-(w**2), -2.0 * z * w]
            b[2 * k + 1] = [GRAVITY, 0.0, mode.depth_m]
        for row, channel in enumerate(self.channels):
            rigid = self._rigid_polynomial(channel)
            d[row] = [rigid[2], rigid[1], rigid[0]]
            for k, mode in enumerate(self.modes):
                lam2, _, lam0 = lever_polynomial(self.motion, channel, mode)
                w, z = mode.omega_n, mode.zeta
                c[row, 2 * k : 2 * k + 2] = [lam0 - lam2 * w**2, -2.0 * z * w * lam2]
                d[row] += [lam2 * GRAVITY, 0.0, lam2 * mode.depth_m]
        return a, b, c, d
