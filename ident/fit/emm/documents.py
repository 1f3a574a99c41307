"""The EMM engine's model documents: every channel of one tank under one motion, from one
mechanical model fitted jointly to them, one document each; each records the model (its
``emm`` block) and holds the transfer function it implies for its channel."""

from __future__ import annotations

import numpy as np

from ident.data.resolution import phase_sigma_rad
from ident.documents import source_document
from ident.errors import ModelSpecError
from ident.fit.band import Z_95, confidence_band_block
from ident.fit.emm.solve import LOCAL_SEARCHES, EmmFit, fit_emm
from ident.fit.group.model import ChannelData
from ident.fit.settings import FitSettings, ModelKind
from ident.fit.weighting import weighted_rows
from ident.models.document import (
    EmmBlock,
    EmmMode,
    EmmSettings,
    Estimate,
    FitInfo,
    MassBalance,
    ModelDocument,
    Parameter,
    PhysicalCheck,
)
from ident.models.mechanical import GRAVITY, ROLES
from ident.models.rounding import round_floats
from ident.models.tanks import TOLERANCE, TankSpec, classical_first_mode
from ident.source import DataSource

__all__ = ["fit_emm_documents"]


class _Estimates:
    """Values and standard errors of the fit's parameters and of quantities derived from them,
    by the delta method on the joint covariance."""

    def __init__(self, fit: EmmFit) -> None:
        self.index = {name: i for i, name in enumerate(fit.names)}
        self.values, self.covariance = fit.values, fit.covariance

    def value(self, name: str) -> float:
        return float(self.values[self.index[name]])

    def derived(self, value: float, gradient: dict[str, float]) -> Estimate:
        if self.covariance is None:
            return Estimate(value=value)
        g = np.zeros(self.values.size)
        for name, d in gradient.items():
            g[self.index[name]] = d
        return Estimate(value=value, stderr=float(np.sqrt(max(g @ self.covariance @ g, 0.0))))

    def __call__(self, name: str) -> Estimate:
        return self.derived(self.value(name), {name: 1.0})


def _mode_block(estimates: _Estimates, k: int, levers: dict[str, str]) -> EmmMode:
    m, w, z = (estimates.value(f"{n}[{k}]") for n in ("mass_kg", "omega_n_rad_s", "zeta"))
    names = {"m": f"mass_kg[{k}]", "w": f"omega_n_rad_s[{k}]", "z": f"zeta[{k}]"}
    lever_estimates = {}
    for channel, product in levers.items():
        mh = estimates.value(product)
        lever_estimates[channel] = estimates.derived(mh / m, {product: 1.0 / m, names["m"]: -mh / m**2})
    return EmmMode(
        mass_kg=estimates(names["m"]),
        omega_n_rad_s=estimates(names["w"]),
        zeta=estimates(names["z"]),
        spring_n_per_m=estimates.derived(m * w**2, {names["m"]: w**2, names["w"]: 2.0 * m * w}),
        damping_n_s_per_m=estimates.derived(
            2.0 * z * m * w, {names["z"]: 2.0 * m * w, names["m"]: 2.0 * z * w, names["w"]: 2.0 * z * m}
        ),
        depth_below_pivot_m=estimates(f"depth_m[{k}]"),
        levers_m=lever_estimates,
        pendulum_length_m=GRAVITY / w**2,
    )


def _unresolved(block: EmmBlock) -> list[str]:
    """The slosh parameters whose 95 % interval holds zero: the data do not resolve them."""
    found = []
    for k, mode in enumerate(block.modes):
        for label, estimate in (("mass_kg", mode.mass_kg), ("zeta", mode.zeta)):
            if estimate.stderr is not None and abs(estimate.value) <= Z_95 * estimate.stderr:
                found.append(
                    f"mode {k + 1}: {label} = {estimate.value:.4g} ± {estimate.stderr:.2g} (1σ) is not resolved by the "
                    "data: its 95 % interval holds 0"
                )
    return found


def _check(quantity: str, fitted: float, expected: float, basis: str) -> PhysicalCheck:
    ratio = fitted / expected
    return PhysicalCheck(
        quantity=quantity,
        fitted=fitted,
        expected=expected,
        ratio=ratio,
        flagged=abs(ratio - 1) > TOLERANCE,
        basis=basis,
    )


