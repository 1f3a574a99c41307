"""Atomic file output, CSV input with one clear error, and content hashes.

Every file ident writes goes through :func:`write_text_atomic`: the text lands in a temporary
file in the target folder, which is then renamed over the target. A crash or an error half way
leaves the old file untouched and no partial file behind.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from ident.errors import DataError, OutputError

if TYPE_CHECKING:
    import pandas as pd


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` (UTF-8, ``\\n`` line ends) by write-then-rename.

    Raises
    ------
    OutputError
        (an :class:`OSError` too) naming the path, when the folder or file cannot be written.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual mode
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def load_csv(path: str | os.PathLike[str], **options: object) -> pd.DataFrame:
    """``pandas.read_csv(path, **options)``, with a missing or unparsable file as one
    :class:`ident.errors.DataError` that names the file."""
    if not Path(path).is_file():
        raise DataError(f"{path}: no such file")
    import pandas as pd  # here: only the commands that read CSV pay for it

    try:
        return pd.read_csv(path, **options)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not a readable CSV ({' '.join(str(exc).split())})") from None


def sha256_of_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 16), b""):
            digest.update(block)
    return digest.hexdigest()
