"""A content-addressed cache of rendered figures and fits, so an unchanged report is fast.

An entry's key is the SHA-256 of everything its value depends on: the inputs given, and the
source code of the ident package itself, so that any change to the code (a plotting detail,
a fitter) misses the cache rather than serving an old result. Renders and fits are
deterministic, so a hit is byte-identical to a recomputation; a test checks that a warm report
equals a cold one.

The cache lives in ``$IDENT_CACHE_DIR``, else ``$XDG_CACHE_HOME/ident``, else
``~/.cache/ident``. ``IDENT_CACHE_DIR=off`` turns it off. An entry that cannot be read or
written is recomputed, never an error: the cache only ever saves time.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from functools import cache
from pathlib import Path

from ident._files import write_text_atomic
from ident.errors import OutputError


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
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        pass
    text = compute()
    try:
        write_text_atomic(path, text)
    except OutputError:
        pass  # a read-only home: no cache, the same result
    return text