def physical_checks(block: EmmBlock, spec: TankSpec) -> list[PhysicalCheck]:
    r"""The first mode against the classical one of the tank's geometry
    (:func:`ident.models.tanks.classical_first_mode`), the slosh masses against the propellant
    and, where the tank file gives the tank's position x, the total mass :math:`B/x` that the s²
    term of Fsz implies (:math:`F_{sz} = B s^2 + \dots`, :math:`B = M x`) against the propellant M."""
    checks = []
    first = block.modes[0]
    classical = classical_first_mode(spec, block.motion)
    if classical is not None:
        checks.append(_check("omega_n_rad_s[0]", first.omega_n_rad_s.value, classical.omega_rad_s, classical.formula))
        checks.append(_check("mass_kg[0]", first.mass_kg.value, classical.slosh_mass_kg, classical.formula))
    total = sum(mode.mass_kg.value for mode in block.modes)
    held = _check("slosh mass, all modes", total, spec.propellant_mass_kg, "the propellant the tank file states")
    checks.append(held.model_copy(update={"flagged": held.ratio > 1 + TOLERANCE}))  # less is allowed: a fixed part
    inertia = block.rigid.get("Fsz", {}).get("s^2")
    if inertia is not None and spec.position_x_m is not None:
        # Fsz = B s² + …, B = M x: the whole propellant, frozen and sloshing, at the tank file's x
        checks.append(
            _check(
                "total mass from Fsz's s² term / position_x_m",
                inertia.value / spec.position_x_m,
                spec.propellant_mass_kg,
                f"the propellant the tank file states, its centroid at x = {spec.position_x_m:g} m",
            )
        )
    return checks


def mass_balance(estimates: _Estimates, n_modes: int, motion: str, names: list[str], propellant: float) -> MassBalance:
    """The fixed mass and the centroid implied by the rigid terms, for a propellant mass M (kg):
    pitch Fsx = −A s² + …, roll Fsy = A s² + … with A = M z̄; pitch Fsz = B s² + … with B = M x̄."""
    masses = {f"mass_kg[{k}]": 1.0 for k in range(n_modes)}
    slosh = sum(estimates.value(name) for name in masses)
    force = next((n for n in names if ROLES[motion][n] == "slosh_force"), None)
    depth = None
    if force is not None:
        sign = -1.0 if motion == "pitch" else 1.0  # the s² coefficient is −A in pitch, +A in roll
        coefficient = f"rigid[{force}][s^2]"
        depth = estimates.derived(sign * estimates.value(coefficient) / propellant, {coefficient: sign / propellant})
    normal = next((n for n in names if ROLES[motion][n] == "normal_force"), None)
    ahead = None
    if normal is not None:
        coefficient = f"rigid[{normal}][s^2]"
        ahead = estimates.derived(estimates.value(coefficient) / propellant, {coefficient: 1.0 / propellant})
    return MassBalance(
        propellant_mass_kg=propellant,
        slosh_mass_kg=estimates.derived(slosh, masses),
        fixed_mass_kg=estimates.derived(propellant - slosh, {name: -1.0 for name in masses}),
        centroid_x_m=ahead,
        centroid_depth_m=depth,
    )


def emm_block(fit: EmmFit, tank: str, motion: str, names: list[str], spec: TankSpec | None = None) -> EmmBlock:
    """The ``emm`` block of a fit, every float rounded as the documents write them; with the
    tank's ``spec``, its physical checks."""
    estimates = _Estimates(fit)
    n_modes = len(fit.model.modes)
    modes = []
    for k in range(n_modes):
        levers = {
            n: (
                f"mass_x_depth_kg_m[{k}][{n}]"
                if ROLES[motion][n] == "slosh_moment"
                else f"mass_x_position_kg_m[{k}][{n}]"
            )
            for n in names
            if ROLES[motion][n] in ("slosh_moment", "yaw_moment")
        }
        modes.append(_mode_block(estimates, k, levers))
    rigid = {n: {f"s^{p}": estimates(f"rigid[{n}][s^{p}]") for p in fit.model.rigid[n]} for n in names}
    block = EmmBlock(
        tank=tank,
        motion=motion,
        channels=names,
        roles={n: ROLES[motion][n] for n in names},
        modes=modes,
        rigid=rigid,
        physical=not fit.problems,
        problems=list(fit.problems),
    )
    block = EmmBlock.model_validate(round_floats(block.model_dump(mode="json", by_alias=True)))
    block = block.model_copy(update={"problems": [*block.problems, *_unresolved(block)]})
    if spec is None:
        return block
    balance = mass_balance(estimates, n_modes, motion, names, spec.propellant_mass_kg)
    checked = block.model_copy(
        update={"tank_spec": spec, "checks": physical_checks(block, spec), "mass_balance": balance}
    )
    return EmmBlock.model_validate(round_floats(checked.model_dump(mode="json", by_alias=True)))


