"""The HTML fit report: one self-contained page, figures inline as SVG, rendered with jinja2."""

from __future__ import annotations

import json
import os
import re
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jinja2
import numpy as np
from markupsafe import Markup

from ident._cache import cached_text
from ident._files import loads_json, write_text_atomic
from ident._parallel import available_cores, map_in_processes
from ident.analysis.resultant import Vehicle, destabilising_bands, load_vehicle, local_maxima, resultant_response
from ident.comparison import emm_fits, independent_fit, independent_fit_keys, shipped_independent_fits
from ident.errors import DataError, OutputError
from ident.models.document import ModelDocument, load_models
from ident.models.formatting import describe_roots, format_delay, format_number, format_transfer_function
from ident.models.tanks import TOLERANCE, TankFile
from ident.paper.documents import paper_documents
from ident.report.plots import blank_axes, bode, damping_plot, nyquist, svg_text
from ident.shipped import recorded_path
from ident.source import DataSource, load_source
from ident.version import __version__


def _html_number(value: float | None, digits: int) -> str:
    return "n/a" if value is None else format_number(value, digits, html=True)


def _roots(values: np.ndarray) -> list[dict[str, str]]:
    return [{"value": r, "natural": w, "damping": z} for r, w, z in describe_roots(values, html=True)]


#: What an SVG pasted into the page may not hold: scripts, event handlers, script URLs, or
#: foreign (HTML) content. matplotlib writes none of them; a planted figure would.
UNSAFE_SVG = re.compile(r"<\s*script|<\s*foreignObject|javascript:|\son[a-z]+\s*=", re.IGNORECASE)


def _safe_svg(text: str) -> bool:
    """An SVG figure fit to paste into the page (:data:`UNSAFE_SVG`)."""
    return text.lstrip().startswith(("<svg", "<?xml")) and UNSAFE_SVG.search(text) is None


def _structure_origin(fit: Any) -> str:
    """Where a fit's structure came from, in words (never a raw None)."""
    preset = getattr(fit.settings, "preset", None)
    if preset is not None:
        return "the paper's (Table 2)" if preset == "table2" else "the user's"
    return {"shared": "chosen by held-out prediction, per group", "emm": "the mechanical model's"}.get(
        fit.kind, str(fit.kind)
    )


def _figure(kind: str, inputs: list[str], draw: Callable[[], str]) -> str:
    """A figure from the cache or drawn, checked: whatever its source, nothing unsafe is embedded."""

    def drawn() -> str:
        text = draw()
        if not _safe_svg(text):
            raise OutputError(f"a {kind} figure holds content a report may not embed (a script or an event handler)")
        return text

    return cached_text(kind, inputs, drawn, valid=_safe_svg)


def _figures(task: tuple[Any, ModelDocument, ModelDocument | None, ModelDocument | None]) -> tuple[str, str]:
    """The Bode and Nyquist SVGs of one channel (a task for a worker process)."""
    rows, ours, paper, emm = task
    key = f"{ours.tank}-{ours.channel}"
    inputs = [rows.to_csv(index=False), ours.dumps(), paper.dumps() if paper else "", emm.dumps() if emm else ""]
    return (
        _figure("bode", inputs, lambda: svg_text(bode(rows, ours, paper, blank_axes("bode"), emm), f"{key}-bode")),
        _figure(
            "nyquist",
            inputs,
            lambda: svg_text(nyquist(rows, ours, paper, *blank_axes("nyquist"), emm=emm), f"{key}-nyquist"),
        ),
    )


def _vehicle_text(task: tuple[Any, ...]) -> str:
    """The vehicle section as JSON text, cached by everything it depends on (a task for a worker)."""
    vehicle, label, fitted, papers, source = task
    inputs = [label, vehicle.model_dump_json(), source.path, source.sha256, *(d.dumps() for d in fitted.values()),
              *(d.dumps() for d in papers.values())]  # fmt: skip
    return cached_text(
        "vehicle-section",
        inputs,
        lambda: json.dumps(_vehicle_section(vehicle, label, fitted, papers, source)),
        valid=_is_json_object,
    )


