"""The downstream analyses as library calls, one per command: resultant moments and FSC models."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ident._files import sha256_of_file
from ident.analysis.fsc import FscFit, fit_fsc
from ident.analysis.records import ResultantRecord, checked
from ident.analysis.resultant import (
    CHANNELS,
    Axis,
    MeasuredChannel,
    Vehicle,
    destabilising_bands,
    implied_lever_arm,
    load_vehicle,
    local_maxima,
    measured_resultant,
    resultant_response,
    resultant_weights,
    susceptible_frequency,
)
from ident.data.harmonic import complex_response, frequency_means
from ident.data.resolution import imaginary_part_interval
from ident.data.schema import COLUMNS
from ident.documents import model_document
from ident.errors import DataError, ModelSpecError
from ident.fit.channel.optimize import fit_rational
from ident.fit.channel.structure import Structure
from ident.fit.delay import FREE
from ident.fit.settings import FitOptions
from ident.metrics import relative_error
from ident.models.document import (
    FitInfo,
    ModelDocument,
    Parameter,
    Provenance,
    load_models,
)
from ident.models.transfer_function import TransferFunction
from ident.shipped import recorded_path
from ident.source import DataSource
from ident.version import __version__

RESULTANT_CHANNEL = {"pitch": "G_Ms", "roll": "G_Ls"}
#: The band (rad/s) and grid of ``ident resultant`` and of the report's damping section: one
#: grid, so that both find the same destabilising bands.
DAMPING_BAND = (0.8, 4.0)
DAMPING_POINTS = 300


def damping_grid(band: tuple[float, float] = DAMPING_BAND) -> np.ndarray:
    """The frequencies (rad/s) at which the resultant and its damping are evaluated."""
    return np.geomspace(band[0], band[1], DAMPING_POINTS)


#: Where the CFD means' Im G is below this fraction of |G|, its sign is not a finding.
CLEAR_IMAGINARY = 0.05
#: A vehicle position further than this from the lever arm implied by Fsz is warned about.
LEVER_ARM_TOLERANCE = 0.10


def split_bands(
    bands: list[tuple[float, float]], data_band: tuple[float, float]
) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """The parts of ``bands`` inside the data band, and those outside it (extrapolated)."""
    inside, outside = [], []
    low, high = data_band
    for a, b in bands:
        if min(b, high) > max(a, low):
            inside.append((max(a, low), min(b, high)))
        outside += [(a, min(b, low))] if a < low else []
        outside += [(max(a, high), b)] if b > high else []
    return inside, outside


def means_by_channel(vehicle: Vehicle, source: DataSource, axis: Axis) -> dict[tuple[str, str], MeasuredChannel]:
    """The per-frequency complex means of every channel of ``axis`` of the vehicle's tanks that
    ``source`` has."""
    measured = {}
    available = set(source.channels())
    for name in vehicle.tanks:
        for channel in CHANNELS[axis]:
            if (name, channel) not in available:
                continue
            rows = source.rows(name, channel)
            means = frequency_means(rows)
            unit = str(rows["output_unit"].iloc[0])
            measured[name, channel] = MeasuredChannel(
                channel, means["omega_rad_s"].to_numpy(float), means["G"].to_numpy(complex), unit
            )
    return measured


def data_checks(
    vehicle: Vehicle, models: dict[tuple[str, str], ModelDocument], source: DataSource, axis: Axis
) -> dict[str, Any]:
    """What the CFD data themselves say, beside the models: the data band of the contributing
    channels, the damping from the per-frequency means with the same geometry, and the lever arms
    implied by Fsz (pitch), each with its warnings.

    The contributing models must have been fitted on ``source`` (:func:`ident.models.document.load_models`
    checks it).
    """
    measured = means_by_channel(vehicle, source, axis)
    lows = [min(m.values) for m in measured.values()]
    highs = [max(m.values) for m in measured.values()]
    warnings = []
    rows = []
    contributing = source.table[source.table["channel"].isin(CHANNELS[axis])
                                & source.table["tank"].isin(list(vehicle.tanks))]  # fmt: skip
    step = source.phase_step_deg()  # the file's grid, not a subset's coincidence
    weights = resultant_weights(vehicle, axis)
    data = measured_resultant(vehicle, measured, axis)  # None unless every channel has data
    if data is not None:
        model = resultant_response(vehicle, models, axis, data.omega)
        for k, w in enumerate(data.omega):
            ratio = abs(data.response[k].imag) / (abs(data.response[k]) or 1.0)
            clear = ratio > CLEAR_IMAGINARY
            # phases of exactly 0° or 180° give Im G = 0 to round-off: no sign to compare
            agree = bool(ratio < 1e-9 or np.sign(data.damping[k]) == np.sign(model.damping[k]))
            low, high = _data_damping_interval(weights, contributing, float(w), step)
            rows.append(
                {
                    "omega_rad_s": float(w),
                    "damping_model": float(model.damping[k]),
                    "damping_data": float(data.damping[k]),
                    "data_im_over_abs": float(ratio),
                    "signs_agree": agree,
                    "damping_data_low": low,
                    "damping_data_high": high,
                    "data_sign": "stabilising"
                    if high < 0
                    else "destabilising"
                    if low > 0
                    else "not resolved by the data",
                }
            )
            if not agree:
                clarity = "" if clear else f" (the data's Im G is below {CLEAR_IMAGINARY:.0%} of |G| there)"
                warnings.append(
                    f"at {w:.3g} rad/s the model's damping is {model.damping[k]:+.4g} but the CFD means give "
                    f"{data.damping[k]:+.4g} N·m·s/rad{clarity}"
                )
    lever_arms = []
    for name, tank in vehicle.tanks.items():
        fsz = models.get((name, "Fsz"))
        implied = None if fsz is None or axis != "pitch" else implied_lever_arm(tank, fsz)
        if implied is None:
            continue
        deviation = (tank.position_m[0] - implied) / abs(implied)
        lever_arms.append({"tank": name, "position_x_m": tank.position_m[0], "implied_x_m": implied,
                           "deviation": deviation})  # fmt: skip
        if abs(deviation) > LEVER_ARM_TOLERANCE:
            warnings.append(
                f"tank {name}: the vehicle file puts it at x = {tank.position_m[0]:.3g} m, but the inertia term of its "
                f"Fsz model with {tank.propellant_mass_kg:g} kg gives x = {implied:.3g} m ({deviation:+.0%})"
            )
    data_band = (max(lows), min(highs)) if lows else None
    return {"data_band_rad_s": data_band, "damping_check": rows, "lever_arms": lever_arms, "warnings": warnings,
            "phase_step_deg": step, "assumptions_used": offset_assumptions(vehicle, axis, rows)}  # fmt: skip


def _data_damping_interval(
    weights: dict[tuple[str, str], float], rows: pd.DataFrame, omega: float, step_deg: float | None
) -> tuple[float, float]:
    """The range of the CFD means' equivalent damping at ``omega`` when each row's phase may be
    anywhere within half its grid step (:func:`ident.data.resolution.imaginary_part_interval`);
    the means' own value without a grid. ``weights`` are the resultant's (:func:`resultant_weights`)."""
    terms = []
    for (tank, channel), weight in weights.items():
        here = rows[(rows["tank"] == tank) & (rows["channel"] == channel) & np.isclose(rows["omega_rad_s"], omega)]
        responses = complex_response(here)
        terms += [(weight / responses.size, g) for g in responses]
    low, high = imaginary_part_interval(terms, np.deg2rad(step_deg / 2) if step_deg else 0.0)
    return low / omega, high / omega


def band_finding(rows: list[dict[str, Any]], low: float, high: float) -> str:
    """Whether a destabilising band (rad/s) of the model is a finding of the data: only where the
    data resolve the sign at every data frequency in it (``rows`` of :func:`data_checks`), and
    there is one."""
    rows = [r for r in rows if low <= r["omega_rad_s"] <= high]
    if rows and all(r.get("data_sign") == "destabilising" for r in rows):
        return "destabilising in the data too"
    unresolved = [r for r in rows if r.get("data_sign") != "destabilising"]
    if not unresolved:
        return "the model's interpolation between data frequencies"
    r = unresolved[0]
    return (
        f"not resolved by the data: at {r['omega_rad_s']:.3g} rad/s they allow "
        f"[{r['damping_data_low']:+.3g}, {r['damping_data_high']:+.3g}]"
    )


def offset_assumptions(vehicle: Vehicle, axis: Axis, rows: list[dict[str, Any]]) -> list[str]:
    """What follows from the vehicle file alone: each force that adds nothing to the resultant
    because of a zero lever arm in the file, and a damping that is zero at every frequency."""
    notes = []
    arm = {"pitch": "z", "roll": "y and z"}[axis]
    for (tank, channel), weight in resultant_weights(vehicle, axis).items():
        if channel.startswith("F") and weight == 0.0:
            position = vehicle.tanks[tank].position_m
            notes.append(
                f"{tank}/{channel} adds nothing to {RESULTANT_CHANNEL[axis]}: the vehicle file puts {tank} at "
                f"(x, y, z) = ({position[0]:g}, {position[1]:g}, {position[2]:g}) m, with a zero {arm} lever for it "
                "(see its assumptions); another offset would add it"
            )
    if notes and rows and all(abs(r["damping_model"]) < 1e-9 and abs(r["damping_data"]) < 1e-9 for r in rows):
        notes.append(
            "the damping is zero at every data frequency only because of those zero offsets: what remains of the "
            "resultant are loads that the CFD gives in phase with the attitude; it is not a finding about the vehicle"
        )
    return notes


def resultant_analysis(
    vehicle_path: str | os.PathLike[str],
    models_dir: str | os.PathLike[str],
    axis: Axis,
    band: tuple[float, float],
    modes: list[float] | None,
    structure: Structure,
    source: DataSource | None = None,
) -> dict[str, Any]:
    """The resultant moment over the band, its damping, the SSF and a rational fit, as a record.

    With the harmonic ``source`` the models were fitted to, the record also says what the data
    support (:func:`data_checks`): every band found outside the data band of the contributing
    channels is listed as extrapolated, never as a finding.
    """
    vehicle = load_vehicle(vehicle_path)
    models = load_models(models_dir)
    omega = damping_grid(band)
    resultant = resultant_response(vehicle, models, axis, omega)
    fit = fit_rational(omega, resultant.response, structure, FitOptions(uncertainty=False, polish=False))
    fitted = fit.model.freqresp(omega)
    record: dict[str, Any] = {
        "schema": "ident.resultant",
        "schema_version": 1,
        "axis": axis,
        "moment": RESULTANT_CHANNEL[axis],
        "conventions": "body axes x forward, y right, z down, origin at the CG; moments right-handed; "
        "M_q,eq = Im G(jω)/ω, > 0 destabilising",
        "vehicle": {
            "file": recorded_path(vehicle_path),
            "sha256": sha256_of_file(vehicle_path),
            "assumptions": vehicle.assumptions,
        },
        "models_dir": Path(models_dir).as_posix(),
        "ident_version": __version__,
        "omega_rad_s": omega.tolist(),
        "magnitude_N_m_per_rad": np.abs(resultant.response).tolist(),
        "phase_deg": np.degrees(np.angle(resultant.response)).tolist(),
        "damping_N_m_s_per_rad": resultant.damping.tolist(),
        "destabilising_bands_rad_s": destabilising_bands(omega, resultant.damping),
        "strongest_adverse_damping_rad_s": local_maxima(omega, resultant.damping),
        "rational_fit": {
            "num": fit.model.num.tolist(),
            "den": fit.model.den.tolist(),
            "delay_s": fit.model.delay_s,
            "num_order": structure.num_order,
            "den_order": structure.den_order,
            "rel_err_over_band": relative_error(resultant.response, fitted),
            "stable": fit.model.is_stable(),
        },
    }
    if source is not None:
        contributing = [key for key in models if key[0] in vehicle.tanks and key[1] in CHANNELS[axis]]
        load_models(models_dir, source, contributing)  # fitted on source, or an error that names the model
        checks = data_checks(vehicle, models, source, axis)
        record.update(checks)
        if checks["data_band_rad_s"] is not None:
            inside, outside = split_bands(record["destabilising_bands_rad_s"], checks["data_band_rad_s"])
            record["destabilising_bands_in_data_rad_s"] = inside
            record["destabilising_bands_extrapolated_rad_s"] = outside
    if modes:
        ssf, table = susceptible_frequency(resultant, modes)
        record["modes"] = table
        record["ssf_rad_s"] = ssf
    return checked(ResultantRecord, record)


def _document_from(
    model: TransferFunction, fit: FscFit, rows: pd.DataFrame, tank: str, channel: str, provenance: Provenance,
    settings: dict[str, Any],
) -> ModelDocument:  # fmt: skip
    structure = fit.result.structure
    info = FitInfo(
        kind="fsc",
        method="fsc",
        refined=True,
        weighting="unweighted",
        num_order=structure.num_order,
        den_order=structure.den_order,
        settings={
            **settings,
            "points_rad_s": fit.points_rad_s.tolist(),
            "in_band_rel_err": fit.in_band_rel_err,
            "interpolates": fit.interpolates,
            "unseen_rel_err": fit.unseen_rel_err,
            "out_of_band_max_rel_dev": fit.out_of_band_max_rel_dev,
            "candidates": [
                {"num_order": s.num_order, "den_order": s.den_order, "delay": s.delay, "rel_err": e}
                for s, e in fit.candidates
            ],
        },
        success=fit.result.success,
        message=fit.result.message,
        parameters=[Parameter(name=p.name, value=p.value, stderr=p.stderr) for p in fit.result.parameters],
    )
    return model_document(model, rows, tank, channel, provenance, fit=info)


def _select(available: np.ndarray, points: np.ndarray | None, band: tuple[float, float] | None) -> np.ndarray:
    if points is not None:
        chosen = []
        for p in points:
            match = available[np.abs(available - p) <= 1e-6 * p]
            if not match.size:
                raise DataError(
                    f"{{p}}: the data have no frequency {p} rad/s (they have {available.tolist()})", p="points"
                )
            chosen.append(match[0])
        return np.array(chosen)
    low, high = band  # type: ignore[misc]
    chosen = available[(available >= low) & (available <= high)]
    if chosen.size < 2:
        raise DataError(f"{{b}} {low}:{high} holds {chosen.size} data frequencies; FSC needs 2 or more", b="band")
    return chosen


def fsc_channel(
    source: DataSource,
    tank: str,
    channel: str,
    models_dir: str | os.PathLike[str],
    points: np.ndarray | None,
    band: tuple[float, float] | None,
    max_order: int,
    allow_delay: bool,
) -> ModelDocument:
    """FSC model of one channel from the complex means at the chosen data frequencies."""
    rows = source.rows(tank, channel)
    means = frequency_means(rows)
    available = means["omega_rad_s"].to_numpy(float)
    chosen = _select(available, points, band)
    g = means.set_index("omega_rad_s").loc[chosen, "G"].to_numpy(complex)
    full = load_models(models_dir).get((tank, channel))
    reference = None
    if full is not None:
        w_ref = np.geomspace(available.min(), available.max(), 200)
        reference = (w_ref, full.freqresp(w_ref))
    left = ~np.isin(available, chosen)
    unseen = (available[left], means["G"].to_numpy(complex)[left])
    fit = fit_fsc(chosen, g, max_order, allow_delay, reference, unseen)
    settings = {"reference_model": None if full is None else f"{Path(models_dir).as_posix()} {tank}/{channel}"}
    return _document_from(fit.result.model, fit, rows, tank, channel, source.provenance, settings)


def _rows_from(omega: np.ndarray, response: np.ndarray, axis: Axis, source: str) -> pd.DataFrame:
    """Harmonic rows (A = 1°) that hold a computed response, so metrics apply as to data."""
    amplitude = np.deg2rad(1.0)
    return pd.DataFrame(
        {
            "tank": "vehicle",
            "motion": axis,
            "input_amplitude_deg": 1.0,
            "omega_rad_s": omega,
            "channel": RESULTANT_CHANNEL[axis],
            "output_amplitude": np.abs(response) * amplitude,
            "output_phase_deg": np.degrees(np.angle(response)),
            "output_unit": "N*m",
            "source_table": source,
        },
        columns=list(COLUMNS),
    )


def fsc_of_resultant(
    vehicle: Vehicle,
    models: dict[tuple[str, str], ModelDocument],
    axis: Axis,
    points: np.ndarray,
    max_order: int,
    allow_delay: bool,
    source: DataSource | None,
) -> FscFit:
    """The FSC fit of the resultant at ``points``, scored from half the lowest to twice the highest
    point and, with ``source``, against the CFD means' resultant where it was not fitted.

    ``ident fsc --resultant`` and the report both call this, so they give the same model.
    """
    g = resultant_response(vehicle, models, axis, points).response
    w_ref = np.geomspace(points.min() / 2, points.max() * 2, 200)
    reference = (w_ref, resultant_response(vehicle, models, axis, w_ref).response)
    unseen = None
    data = None if source is None else measured_resultant(vehicle, means_by_channel(vehicle, source, axis), axis)
    if data is not None:
        left = ~np.isin(data.omega, points)
        unseen = (data.omega[left], data.response[left])
    return fit_fsc(points, g, max_order, allow_delay, reference, unseen)


def resultant_data_band(vehicle: Vehicle, source: DataSource, axis: Axis) -> tuple[float, float] | None:
    """The band (rad/s) in which every channel that contributes to the resultant has data."""
    measured = means_by_channel(vehicle, source, axis)
    if not measured:
        return None
    return max(min(m.values) for m in measured.values()), min(max(m.values) for m in measured.values())


def fsc_resultant(
    vehicle_path: str | os.PathLike[str],
    models_dir: str | os.PathLike[str],
    axis: Axis,
    points: np.ndarray | None,
    band: tuple[float, float] | None,
    max_order: int,
    allow_delay: bool,
    source: DataSource | None = None,
    allow_extrapolation: bool = False,
) -> tuple[ModelDocument, list[str]]:
    """FSC model of G_Ms or G_Ls from the full models' resultant at the points (or 4 in the band),
    with its warnings.

    With the harmonic ``source``, it is also scored against the resultant of the CFD means at the
    data frequencies that are not among its points, and points outside the band of those data
    are refused (the resultant there is the full models' extrapolation) unless
    ``allow_extrapolation``, which turns the refusal into a warning.
    """
    vehicle = load_vehicle(vehicle_path)
    models = load_models(models_dir)
    chosen = points if points is not None else np.geomspace(band[0], band[1], 4)  # type: ignore[index]
    warnings = []
    data_band = None if source is None else resultant_data_band(vehicle, source, axis)
    if data_band is not None:
        low, high = data_band
        outside = chosen[(chosen < low * (1 - 1e-9)) | (chosen > high * (1 + 1e-9))]
        if outside.size:
            where = ", ".join(f"{w:.4g}" for w in outside)
            message = (
                f"FSC points at {where} rad/s lie outside the data ({low:g}–{high:g} rad/s), where the resultant is "
                "the full models' extrapolation"
            )
            if not allow_extrapolation:
                raise ModelSpecError(message + ": narrow {b}/{p}, or add {a}", b="band", p="points",
                                     a="allow_extrapolation")  # fmt: skip
            warnings.append(message)
    fit = fsc_of_resultant(vehicle, models, axis, chosen, max_order, allow_delay, source)
    g = resultant_response(vehicle, models, axis, chosen).response
    rows = _rows_from(chosen, g, axis, f"resultant of {Path(models_dir).as_posix()}")
    provenance = Provenance(data_file=recorded_path(vehicle_path), data_sha256=sha256_of_file(vehicle_path),
                            ident_version=__version__)  # fmt: skip
    settings = {"vehicle": recorded_path(vehicle_path), "models_dir": Path(models_dir).as_posix(),
                "assumptions": vehicle.assumptions}  # fmt: skip
    return _document_from(
        fit.result.model, fit, rows, "vehicle", RESULTANT_CHANNEL[axis], provenance, settings
    ), warnings


def resultant_structure(num_order: int, den_order: int) -> Structure:
    return Structure(num_order, den_order, FREE)