def _parameters(block: EmmBlock, channel: str) -> list[Parameter]:
    """The parameters that shape ``channel``: each mode's, its lever, and the channel's rigid terms."""
    parameters = []
    for k, mode in enumerate(block.modes):
        quantities = [("mass_kg", mode.mass_kg), ("omega_n_rad_s", mode.omega_n_rad_s), ("zeta", mode.zeta)]
        quantities.append(("depth_below_pivot_m", mode.depth_below_pivot_m))
        if channel in mode.levers_m:
            quantities.append((f"lever_m[{channel}]", mode.levers_m[channel]))
        parameters += [Parameter(name=f"{n}[{k}]", value=e.value, stderr=e.stderr) for n, e in quantities]
    parameters += [
        Parameter(name=f"rigid[{power}]", value=e.value, stderr=e.stderr) for power, e in block.rigid[channel].items()
    ]
    return parameters


def fit_emm_documents(
    source: DataSource, tank: str, motion: str, settings: FitSettings | None = None
) -> list[ModelDocument]:
    """Fit ``tank`` under ``motion`` as an equivalent mechanical model (:mod:`ident.fit.emm.solve`),
    jointly to its channels; one document each.

    Each document's num/den are computed from the model's parameters as written in its ``emm``
    block, and kept to every digit (not rounded to 6 significant digits as fitted rational
    models are), so that the block's state space and the document's transfer function agree
    to round-off.
    """
    settings = settings or FitSettings(kind=ModelKind.EMM)
    names = source.group_channels(tank, motion)
    step = source.phase_step_deg()
    sigma = phase_sigma_rad(step)
    channels = [
        ChannelData(*weighted_rows(source.rows(tank, n), settings.weighting, settings.user_weights, sigma), sigma)
        for n in names
    ]
    fit = fit_emm(motion, names, channels, settings.slosh_modes, settings.options.search_effort)
    if settings.slosh_modes > 1 and fit.problems:  # more modes are worth having only as propellant
        raise ModelSpecError(
            f"{source.path}: {tank}/{motion} has no physical fit with {settings.slosh_modes} slosh modes ("
            + "; ".join(fit.problems)
            + "): the 1-mode model stands (fit without {m})",
            m="slosh_modes",
        )
    spec = settings.tanks.tanks.get(tank) if settings.tanks is not None else None
    block = emm_block(fit, tank, motion, names, spec)
    model = block.mechanical_model()
    documents = []
    for name in names:
        transfer_function = model.transfer_function(name)
        info = FitInfo(
            kind=ModelKind.EMM.value,
            phase_step_deg=step,
            output_amplitude_step=source.amplitude_step(),
            method="emm",
            refined=True,
            weighting=settings.weighting,
            num_order=transfer_function.num_order,
            den_order=transfer_function.den_order,
            settings=EmmSettings(
                modes=settings.slosh_modes,
                search=f"variable projection over (ωn, ζ, Z) per mode: grid starts, "
                f"{LOCAL_SEARCHES * settings.options.search_effort} short bounded "
                "Levenberg–Marquardt searches, the best physical one converged",
                starts=fit.starts,
                search_effort=settings.options.search_effort,
            ),
            success=fit.converged,
            message="converged local search" if fit.converged else "the local search stopped before it converged",
            parameters=_parameters(block, name),
            confidence_band=confidence_band_block(fit.bands[name]),
            warnings=list(block.problems),
        )
        documents.append(source_document(transfer_function, source, tank, name, fit=info, emm=block, exact=True))
    return documents
