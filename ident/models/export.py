"""Exports of a model for the tools engineers use: python-control, scipy, MATLAB, state space.

Delays. python-control and scipy have no delay element, so :math:`e^{-\\tau s}` becomes a
diagonal Padé approximation of a chosen order N, in series with the rational part; the export
states the largest relative error of the whole response over a frequency range. MATLAB keeps
the exact delay (``'InputDelay'``).

Improper models. A numerator of higher order than the denominator (Fsz = 1183 s² − 722.3) has
no state-space realisation: python-control's ``tf2ss`` refuses it. The export splits
:math:`N/D = E(s) + R(s)/D(s)` by polynomial division. The proper part :math:`R/D` (with its
feedthrough) gets the realisation (A, B, C, D); the polynomial part
:math:`E(s) = \\sum_{k \\ge 1} e_k s^k` is returned as *input-derivative gains*, so that

.. math:: y = C x + D u + \\sum_{k\\ge1} e_k\\, u^{(k)}, \\qquad \\dot x = A x + B u .

For an attitude input these derivatives are states the flight model already has (θ̇ = q).

High orders. A model with a parallel form gets the block-diagonal realisation of its sections,
which keeps every digit where num/den of an 18-pole model keep about 11. A proper one is
exported to python-control and MATLAB in that form too; python-control and MATLAB ``tf`` hold
an improper one only as num/den.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ident.errors import ModelSpecError, PadeWarning

if TYPE_CHECKING:  # the models import this module: their types are only named here
    from ident.models.mechanical import MechanicalModel
    from ident.models.transfer_function import TransferFunction

#: The band (rad/s) on which a Padé approximation is chosen and bounded when the model has no
#: data band: half of 0.5 to twice 10 rad/s, the slosh and short-period band with margin.
DEFAULT_OMEGA_RANGE = (0.25, 20.0)

ExportFormat = Literal["control", "scipy", "matlab", "statespace"]
EXPORT_FORMATS: tuple[str, ...] = ("control", "scipy", "matlab", "statespace")


@dataclass(frozen=True)
class StateSpace:
    """A realisation of :math:`e^{-\\tau s}N/D` with input-derivative gains (see the module doc)."""

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    input_derivative_gains: NDArray[np.float64]  # e_1, e_2, … for u', u'', …
    delay_s: float

    def freqresp(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """Response of the realisation, for round-trip checks."""
        s = 1j * np.asarray(omega, dtype=float)
        n = self.A.shape[0]
        response = np.array(
            [
                (self.C @ np.linalg.solve(si * np.eye(n) - self.A, self.B)).item() if n else 0.0
                for si in np.atleast_1d(s)
            ],
            dtype=complex,
        )
        response = response + self.D.item()
        for k, gain in enumerate(self.input_derivative_gains, start=1):
            response = response + gain * s**k
        return response * np.exp(-s * self.delay_s)


def split_improper(model: TransferFunction) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(E, R)``: polynomial part and remainder of :math:`N/D`, descending powers."""
    if model.num_order < model.den_order:
        return np.zeros(1), model.num.copy()
    quotient, remainder = np.polydiv(model.num, model.den)
    return np.atleast_1d(quotient), np.atleast_1d(remainder)


def _modal(model: TransferFunction) -> StateSpace:
    """Block-diagonal realisation of a parallel form: one companion block per section.

    :math:`(b_1 s + b_0)/(s^2 + a_1 s + a_0)` gets :math:`A = [[0, 1], [-a_0, -a_1]]`,
    :math:`B = [0, 1]^T`, :math:`C = [b_0, b_1]`; :math:`b_0/(s + c)` gets A = −c, B = 1, C = b₀.
    Each block is as well conditioned as its section, whatever the order of the model.
    """
    parallel = model.parallel
    blocks, inputs, outputs = [], [], []
    for b, a in parallel.sections:
        if a.size == 3:
            blocks.append(np.array([[0.0, 1.0], [-a[2], -a[1]]]))
            inputs += [0.0, 1.0]
            outputs += list(np.pad(b, (2 - b.size, 0))[::-1])
        else:
            blocks.append(np.array([[-a[1]]]))
            inputs.append(1.0)
            outputs.append(float(b[-1]))
    from scipy.linalg import block_diag  # here: the model imports this module, and scipy is slow to load

    a_matrix = block_diag(*blocks) if blocks else np.zeros((0, 0))
    polynomial = parallel.polynomial[::-1]  # e_0, e_1, …
    return StateSpace(
        a_matrix, np.array(inputs).reshape(-1, 1), np.array(outputs).reshape(1, -1),
        np.array([[polynomial[0]]]), polynomial[1:].copy(), model.delay_s,
    )  # fmt: skip


