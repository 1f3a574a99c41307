"""Atomic file output, CSV input with one clear error, and content hashes.

Every file ident writes goes through :func:`write_text_atomic`: the text lands in a temporary
file in the target folder, which is then renamed over the target. A crash or an error half way
leaves the old file untouched and no partial file behind.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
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
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` by write-then-rename; see :func:`write_text_atomic`.

    The temporary file is ``.<name>.<pid>.<random>.tmp`` beside the target. An exception or a
    signal that ident handles removes it; a SIGKILL cannot, so every write first removes the
    temporary files of writers that are no longer running. A ``path`` that is a symlink is
    written through: its target is updated, and the link stays.
    """
    target = Path(path)
    if target.is_symlink():
        target = target.resolve()
    if target.is_dir():
        raise OutputError(f"{target}: is a folder, not a file")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        _remove_orphans(target)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual mode
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def _remove_orphans(target: Path) -> None:
    """Remove ``.<name>.<pid>.*.tmp`` files beside ``target`` whose writer process has ended."""
    for leftover in target.parent.glob(f".{target.name}.*.tmp"):
        pid = leftover.name[len(target.name) + 2 :].split(".", 1)[0]
        if pid.isdigit() and not _running(int(pid)):
            leftover.unlink(missing_ok=True)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: running
        return True
    return True


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


#: Largest text input ident reads whole (a vehicle file, a model, a manifest): far above any real
#: one, and small enough that a wrong file is refused before it fills the memory.
MAX_TEXT_BYTES = 64 * 1024 * 1024
#: Deepest nesting of a JSON or YAML document: real ones have 5 levels; Python's parsers
#: recurse and would end in a RecursionError on 10⁵.
MAX_NESTING = 64


def read_text(path: str | os.PathLike[str], error: type[Exception] = DataError) -> str:
    """A text file as UTF-8, with a missing, unreadable, binary or oversized file as one ``error``."""
    target = Path(path)
    try:
        if target.stat().st_size > MAX_TEXT_BYTES:
            raise error(f"{target}: larger than {MAX_TEXT_BYTES // 2**20} MiB; is this the right file?")
        data = target.read_bytes()
    except FileNotFoundError:
        raise error(f"{target}: no such file") from None
    except IsADirectoryError:
        raise error(f"{target}: is a folder, not a file") from None
    except OSError as exc:
        raise error(f"{target}: cannot read ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        byte = data[exc.start]
        raise error(f"{target}, line {line}: not UTF-8 text (byte 0x{byte:02x}); save the file as UTF-8") from None
    if "\x00" in text:
        raise error(f"{target}: contains NUL bytes; a binary file, not text")
    return text


#: What a bracket inside does not nest: a double-quoted string (JSON's, YAML's; backslash
#: escapes), a single-quoted YAML string ('' escapes), each opening where a value can start, and
#: a YAML comment (# after a space or at a line's start).
_NOT_NESTING = re.compile(
    r"""(?:(?<=^)|(?<=[\s\[{,:]))(?:"(?:[^"\\]|\\.)*"|'(?:[^']|'')*')|(?:(?<=^)|(?<=[ \t]))#[^\n]*""",
    re.MULTILINE,
)


def check_nesting(text: str, source: str, error: type[Exception] = DataError) -> None:
    """Refuse JSON/YAML text nested deeper than :data:`MAX_NESTING` before a parser recurses into it.

    Brackets in strings and comments do not nest (:data:`_NOT_NESTING`): a note of 100 ``[`` is
    text. The depth is the running count of opening less closing brackets, over the rest.

    >>> check_nesting('{"note": "' + "[" * 100 + '"}  # ' + "{" * 100, "v.yaml")
    >>> check_nesting("[" * 65 + "]" * 65, "m.json")
    Traceback (most recent call last):
    ...
    ident.errors.DataError: m.json: nested 65 levels deep (at most 64)
    """
    import numpy as np  # here: reading a vehicle file should not pay for it at import

    rest = np.frombuffer(_NOT_NESTING.sub("", text).encode("utf-8"), dtype=np.uint8)
    steps = np.isin(rest, (ord("["), ord("{"))).astype(np.int64) - np.isin(rest, (ord("]"), ord("}")))
    deepest = int(np.cumsum(steps).max(initial=0))
    if deepest > MAX_NESTING:
        raise error(f"{source}: nested {deepest} levels deep (at most {MAX_NESTING})")


def load_yaml(path: str | os.PathLike[str]) -> object:
    """A YAML (or JSON) file, read strictly: a key given twice is an error, not the last one winning."""
    import yaml

    class _Strict(yaml.SafeLoader):
        pass

    def mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict:
        keys = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node)
            if not isinstance(key, str):  # a list or mapping as a key (`? [1, 2]`) names nothing
                raise DataError(
                    f"{path}, line {key_node.start_mark.line + 1}: key {key!r} is not a plain name; keys are text"
                )
            if key in keys:
                raise DataError(
                    f"{path}, line {key_node.start_mark.line + 1}: key {key!r} given twice (first on line {keys[key]})"
                )
            keys[key] = key_node.start_mark.line + 1
        return loader.construct_mapping(node)

    _Strict.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    text = read_text(path)
    check_nesting(text, str(path))
    try:
        return yaml.load(text, Loader=_Strict)
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: not valid YAML/JSON ({' '.join(str(exc).split())})") from None
    except RecursionError:
        raise DataError(f"{path}: nested too deep") from None


