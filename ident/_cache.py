"""A content-addressed cache of rendered figures and fits, so an unchanged report is fast.

An entry's key is the SHA-256 of everything its value depends on: the inputs given, and the
source code of the ident package itself, so that any change to the code (a plotting detail,
a fitter) misses the cache rather than serving an old result. Renders and fits are
deterministic, so a hit is byte-identical to a recomputation; a test checks that a warm report
equals a cold one.

The cache lives in ``$IDENT_CACHE_DIR``, else ``$XDG_CACHE_HOME/ident``, else
``~/.cache/ident``; ``IDENT_CACHE_DIR=off`` turns it off. Inside it the cache keeps to a folder
of its own, :data:`OWN_FOLDER`, marked with a ``CACHEDIR.TAG`` (the convention backup tools
skip), and reads, writes and prunes nothing else.

What it serves ends up in a report, so it trusts nothing it did not write:

- a folder that another user owns, or that others may write (mode 1777, 0777, 0775), is
  refused with one line (:class:`~ident.errors.OutputError`): they could plant entries;
- its folders are created with mode 0700;
- an entry is read only if it is a regular file of this user (not a symlink, a FIFO or a
  device: opened with ``O_NOFOLLOW | O_NONBLOCK``), at most :data:`MAX_ENTRY_BYTES`, and its
  first line holds the SHA-256 of its own file name (its key) and the rest, so that an entry
  copied or moved under another key is not served for it; the caller can check the content
  too (``valid``).
  Anything else is recomputed and overwritten: an entry that cannot be read or written costs
  time, never a different answer.

It is pruned, at most once an hour, when an entry is written: entries unused for
:data:`MAX_AGE_DAYS` go, then the least recently used while the entries exceed
:data:`MAX_BYTES`. Why: every change to the code or a model makes new keys (a cold report
writes about 4 MB), and nothing else would ever remove the old ones. A hit marks its entry used
(its modification time).
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path

from ident._files import write_text_atomic
from ident.errors import OutputError

#: Entries unused for longer than this are removed when the cache is pruned.
MAX_AGE_DAYS = 30
#: Beyond this total size of the entries, the least recently used are removed.
MAX_BYTES = 500 * 2**20
#: The cache is pruned at most this often (a file's modification time records the last pruning).
PRUNE_INTERVAL_S = 3600.0
PRUNED_MARKER = ".pruned"
#: An entry's file name: the hex SHA-256 of its key. Pruning touches no other file.
ENTRY_NAME = re.compile("[0-9a-f]{64}")
#: The cache's own folder inside the chosen one, and the tag that marks it (bford.info/cachedir).
OWN_FOLDER = "entries-v2"
TAG = "CACHEDIR.TAG"
TAG_TEXT = "Signature: 8a477f597d28d172789f06886806bc55\n# This file is a cache directory tag created by ident.\n"
#: An entry's first line: this, then :func:`_signature` of its name and the text that follows it.
HEADER = "ident-cache sha256="
#: A larger entry is not read (a cold report's largest figure is about 300 kB).
MAX_ENTRY_BYTES = 64 * 2**20


def cache_folder() -> Path | None:
    """Where the cache lives, or None when it is turned off."""
    chosen = os.environ.get("IDENT_CACHE_DIR")
    if chosen == "off":
        return None
    if chosen:
        return Path(chosen)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "ident"


@cache
def code_digest() -> str:
    """SHA-256 of every source file of the ident package (names and bytes)."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent
    for path in sorted(package.rglob("*")):
        if path.is_file() and path.suffix in (".py", ".j2", ".txt"):
            digest.update(str(path.relative_to(package)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _check_private(folder: Path) -> None:
    """Refuse a cache folder that another user owns or that others may write."""
    status = folder.stat()
    if hasattr(os, "getuid") and status.st_uid != os.getuid():
        raise OutputError(
            f"{folder}: the cache folder belongs to another user (uid {status.st_uid}): refusing it; set "
            "IDENT_CACHE_DIR to a folder of yours, or IDENT_CACHE_DIR=off"
        )
    if status.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise OutputError(
            f"{folder}: the cache folder is writable by other users (mode {stat.S_IMODE(status.st_mode):o}): "
            "refusing it, as they could plant entries; chmod 700 it, or set IDENT_CACHE_DIR=off"
        )


def cache_root() -> Path | None:
    """The cache's own folder (created, mode 0700, and tagged), or None: the cache is off, or
    cannot be created (a read-only home: then nothing is cached).

    Raises
    ------
    OutputError
        for a cache folder that another user owns or that others may write.
    """
    folder = cache_folder()
    if folder is None:
        return None
    own = folder / OWN_FOLDER
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        own.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        return None  # a read-only home: nothing is cached
    _check_private(folder)
    _check_private(own)
    if not (own / TAG).is_file():
        try:
            write_text_atomic(own / TAG, TAG_TEXT)
        except OutputError:
            return None
    return own


def _signature(name: str, text: str) -> str:
    """The hex SHA-256 of an entry's file name (its key) and its text: a sound entry's text
    stands under its own key only."""
    return hashlib.sha256(name.encode("ascii") + b"\n" + text.encode("utf-8")).hexdigest()


def _read_entry(path: Path) -> str | None:
    """The text of a sound entry of this user's, or None (see the module docstring)."""
    try:
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode) or status.st_size > MAX_ENTRY_BYTES:
            return None
        if hasattr(os, "getuid") and status.st_uid != os.getuid():
            return None
        with os.fdopen(descriptor, "rb", closefd=False) as stream:
            data = stream.read(MAX_ENTRY_BYTES + 1)
    except OSError:
        return None
    finally:
        os.close(descriptor)
    try:
        header, _, text = data.decode("utf-8").partition("\n")
    except UnicodeDecodeError:
        return None
    if not ENTRY_NAME.fullmatch(path.name) or header != HEADER + _signature(path.name, text):
        return None  # truncated, emptied, edited, or another key's
    return text


def cached_text(
    kind: str, parts: list[str], compute: Callable[[], str], valid: Callable[[str], bool] | None = None
) -> str:
    """``compute()``, or the text it gave before for the same ``kind``, ``parts`` and code; an
    entry that fails ``valid`` is recomputed, as is one that is not sound (module docstring)."""
    root = cache_root()
    if root is None:
        return compute()
    digest = hashlib.sha256(code_digest().encode())
    for part in [kind, *parts]:
        digest.update(hashlib.sha256(part.encode()).digest())  # fixed-length: parts cannot run together
    path = root / kind / digest.hexdigest()
    text = _read_entry(path)
    if text is not None and (valid is None or valid(text)):
        try:
            os.utime(path)  # used now: pruning removes the least recently used first
        except OSError:
            pass  # a read-only cache still serves its entries
        return text
    text = compute()
    try:
        path.parent.mkdir(mode=0o700, exist_ok=True)
        if path.is_symlink():
            path.unlink()  # write_text_atomic writes through a link: never to where a planted one points
        write_text_atomic(path, HEADER + _signature(path.name, text) + "\n" + text)
    except OSError:
        return text  # a read-only home: no cache, the same result
    prune(root)
    return text


def prune(folder: Path, now: float | None = None, force: bool = False) -> list[Path]:
    """Remove the entries of the cache in ``folder`` (:func:`cache_root`) that are unused for
    :data:`MAX_AGE_DAYS`, then the least recently used while the rest exceed :data:`MAX_BYTES`;
    returns those removed.

    Does nothing if the cache was pruned less than :data:`PRUNE_INTERVAL_S` ago, unless
    ``force``, or if ``folder`` has no ``CACHEDIR.TAG``: it is not the cache's own. Only entries
    (:data:`ENTRY_NAME`, one folder down) are considered; those that vanish meanwhile (another
    process pruning) are skipped.
    """
    if not (folder / TAG).is_file():
        return []
    now = time.time() if now is None else now
    marker = folder / PRUNED_MARKER
    try:
        if not force and now - marker.stat().st_mtime < PRUNE_INTERVAL_S:
            return []
    except OSError:
        pass  # never pruned
    entries = []
    for path in folder.glob("*/*"):
        if not ENTRY_NAME.fullmatch(path.name):
            continue  # not ours: $IDENT_CACHE_DIR may point at a folder that holds other files
        try:
            stat = path.stat()
        except OSError:
            continue
        entries.append((stat.st_mtime, stat.st_size, path))
    entries.sort(key=lambda entry: (entry[0], str(entry[2])))  # least recently used first
    total = sum(size for _, size, _ in entries)
    removed = []
    for used, size, path in entries:
        if now - used <= MAX_AGE_DAYS * 86400.0 and total <= MAX_BYTES:
            break
        try:
            path.unlink()
        except OSError:
            continue
        total -= size
        removed.append(path)
    try:
        marker.touch()
        os.utime(marker, (now, now))
    except OSError:
        pass
    return removed