def exports_as_state_space(model: TransferFunction) -> bool:
    """Whether python-control and MATLAB get the block-diagonal state space of ``model`` rather
    than num/den: a proper model with a parallel form (see the module doc)."""
    return model.parallel is not None and model.num_order <= model.den_order


def state_space(model: TransferFunction) -> StateSpace:
    """A realisation of any model, proper or not (see the module docstring).

    A model with a parallel form gets the block-diagonal realisation of :func:`_modal`; others
    the controllable canonical form of ``scipy.signal.tf2ss``.
    """
    from scipy import signal

    if model.parallel is not None:
        return _modal(model)
    quotient, remainder = split_improper(model)
    feedthrough = float(quotient[-1])
    derivative_gains = quotient[:-1][::-1].copy()  # e_1, e_2, …
    n = model.den_order
    if n == 0:
        empty = np.zeros((0, 0))
        return StateSpace(empty, np.zeros((0, 1)), np.zeros((1, 0)), np.array([[feedthrough]]), derivative_gains,
                          model.delay_s)  # fmt: skip
    a, b, c, d = signal.tf2ss(remainder if remainder.any() else [0.0], model.den)
    return StateSpace(a, b, c, d + feedthrough, derivative_gains, model.delay_s)


def pade_error(model: TransferFunction, order: int, omega: ArrayLike) -> float:
    """Largest relative error of the Padé-approximated model against the exact one on ``omega``."""
    import control

    num, den = control.pade(model.delay_s, order)
    w = np.asarray(omega, dtype=float)
    exact = model.freqresp(w)
    rational = type(model)(model.num, model.den, parallel=model.parallel).freqresp(w)
    approximated = rational * np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    return float(np.max(np.abs(approximated - exact) / np.abs(exact)))


PADE_TARGET = 1e-3
MAX_PADE_ORDER = 20


def pade_order_for(model: TransferFunction, omega: ArrayLike, target: float = PADE_TARGET) -> int:
    """The least Padé order whose relative error on ``omega`` is at most ``target`` (≤ 20)."""
    for order in range(1, MAX_PADE_ORDER + 1):
        if pade_error(model, order, omega) <= target:
            return order
    return MAX_PADE_ORDER


def pade_bound(model: TransferFunction, order: int, omega: ArrayLike) -> float:
    """:func:`pade_error` rounded up to 3 significant figures: a stated bound that stays a bound."""
    return _round_up(pade_error(model, order, omega))


def _round_up(value: float, digits: int = 3) -> float:
    """``value`` rounded up to ``digits`` significant figures, so a stated bound stays a bound."""
    if value <= 0:
        return 0.0
    scale = 10.0 ** (np.floor(np.log10(value)) - digits + 1)
    return float(np.ceil(value / scale) * scale)


def _array(values: ArrayLike) -> str:
    return "[" + ", ".join(repr(float(v)) for v in np.atleast_1d(values)) + "]"


def _matlab_matrix(matrix: NDArray[np.float64]) -> str:
    return "[" + "; ".join(" ".join(repr(float(v)) for v in row) for row in np.atleast_2d(matrix)) + "]"


#: A proper model in parallel form is exported as its block-diagonal state space, not as num/den.
MODAL_NOTE = (
    "block-diagonal state space of the parallel form, one block per section: it keeps every digit, "
    "where num/den of a high-order model keep about 11"
)


