"""``ident validate``: how well each model kind predicts CFD runs it has not seen."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ident.cli.options import DEFAULT_DATA, DataOption, exit_on_error
from ident.errors import DataError

if TYPE_CHECKING:
    from ident.holdout import Validation


def _listed(text: str, allowed: tuple[str, ...], flag: str) -> list[str]:
    """A comma-separated choice of ``allowed``, in the order given."""
    values = [v.strip() for v in text.split(",") if v.strip()]
    unknown = [v for v in values if v not in allowed]
    if unknown or not values:
        raise DataError(f"{flag} takes a comma-separated list of {', '.join(allowed)}, got {text!r}")
    return list(dict.fromkeys(values))


def _cell(value: float | None) -> str:
    return f"{'—':>7}" if value is None else f"{value:7.3f}"


def validation_table(result: Validation) -> str:
    """The held-out errors as text: a row per channel, a column per model kind and scheme."""
    columns = [(kind, scheme) for kind, schemes in result.errors.items() for scheme in schemes]
    channels = list(next(iter(next(iter(result.errors.values())).values())))
    header = f"{'channel':16}" + "".join(f" {kind[:5] + ' ' + scheme:>15}" for kind, scheme in columns)
    lines = [header, "-" * len(header)]
    for name in channels:
        lines.append(f"{name:16}" + "".join(f" {_cell(result.errors[k][s][name]):>15}" for k, s in columns))
    for label, index in (("median", 0), ("worst", 1)):
        lines.append(f"{label:16}" + "".join(f" {_cell(result.summary(k, s)[index]):>15}" for k, s in columns))
    if result.amplitude_floor:
        floors = ", ".join(f"{name} {value:.3f}" for name, value in result.amplitude_floor.items())
        lines.append(f"amplitude floor (the other amplitudes' mean): {floors}")
    lines.append(
        "e = ‖Ĝ − G‖/‖G‖ over the held-out rows, each fold refitted from scratch with every choice remade; "
        "—: not scored (see --json notes)"
    )
    return "\n".join(lines)


def validate(
    data: DataOption = DEFAULT_DATA,
    model: Annotated[str, typer.Option(help="Model kinds, comma-separated: shared, independent, emm.")] = "shared",
    schemes: Annotated[
        str, typer.Option(help="Held-out schemes, comma-separated: loo, pairs, edges, amplitude.")
    ] = "loo,pairs,edges,amplitude",
    jobs: Annotated[int | None, typer.Option(min=1, help="Worker processes (default: the available cores).")] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="A dask.distributed scheduler, tcp://host:port (needs ident\\[dask]).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as one JSON object.")] = False,
    out: Annotated[Path | None, typer.Option(help="Also write the JSON result to this file.")] = None,
    write: Annotated[
        Path | None,
        typer.Option(help="Store each channel's errors by scheme in the models of this folder (one --model kind)."),
    ] = None,
    search_effort: Annotated[
        int, typer.Option(min=1, max=4, help="Every fold's search effort, as ident fit --search-effort.")
    ] = 1,
) -> None:
    """Hold CFD runs out, refit every group from scratch without them, and score the predictions.

    Schemes: loo (each interior frequency), pairs (two adjacent interior frequencies), edges (the
    lowest, then the highest: extrapolation), amplitude (one input amplitude at every frequency).
    """
    from ident._files import write_text_atomic
    from ident._parallel import available_cores, dask_executor, local_executor
    from ident.cli.progress import progress_bar
    from ident.documents import model_filename
    from ident.fit.settings import ModelKind
    from ident.holdout import SCHEMES, check_held_out_targets, fold_sets, with_held_out
    from ident.holdout import validate as run_validation
    from ident.models.document import load_models, save_model
    from ident.source import load_source

    with exit_on_error():
        if scheduler is not None and jobs is not None:
            raise DataError("give --jobs or --scheduler, not both: a cluster has its own workers")
        kinds = _listed(model, tuple(k.value for k in ModelKind), "--model")
        chosen = _listed(schemes, SCHEMES, "--schemes")
        source = load_source(data)
        if write is not None and len(kinds) != 1:
            raise DataError("--write stores one kind's errors in its models: give one --model")
        stored = None if write is None else load_models(write, source, source.channels())
        if stored is not None:  # checked before the work, as with_held_out checks after it
            check_held_out_targets(list(stored.values()), kinds[0], source.sha256, source.path)
        execute = dask_executor(scheduler) if scheduler else local_executor(jobs or available_cores())
        sets = fold_sets(source, [ModelKind(k) for k in kinds], chosen)
        with progress_bar("fold sets (a group's folds of a scheme)", len(sets)) as bar:
            result = run_validation(source, kinds, chosen, execute, bar.advance, search_effort)
        record = json.dumps(result.as_json(), indent=2, ensure_ascii=False) + "\n"
        typer.echo(record if as_json else validation_table(result), nl=not as_json)
        if out is not None:
            typer.echo(f"wrote {write_text_atomic(out, record)}", err=True)
        if write is not None and stored is not None:
            updated = with_held_out(list(stored.values()), result, kinds[0])  # every one checked, then written
            for document in updated:
                save_model(document, Path(write) / model_filename(document.tank, document.channel))
            typer.echo(f"stored the held-out errors in {len(updated)} models in {write}", err=True)
