"""The figure and fit cache (ident._cache) prunes itself: old and least recently used entries go."""

from __future__ import annotations

import os
import time
from pathlib import Path

from ident import _cache

DAY = 86400.0


def _entry(folder: Path, name: str, text: str, age_days: float, now: float) -> Path:
    _cache.cached_text("figure", [name], lambda: text)
    (path,) = [p for p in folder.glob("figure/*") if p.read_text() == text]
    os.utime(path, (now - age_days * DAY, now - age_days * DAY))
    return path


def test_entries_unused_for_a_month_go_then_the_least_recently_used(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    now = time.time()
    old, recent, newest = (_entry(tmp_path, name, name * 100, age, now)
                           for name, age in (("a", 31), ("b", 2), ("c", 0)))  # fmt: skip
    other = tmp_path / "figure" / "notes.txt"  # not an entry: never touched, however old
    other.write_text("mine")
    os.utime(other, (now - 400 * DAY, now - 400 * DAY))
    assert _cache.prune(tmp_path, now=now, force=True) == [old]
    monkeypatch.setattr(_cache, "MAX_BYTES", 150)  # room for one entry of 100 bytes
    assert _cache.prune(tmp_path, now=now, force=True) == [recent]
    assert sorted(p.name for p in tmp_path.glob("figure/*")) == sorted([newest.name, other.name])


def test_pruning_runs_at_most_once_an_interval_and_a_hit_marks_its_entry_used(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    now = time.time()
    entry = _entry(tmp_path, "a", "kept", 40, now)  # its write pruned (nothing was old then)
    assert _cache.prune(tmp_path, now=now) == []  # within the interval: not even looked at
    assert _cache.cached_text("figure", ["a"], lambda: "recomputed") == "kept"
    assert _cache.prune(tmp_path, now=now, force=True) == []  # the hit made it recent
    os.utime(entry, (now - 40 * DAY, now - 40 * DAY))
    assert _cache.prune(tmp_path, now=now + _cache.PRUNE_INTERVAL_S + 1) == [entry]


def test_a_read_only_cache_still_serves_its_entries(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    entry = _entry(tmp_path, "a", "kept", 0, time.time())

    def read_only(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Read-only file system")

    monkeypatch.setattr(os, "utime", read_only)
    assert _cache.cached_text("figure", ["a"], lambda: "recomputed") == "kept"
    assert entry.read_text() == "kept"