def export_text(
    model: TransferFunction,
    file_format: ExportFormat,
    omega_range: tuple[float, float],
    pade_order: int | None = None,
    description: str = "",
) -> str:
    """The model in ``file_format`` as text: a Python or MATLAB script, or JSON for state space.

    ``pade_order=None`` takes the least order whose error on ``omega_range`` is ≤ 10⁻³.
    """
    if file_format not in EXPORT_FORMATS:
        raise ModelSpecError(f"{{f}} must be one of {', '.join(EXPORT_FORMATS)}, got {file_format!r}", f="file_format")
    band = np.geomspace(*omega_range, 200)
    pade_note = ""
    if model.delay_s and pade_order is None:
        pade_order = pade_order_for(model, band)
    if model.delay_s and file_format in ("control", "scipy"):
        error = pade_bound(model, pade_order, band)
        pade_note = (
            f"Padé ({pade_order},{pade_order}) of e^(-{model.delay_s:.6g} s): largest relative error of the whole "
            f"response {error:.2e} on {omega_range[0]:.4g}–{omega_range[1]:.4g} rad/s"
        )
    header = f"# {description}\n" if description else ""
    modal = exports_as_state_space(model)
    if file_format == "control":
        lines = [header + "import control", ""]
        if modal:
            realisation = state_space(model)
            lines.append(f"# {MODAL_NOTE}")
            lines += [f"{name} = {json.dumps(getattr(realisation, name).tolist())}" for name in "ABCD"]
            lines.append("G = control.ss(A, B, C, D)")
        else:
            lines.append(f"G = control.tf({_array(model.num)}, {_array(model.den)})")
        if model.delay_s:
            lines += [f"# {pade_note}", f"G = G * control.tf(*control.pade({model.delay_s!r}, {pade_order}))"]
        return "\n".join(lines) + "\n"
    if file_format == "scipy":
        lines = [header + "import numpy as np", "from scipy import signal", ""]
        num, den = model.num, model.den
        if model.delay_s:
            import control

            p_num, p_den = control.pade(model.delay_s, pade_order)
            num, den = np.polymul(num, p_num), np.polymul(den, p_den)
            lines.append(f"# {pade_note} (multiplied into num and den)")
        if len(num) > len(den):  # TransferFunction holds it (freqresp, bode); lsim and step do not
            lines.append(
                "# improper (more zeros than poles): scipy's freqresp and bode take it, its lsim and step do not"
            )
        lines.append(f"G = signal.TransferFunction({_array(num)}, {_array(den)})")
        return "\n".join(lines) + "\n"
    if file_format == "matlab":
        comment = f"% {description}\n" if description else ""
        if modal:
            realisation = state_space(model)
            matrices = "".join(f"{name} = {_matlab_matrix(getattr(realisation, name))};\n" for name in "ABCD")
            return (
                f"{comment}% {MODAL_NOTE}; input in rad\n{matrices}"
                f"G = ss(A, B, C, D, 'InputDelay', {model.delay_s!r});\n"
            )
        return (
            f"{comment}% coefficients in descending powers of s; input in rad\n"
            f"G = tf({_array(model.num).replace(',', '')}, {_array(model.den).replace(',', '')}, "
            f"'InputDelay', {model.delay_s!r});\n"
        )
    realisation = state_space(model)
    return (
        json.dumps(
            {
                "description": description,
                "convention": "x' = A x + B u; y = C x + D u + sum_k input_derivative_gains[k-1] * d^k u/dt^k; "
                "u delayed by delay_s",
                "A": realisation.A.tolist(),
                "B": realisation.B.tolist(),
                "C": realisation.C.tolist(),
                "D": realisation.D.tolist(),
                "input_derivative_gains": realisation.input_derivative_gains.tolist(),
                "delay_s": realisation.delay_s,
            },
            indent=2,
        )
        + "\n"
    )


def pade_approximation(
    model: TransferFunction, pade_order: int | None = None, omega_range: tuple[float, float] = DEFAULT_OMEGA_RANGE
) -> tuple[NDArray[np.float64], NDArray[np.float64], int, float]:
    """Padé (n, n) approximation of the delay, :math:`e^{-\\tau s} \\approx P_n(s)/Q_n(s)`.

    ``pade_order=None`` takes the least n whose relative error of the whole model on
    ``omega_range`` (rad/s) is at most 10⁻³, as ``ident export`` does.

    Returns
    -------
    tuple
        ``(P, Q, n, bound)``: coefficients in descending powers of s, the order, and the
        largest relative error on ``omega_range``, rounded up.
    """
    import control

    band = np.geomspace(omega_range[0], omega_range[1], 400)
    if pade_order is None:
        pade_order = pade_order_for(model, band)
    if not 1 <= pade_order <= MAX_PADE_ORDER:
        raise ModelSpecError(
            f"pade_order must be 1 to {MAX_PADE_ORDER} (None chooses it); {pade_order} would drop or "
            "distort the delay: use TransferFunction(num, den) for the rational part alone"
        )
    num, den = control.pade(model.delay_s, pade_order)
    return np.asarray(num, float), np.asarray(den, float), pade_order, pade_bound(model, pade_order, band)