def _is_json_object(text: str) -> bool:
    try:
        return isinstance(loads_json(text, "cached vehicle section"), dict)
    except DataError:
        return False


def _report_task(task: tuple[str, Any]) -> Any:
    """One unit of the report's parallel work: a channel's figures, the vehicle section, or all
    the independent fits (in series, on one worker: lmfit's import, 0.4 s, is then paid once,
    not on every core)."""
    kind, item = task
    if kind == "figures":
        return _figures(item)
    if kind == "vehicle":
        return _vehicle_text(item)
    return [independent_fit(fit) for fit in item]


def _channel(paper: ModelDocument | None, ours: ModelDocument, figures: tuple[str, str]) -> dict[str, Any]:
    key = f"{ours.tank}-{ours.channel}"
    ratio = None
    if paper is not None and ours.metrics.rel_err_means > 0:
        ratio = paper.metrics.rel_err_means / ours.metrics.rel_err_means
    return {
        "id": key,
        "tank": ours.tank,
        "channel": ours.channel,
        "unit": f"{ours.output.unit.replace('*', '·')}/{ours.input.unit}",
        "paper": paper,
        "ours": ours,
        "paper_tf": format_transfer_function(paper.transfer_function, html=True) if paper else None,
        "ours_tf": format_transfer_function(ours.transfer_function, html=True),
        "improvement": ratio,
        "poles": _roots(ours.transfer_function.poles),
        "zeros": _roots(ours.transfer_function.zeros),
        "delay": format_delay(ours, html=True),
        "bode": figures[0],
        "nyquist": figures[1],
    }


