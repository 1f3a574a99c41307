"""The input files that ship inside the package, so that ident runs from any folder.

The repository's ``cfd_data/`` holds the Appendix-B data, the example vehicle and the tank file;
the package carries byte-identical copies in ``ident/cfd_data/`` (``tests/test_shipped.py``
fails when a copy drifts; ``ident rebuild`` writes only the repository's). A path that names one
of them, ``cfd_data/appendix_b.csv`` (the default ``--data``), reads that file where it exists
and the package's copy elsewhere. Provenance records the package's copy under its repository path,
``cfd_data/appendix_b.csv``, beside its SHA-256: the same fit gives the same JSON whether it read
the checkout or an installed wheel.
"""

from __future__ import annotations

import os
from importlib.resources import as_file, files
from pathlib import Path, PurePosixPath

#: The folder, relative to a project root and inside the package, of the shipped inputs.
FOLDER = "cfd_data"
#: The shipped input files.
NAMES = ("appendix_b.csv", "example_vehicle.yaml", "tanks.yaml")


def shipped_path(name: str) -> Path:
    """The package's copy of the shipped input ``name`` (one of :data:`NAMES`) as a file path."""
    if name not in NAMES:
        raise ValueError(f"{name!r} is not a shipped input; those are {', '.join(NAMES)}")
    # an installed package is a folder, so the context manager hands back the file itself
    with as_file(files("ident") / FOLDER / name) as path:
        return Path(path)


def shipped_label(path: str | os.PathLike[str]) -> str | None:
    """``cfd_data/<name>`` where ``path`` is the package's copy of a shipped input, else None."""
    candidate = Path(path)
    if candidate.name not in NAMES or not candidate.is_file():
        return None
    try:
        same = candidate.samefile(shipped_path(candidate.name))
    except OSError:
        return None
    return str(PurePosixPath(FOLDER, candidate.name)) if same else None


def input_or_shipped(path: Path) -> Path:
    """``path`` where it exists, else the package's copy of the shipped input of that name.

    Only a path that is a shipped input's repository path (``cfd_data/appendix_b.csv``) falls
    back; any other is returned as given, for the reader to report as missing.
    """
    if path.exists() or PurePosixPath(path.as_posix()) not in {PurePosixPath(FOLDER, n) for n in NAMES}:
        return path
    return shipped_path(path.name)


def recorded_path(path: str | os.PathLike[str]) -> str:
    """The path that provenance records for the input ``path``: the repository path of a shipped
    input's package copy (:func:`shipped_label`), else ``path`` as given, with ``/``."""
    return shipped_label(path) or Path(path).as_posix()