def loads_json(text: str, source: str, error: type[Exception] = DataError) -> object:
    """JSON text parsed strictly: a key given twice in one object is an ``error`` naming it (the
    standard parser lets the last one win, silently), as is text that is not JSON.

    >>> loads_json('{"delay_s": 0.0, "delay_s": 5.0}', "m.json")
    Traceback (most recent call last):
    ...
    ident.errors.DataError: m.json: key 'delay_s' given twice in one object
    """

    def unique(pairs: list[tuple[str, object]]) -> dict[str, object]:
        found: dict[str, object] = {}
        for key, value in pairs:
            if key in found:
                raise error(f"{source}: key {key!r} given twice in one object")
            found[key] = value
        return found

    try:
        return json.loads(text, object_pairs_hook=unique)
    except json.JSONDecodeError as exc:
        raise error(f"{source}, line {exc.lineno}, column {exc.colno}: not valid JSON ({exc.msg})") from None
    except RecursionError:
        raise error(f"{source}: nested too deep") from None


def load_csv(path: str | os.PathLike[str], **options: object) -> pd.DataFrame:
    """``pandas.read_csv(path, **options)``, with a missing or unparsable file as one
    :class:`ident.errors.DataError` that names the file."""
    if not Path(path).is_file():
        raise DataError(f"{path}: no such file")
    import pandas as pd  # here: only the commands that read CSV pay for it

    options.setdefault("encoding", "utf-8-sig")  # a BOM (Excel's "CSV UTF-8") is not part of the first name
    try:
        return pd.read_csv(path, **options)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not a readable CSV ({' '.join(str(exc).split())})") from None


def sha256_of_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes, read in blocks (:func:`hashlib.file_digest`)."""
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def update_digest(digest: hashlib._Hash, path: str | os.PathLike[str]) -> None:
    """Feed a file's bytes into ``digest``, in blocks (a history can be larger than the memory to
    spare): several files make one digest of a run."""
    with open(path, "rb") as handle:
        hashlib.file_digest(handle, lambda: digest)


@contextmanager
def locked(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive lock for a read-modify-write of ``path``.

    The lock is ``fcntl.flock`` on the folder that holds the file, not on the file itself,
    which the atomic write replaces (a lock on the old inode would not stop the next writer),
    and not on a lock file, which would be left behind. Writers of one folder take turns.
    """
    folder = Path(path).parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError as exc:
        raise OutputError(f"{path}: cannot lock its folder ({exc.strerror or exc})") from None
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX)
        yield
    finally:
        os.close(descriptor)  # closing releases the lock