def _environment() -> jinja2.Environment:
    environment = jinja2.Environment(
        loader=jinja2.PackageLoader("ident.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )
    environment.filters["ratio"] = lambda value: Markup("n/a" if value is None else f"{value:.2f}×")
    environment.filters["num"] = lambda value, digits=4: Markup(
        "n/a" if value is None else format_number(value, digits, html=True)
    )
    # None: undefined (R of a pure gain, r̄σ of one amplitude), which a "%" would dress as a number
    environment.filters["pct"] = lambda value: Markup(
        "undefined" if value is None else f"{format_number(value, 3, html=True)} %"
    )
    return environment


Models = dict[tuple[str, str], ModelDocument]


def _vehicle_section(vehicle: Vehicle, label: str, ours: Models, papers: Models, source: DataSource) -> dict[str, Any]:
    """Resultant pitch moment, its damping for our models and the paper's beside the CFD means',
    and an FSC model scored where it was not fitted."""
    # here, not at the top: the vehicle analysis loads scipy.optimize, which a report
    # without a vehicle does not need in its parent process
    from ident.analysis.commands import (
        CLEAR_IMAGINARY,
        band_finding,
        damping_grid,
        data_checks,
        fsc_of_resultant,
        split_bands,
    )
    from ident.analysis.fsc import REPORT_PITCH_FSC

    omega = damping_grid()
    moment_ours = resultant_response(vehicle, ours, "pitch", omega)
    moment_paper = resultant_response(vehicle, papers, "pitch", omega)
    bands_ours = destabilising_bands(omega, moment_ours.damping)
    bands_paper = destabilising_bands(omega, moment_paper.damping)
    checks = data_checks(vehicle, ours, source, "pitch")
    rows = checks["damping_check"]
    measured = (np.array([r["omega_rad_s"] for r in rows]), np.array([r["damping_data"] for r in rows]))
    figure = damping_plot(
        omega,
        {"ident models": moment_ours.damping, "paper's Table 2 models": moment_paper.damping},
        bands_ours,
        measured=measured if rows else None,
        data_band=checks["data_band_rad_s"],
    )
    plan = REPORT_PITCH_FSC
    points = np.array(plan.points_rad_s)
    fsc = fsc_of_resultant(vehicle, ours, "pitch", points, plan.max_order, plan.allow_delay, source)
    inside, outside = split_bands(bands_ours, checks["data_band_rad_s"]) if checks["data_band_rad_s"] else (
        bands_ours, [])  # fmt: skip
    clear = [r for r in rows if r["data_im_over_abs"] > CLEAR_IMAGINARY]
    table = source.table[source.table["tank"].isin(list(vehicle.tanks))]
    msy = table.loc[table["channel"] == "Msy", "output_phase_deg"]
    return {
        "checks": checks,
        "fsz_phases": sorted({f"{p:g}" for p in table.loc[table["channel"] == "Fsz", "output_phase_deg"]}),
        "msy_phase_range": [float(msy.min()), float(msy.max())] if msy.size else [0.0, 0.0],
        "data_stabilising": bool(clear) and all(r["damping_data"] < 0 for r in clear),
        "clear_share": CLEAR_IMAGINARY,
        "bands_ours_in_data": [(low, high, band_finding(rows, low, high)) for low, high in inside],
        "bands_ours_extrapolated": outside,
        "fsc_interpolates": fsc.interpolates,
        "fsc_unseen": fsc.unseen_rel_err,
        "file": label,
        "assumptions": vehicle.assumptions,
        "tanks": {name: tank.position_m for name, tank in vehicle.tanks.items()},
        "bands_ours": bands_ours,
        "bands_paper": bands_paper,
        "peaks_ours": local_maxima(omega, moment_ours.damping),
        "damping_svg": svg_text(figure, "vehicle-damping"),
        "fsc_tf": format_transfer_function(fsc.result.model, html=True),
        "fsc_points": points.tolist(),
        "fsc_in_band": fsc.in_band_rel_err,
        "fsc_outside": fsc.out_of_band_max_rel_dev,
    }


def _mechanical(emm: Models, fitted: Models, vehicle: Vehicle | None) -> list[dict[str, Any]]:
    """Per tank and motion: its mechanical model, each channel's fit error beside that of the
    shipped model, and the physical checks (masses, and against the vehicle file's propellant)."""
    groups: dict[tuple[str, str], dict[str, Any]] = {}
    for (tank, channel), document in emm.items():
        block = document.emm
        if block is None:
            continue
        entry = groups.get((tank, block.motion))
        if entry is None:
            entry = groups[(tank, block.motion)] = {"block": block, "rows": [], "checks": []}
            tank_file = vehicle.tanks.get(tank) if vehicle is not None else None
            propellant = tank_file.propellant_mass_kg if tank_file is not None else None
            slosh = sum(mode.mass_kg.value for mode in block.modes)
            if propellant is not None and not block.checks:  # the tank file's checks say it otherwise
                share = slosh / propellant
                flag = " (more than the tank holds: flagged)" if share > 1 + TOLERANCE else ""
                entry["checks"].append(
                    f"slosh mass {slosh:.4g} kg = {share:.0%} of the {propellant:g} kg of propellant the vehicle file "
                    f"states{flag}"
                )
            inertia = block.rigid.get("Fsz", {}).get("s^2")
            if inertia is not None and tank_file is not None and tank_file.position_m[0] != 0:
                # B = M x: one total-mass figure beside the mass balance's fixed mass, not a second fixed mass
                x, stated = tank_file.position_m[0], tank_file.propellant_mass_kg
                total = inertia.value / x
                ratio = total / stated
                flag = " (flagged)" if abs(ratio - 1) > TOLERANCE else ""
                entry["checks"].append(
                    f"total mass implied by the s² term of Fsz at the vehicle file's x = {x:g} m: "
                    f"{total:.4g} kg, {ratio:.3f}× the {stated:g} kg of propellant it states{flag} "
                    "(the example vehicle's x was itself derived from this term and the paper's mass, so for the "
                    "shipped data this check is circular)"
                )
        shipped = fitted.get((tank, channel))
        entry["rows"].append(
            {
                "channel": channel,
                "role": block.roles[channel],
                "rel_err": document.metrics.rel_err,
                "shipped_rel_err": None if shipped is None else shipped.metrics.rel_err,
            }
        )
    return list(groups.values())


def _trust(kinds: dict[str, Models], source: DataSource) -> dict[str, Any] | None:
    """The honest held-out errors the models carry (``metrics.held_out``), a row per channel and
    a column per kind and scheme, with the amplitude floor; None if no model carries them."""
    from ident.holdout import SCHEMES, amplitude_floor

    carried = {kind: models for kind, models in kinds.items() if any(d.metrics.held_out for d in models.values())}
    if not carried:
        return None
    floor = amplitude_floor(source)
    rows, columns = [], [(kind, scheme) for kind in carried for scheme in SCHEMES]
    for key in source.channels():
        values = []
        for kind, scheme in columns:
            held = carried[kind][key].metrics.held_out if key in carried[kind] else None
            values.append(None if not held else held.get(scheme))
        rows.append({"channel": "/".join(key), "values": values, "floor": floor.get("/".join(key))})
    summary = []
    for label, pick in (("median", statistics.median), ("worst", max)):
        cells = []
        for index in range(len(columns)):
            scored = [row["values"][index] for row in rows if row["values"][index] is not None]
            cells.append(pick(scored) if scored else None)
        summary.append((label, cells))
    return {"kinds": list(carried), "schemes": list(SCHEMES), "rows": rows, "summary": summary}


#: The held-out schemes the report's header leads with: interpolation, then extrapolation.
HEADLINE_SCHEMES = {"loo": "each interior frequency held out", "edges": "a band edge held out (extrapolation)"}


def _held_out_cards(trust: dict[str, Any] | None) -> list[dict[str, str]]:
    """The header's first cards: the shipped models' held-out errors, median and worst channel,
    for each scheme of :data:`HEADLINE_SCHEMES`; none where the models carry no held-out errors."""
    if trust is None or "shipped" not in trust["kinds"]:
        return []
    summary = dict(trust["summary"])  # the median and worst of each column, as the table shows them
    cards = []
    for scheme, what in HEADLINE_SCHEMES.items():
        index = trust["kinds"].index("shipped") * len(trust["schemes"]) + trust["schemes"].index(scheme)
        scored = [row for row in trust["rows"] if row["values"][index] is not None]
        if scored:
            worst = summary["worst"][index]
            where = next(row["channel"] for row in scored if row["values"][index] == worst)
            cards.append({"label": f"held-out error, {what}: median of {len(scored)} channels",
                          "value": format_number(summary["median"][index], 3),
                          "note": f"worst {format_number(worst, 3)} ({where})"})  # fmt: skip
    return cards


def _groups(fitted: Models, independent: Models) -> list[dict[str, Any]]:
    """Per shared-mode group: its modes and which channels carry them, and per channel the fit
    error and the held-out error of the shipped model beside those of the independent fit."""
    groups: dict[tuple[str, str], dict[str, Any]] = {}
    for (tank, channel), document in fitted.items():
        group = document.group
        if group is None:
            continue
        entry = groups.setdefault((group.tank, group.motion), {
            "tank": group.tank, "motion": group.motion, "modes": group.modes,
            "real_poles": group.real_poles_rad_s, "real_pole_channels": group.real_pole_channels, "rows": [],
            "channels": group.channels, "selection": group.selection,
        })  # fmt: skip
        alone = independent.get((tank, channel))
        entry["rows"].append({
            "channel": channel,
            "part": group.part,
            "rel_err": document.metrics.rel_err,
            "cv_rel_err": document.metrics.cv_rel_err,
            "independent_rel_err": None if alone is None else alone.metrics.rel_err,
            "independent_cv_rel_err": None if alone is None else alone.metrics.cv_rel_err,
        })  # fmt: skip
    return list(groups.values())


def render_report(
    source: DataSource,
    models_dir: str | os.PathLike[str],
    vehicle: str | os.PathLike[str] | None = None,
    vehicle_label: str | None = None,
    on_done: Callable[[], None] | None = None,
    tanks: TankFile | None = None,
) -> str:
    """The report page for the data in ``source`` and the fitted models in ``models_dir``.

    The mechanical models are read from ``<models_dir>/emm/`` where they were checked against
    ``tanks`` (a tank file), else fitted and checked against it.

    ``on_done`` is called once per channel figure pair, once for the vehicle section and once
    for the independent fits that ``<models_dir>/independent/`` does not hold (a progress bar).

    With a ``vehicle`` file it adds the resultant moment about the CG, the damping curve with
    its destabilising band shaded, and an FSC model of G_Ms.
    """
    papers = {(p.tank, p.channel): p for p in paper_documents(source)}
    fitted = load_models(models_dir, source, source.channels(), exhaustive=True)
    # the group view compares with the independent fits (the paper's structures): read where
    # the models folder ships them, else refitted. Those fits, the vehicle section and the
    # figures are independent of each other: one pool runs them all on all cores, the longest
    # tasks first; each is deterministic, so the page does not depend on how many cores there are
    grouped = any(d.group is not None for d in fitted.values())
    compared = independent_fit_keys(source) if grouped else []
    independent = shipped_independent_fits(models_dir, source, compared)
    missing = [key for key in compared if key not in independent]
    tasks = [("fits", [(source, *k) for k in missing])] if missing else []
    vehicle_model = None
    if vehicle is not None:
        # read and checked here, so that a bad file fails before any work starts
        label = vehicle_label or recorded_path(vehicle)
        vehicle_model = load_vehicle(vehicle)
        tasks.append(("vehicle", (vehicle_model, label, fitted, papers, source)))
    emm = {} if all(d.kind == "emm" for d in fitted.values()) else emm_fits(source, models_dir, tanks)
    tasks += [("figures", (source.rows(*k), d, papers.get(k), emm.get(k))) for k, d in fitted.items()]
    results = map_in_processes(_report_task, tasks, available_cores(), on_done)
    if missing:
        independent.update(zip(missing, results.pop(0), strict=True))
    vehicle_section = loads_json(results.pop(0), "vehicle section") if vehicle is not None else None
    channels = [  # what remains are the figures
        _channel(papers.get(key), ours, pair) for (key, ours), pair in zip(fitted.items(), results, strict=True)
    ]
    fits = [c["ours"].fit for c in channels if c["ours"].fit]
    settings = sorted({(f.method, f.weighting, _structure_origin(f)) for f in fits})
    groups = _groups(fitted, independent) if grouped else []
    mechanical = _mechanical(emm or fitted, fitted, vehicle_model)
    trust = _trust({"shipped": fitted, "emm": emm} if emm else {"shipped": fitted}, source)
    return (
        _environment()
        .get_template("report.html.j2")
        .render(
            groups=groups,
            mechanical=mechanical,
            tolerance=TOLERANCE,
            trust=trust,
            held_out_cards=_held_out_cards(trust),
            vehicle=vehicle_section,
            channels=channels,
            source=source,
            version=__version__,
            settings=settings,
            beaten=[c for c in channels if c["improvement"] is not None and c["improvement"] > 1.0],
        )
    )


def build_report(
    data: str | os.PathLike[str],
    models_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    vehicle: str | os.PathLike[str] | None = None,
    on_done: Callable[[], None] | None = None,
    tanks: TankFile | None = None,
) -> Path:
    """Write ``<out_dir>/index.html`` atomically; nothing is written if anything fails."""
    page = render_report(load_source(data), models_dir, vehicle, on_done=on_done, tanks=tanks)
    return write_text_atomic(Path(out_dir) / "index.html", page)