def _with_pade(
    model: TransferFunction, pade_order: int | None, omega_range: tuple[float, float]
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """(P, Q) of the delay, with a :class:`PadeWarning` stating the bound; None without a delay."""
    if model.delay_s == 0.0:
        if pade_order is not None and pade_order < 1:
            raise ModelSpecError(f"pade_order must be at least 1, got {pade_order}")
        return None
    p, q, order, bound = pade_approximation(model, pade_order, omega_range)
    warnings.warn(
        f"the delay e^(-{model.delay_s:.6g} s) is a Padé ({order},{order}) approximation: relative error of "
        f"the model ≤ {bound:.3g} on {omega_range[0]:g}–{omega_range[1]:g} rad/s",
        PadeWarning,
        stacklevel=4,
    )
    return p, q


def to_scipy(
    model: TransferFunction, pade_order: int | None = None, omega_range: tuple[float, float] = DEFAULT_OMEGA_RANGE
) -> Any:
    """The model as ``scipy.signal.TransferFunction``, improper models included.

    scipy has no delay element: a delay becomes a Padé approximation multiplied in series
    (:func:`pade_approximation`; ``pade_order=None`` chooses the order), with a
    :class:`PadeWarning` that states its error bound on ``omega_range``.
    """
    from scipy import signal

    num, den = model.num, model.den
    pade = _with_pade(model, pade_order, omega_range)
    if pade is not None:
        num, den = np.polymul(num, pade[0]), np.polymul(den, pade[1])
    return signal.TransferFunction(num, den)


def to_control(
    model: TransferFunction, pade_order: int | None = None, omega_range: tuple[float, float] = DEFAULT_OMEGA_RANGE
) -> Any:
    """The model as a python-control ``TransferFunction``, or ``StateSpace`` in parallel form.

    A proper model with a parallel form becomes the block-diagonal realisation of its
    sections (:func:`state_space`), which keeps every digit; num/den of
    an 18-pole model keep about 11. Improper models stay transfer functions. python-control
    has no delay element: a delay becomes a Padé approximation in series, as in
    :func:`to_scipy`.
    """
    import control

    if exports_as_state_space(model):
        realisation = state_space(model)
        rational = control.ss(realisation.A, realisation.B, realisation.C, realisation.D)
    else:
        rational = control.tf(model.num.tolist(), model.den.tolist())
    pade = _with_pade(model, pade_order, omega_range)
    if pade is None:
        return rational
    return rational * control.tf(pade[0].tolist(), pade[1].tolist())


def mechanical_to_control(model: MechanicalModel, tank: str, acceleration_feedthrough: bool = True) -> Any:
    """An equivalent mechanical model as a python-control ``StateSpace`` (see
    :meth:`ident.models.mechanical.MechanicalModel.state_space_matrices`), its signals named
    for ``control.interconnect``: inputs ``<alpha>``, ``<alpha>_dot`` and ``<alpha>_ddot``
    (``theta`` in pitch, ``phi`` in roll; rad, rad/s, rad/s²), outputs ``<tank>_<channel>``,
    states ``<tank>_q<k>`` and ``<tank>_q<k>_dot`` (m, m/s); python-control does not allow dots.

    The loads feel α̈ directly (the propellant's rigid inertia, and the rail's acceleration of
    the slosh masses): an airframe whose α̈ is its moment over its inertia then closes an
    algebraic loop, which ``control.interconnect`` refuses. With ``acceleration_feedthrough``
    False, that direct term (the D column of α̈, :meth:`MechanicalModel.acceleration_feedthrough`)
    is left out, for the airframe to add to its mass matrix: a moment D·α̈ on a body of
    inertia I is a body of inertia I − D.
    """
    import control

    a, b, c, d = model.state_space_matrices()
    if not acceleration_feedthrough:
        d = d.copy()
        d[:, 2] = 0.0
    angle = {"pitch": "theta", "roll": "phi"}[model.motion]
    states = [f"{tank}_q{k}{suffix}" for k in range(len(model.modes)) for suffix in ("", "_dot")]
    return control.ss(
        a,
        b,
        c,
        d,
        inputs=[angle, f"{angle}_dot", f"{angle}_ddot"],
        outputs=[f"{tank}_{channel}" for channel in model.channels],
        states=states,
        name=f"{tank}_{model.motion}_emm",
    )
