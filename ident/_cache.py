"""A content-addressed cache of rendered figures and fits, so an unchanged report is fast.

An entry's key is the SHA-256 of everything its value depends on: the inputs given, and the
source code of the ident package itself, so that any change to the code (a plotting detail,
a fitter) misses the cache rather than serving an old result. Renders and fits are
deterministic, so a hit is byte-identical to a recomputation; a test checks that a warm report
equals a cold one.

The cache lives in ``$IDENT_CACHE_DIR``, else ``$XDG_CACHE_HOME/ident``, else
``~/.cache/ident``. ``IDENT_CACHE_DIR=off`` turns it off. An entry that cannot be read or
written is recomputed, never an error: the cache only ever saves time.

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


def cached_text(kind: str, parts: list[str], compute: Callable[[], str]) -> str:
    """``compute()``, or the text it gave before for the same ``kind``, ``parts`` and code."""
    folder = cache_folder()
    if folder is None:
        return compute()
    digest = hashlib.sha256(code_digest().encode())
    for part in [kind, *parts]:
        digest.update(hashlib.sha256(part.encode()).digest())  # fixed-length: parts cannot run together
    path = folder / kind / digest.hexdigest()
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        pass
    else:
        try:
            os.utime(path)  # used now: pruning removes the least recently used first
        except OSError:
            pass  # a read-only cache still serves its entries
        return text
    text = compute()
    try:
        write_text_atomic(path, text)
    except OutputError:
        return text  # a read-only home: no cache, the same result
    prune(folder)
    return text


def prune(folder: Path, now: float | None = None, force: bool = False) -> list[Path]:
    """Remove the entries of the cache in ``folder`` that are unused for :data:`MAX_AGE_DAYS`,
    then the least recently used while the rest exceed :data:`MAX_BYTES`; returns those removed.

    Does nothing if the cache was pruned less than :data:`PRUNE_INTERVAL_S` ago, unless
    ``force``. Only entries (:data:`ENTRY_NAME`, one folder down) are considered; those that
    vanish meanwhile (another process pruning) are skipped.
    """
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
