"""The figure and fit cache (ident._cache): it prunes itself (old and least recently used entries
go), and it trusts nothing it did not write (issue #24): poisoned entries are recomputed, a
folder that others may write is refused, and pruning keeps to its own tagged folder."""

from __future__ import annotations

import os
import stat
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ident import _cache
from ident.cli.main import app
from ident.errors import OutputError

DAY = 86400.0


def _entry(folder: Path, name: str, text: str, age_days: float, now: float) -> Path:
    _cache.cached_text("figure", [name], lambda: text)
    (path,) = [p for p in (folder / _cache.OWN_FOLDER).glob("figure/*") if _cache._read_entry(p) == text]
    os.utime(path, (now - age_days * DAY, now - age_days * DAY))
    return path


def test_entries_unused_for_a_month_go_then_the_least_recently_used(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    now = time.time()
    old, recent, newest = (_entry(tmp_path, name, name * 100, age, now)
                           for name, age in (("a", 31), ("b", 2), ("c", 0)))  # fmt: skip
    root = tmp_path / _cache.OWN_FOLDER
    other = root / "figure" / "notes.txt"  # not an entry: never touched, however old
    other.write_text("mine")
    os.utime(other, (now - 400 * DAY, now - 400 * DAY))
    assert _cache.prune(root, now=now, force=True) == [old]
    monkeypatch.setattr(_cache, "MAX_BYTES", 250)  # room for one entry of 100 bytes and its header
    assert _cache.prune(root, now=now, force=True) == [recent]
    assert sorted(p.name for p in root.glob("figure/*")) == sorted([newest.name, other.name])


def test_pruning_runs_at_most_once_an_interval_and_a_hit_marks_its_entry_used(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    now = time.time()
    root = tmp_path / _cache.OWN_FOLDER
    entry = _entry(tmp_path, "a", "kept", 40, now)  # its write pruned (nothing was old then)
    assert _cache.prune(root, now=now) == []  # within the interval: not even looked at
    assert _cache.cached_text("figure", ["a"], lambda: "recomputed") == "kept"
    assert _cache.prune(root, now=now, force=True) == []  # the hit made it recent
    os.utime(entry, (now - 40 * DAY, now - 40 * DAY))
    assert _cache.prune(root, now=now + _cache.PRUNE_INTERVAL_S + 1) == [entry]


def test_a_read_only_cache_still_serves_its_entries(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    entry = _entry(tmp_path, "a", "kept", 0, time.time())

    def read_only(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Read-only file system")

    monkeypatch.setattr(os, "utime", read_only)
    assert _cache.cached_text("figure", ["a"], lambda: "recomputed") == "kept"
    assert _cache._read_entry(entry) == "kept"


@pytest.mark.parametrize("poison", ["truncated", "empty", "edited", "unsigned", "symlink", "fifo", "invalid"])
def test_a_poisoned_entry_is_recomputed_never_served(tmp_path: Path, monkeypatch, poison: str) -> None:
    """Truncated, emptied or edited entries fail their checksum; a symlink (to another file of
    the user's) and a FIFO are not regular files, and a FIFO must not hang the read; an entry
    the caller finds invalid is recomputed too. Each is then overwritten with the true value."""
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    entry = _entry(tmp_path, "a", "<svg>true</svg>", 0, time.time())
    secret = tmp_path / "secret.txt"
    secret.write_text("PLANTED secret")
    signed = entry.read_text()
    entry.unlink()
    if poison == "truncated":
        entry.write_text(signed[:-4])
    elif poison == "empty":
        entry.write_text("")
    elif poison == "edited":
        entry.write_text(signed.replace("true", "PLANTED"))
    elif poison == "unsigned":
        entry.write_text("<svg><script>PLANTED</script></svg>")
    elif poison == "symlink":
        entry.symlink_to(secret)
    elif poison == "fifo":
        os.mkfifo(entry)
    else:
        entry.write_text(signed)
    valid = (lambda text: "true" not in text) if poison == "invalid" else None
    served = _cache.cached_text("figure", ["a"], lambda: "<svg>recomputed</svg>", valid)
    assert served == "<svg>recomputed</svg>"
    assert "PLANTED" not in served and secret.read_text() == "PLANTED secret"  # a link is never written through
    assert _cache._read_entry(entry) == "<svg>recomputed</svg>" and not entry.is_symlink()


def test_a_cache_that_others_may_write_is_refused_with_one_line(tmp_path: Path, monkeypatch) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o1777)
    monkeypatch.setenv("IDENT_CACHE_DIR", str(shared))
    with pytest.raises(OutputError, match=r"writable by other users \(mode 1777\): refusing it"):
        _cache.cached_text("figure", ["a"], lambda: "x")
    result = CliRunner().invoke(app, ["report", "--out", str(tmp_path / "reports")])
    assert result.exit_code != 0 and result.output.count("\n") == 1 and "refusing it" in result.output
    assert not (tmp_path / "reports").exists()


def test_the_cache_keeps_to_its_own_private_tagged_folder(tmp_path: Path, monkeypatch) -> None:
    """Its folders are 0700 and tagged; pruning leaves another program's files alone, even named
    like entries one folder down in the folder IDENT_CACHE_DIR points at."""
    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    foreign = tmp_path / "theirs" / ("ab" * 32)
    foreign.parent.mkdir()
    foreign.write_text("another program's")
    os.utime(foreign, (0, 0))
    _entry(tmp_path, "a", "kept", 0, time.time())
    root = tmp_path / _cache.OWN_FOLDER
    assert (root / _cache.TAG).read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")
    assert stat.S_IMODE(root.stat().st_mode) == 0o700 and stat.S_IMODE((root / "figure").stat().st_mode) == 0o700
    assert _cache.prune(tmp_path, force=True) == []  # not the cache's own folder: no tag
    _cache.prune(root, force=True)
    assert foreign.read_text() == "another program's"


def test_a_planted_figure_is_redrawn_and_the_page_forbids_scripts(tmp_path: Path, monkeypatch) -> None:
    """Even a signed entry (the user's own cache) is pasted into a report only if it holds no
    script, event handler, script URL or foreign content; the shipped pages carry a
    Content-Security-Policy that forbids scripts, which they do not need."""
    from ident.report.html import _figure

    monkeypatch.setenv("IDENT_CACHE_DIR", str(tmp_path))
    planted_figures = (
        "<svg><script>alert(1)</script></svg>",
        '<svg onload="alert(1)"/>',
        '<svg><a href="javascript:alert(1)">x</a></svg>',
        "<svg><foreignObject/></svg>",
        "alert(1)",
    )
    for planted in planted_figures:
        key = [planted]
        _cache.cached_text("bode", key, lambda planted=planted: planted)  # planted, correctly signed
        assert _figure("bode", key, lambda: "<svg>drawn</svg>") == "<svg>drawn</svg>"
    with pytest.raises(OutputError, match="may not embed"):
        _figure("bode", ["fresh"], lambda: "<svg><script/></svg>")
    root = Path(__file__).resolve().parents[1]
    for page in (root / "reports" / "index.html", *sorted((root / "cfd_data").glob("**/quality.html"))):
        text = page.read_text(encoding="utf-8")
        assert "Content-Security-Policy\" content=\"default-src 'none'" in text and "<script" not in text, page


def _report(cache: Path, out: Path) -> bytes:
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    environment = {**os.environ, "IDENT_CACHE_DIR": str(cache)}
    result = subprocess.run(
        [sys.executable, "-m", "ident", "report", "--out", str(out)],
        cwd=root, env=environment, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return (out / "index.html").read_bytes()


def test_a_report_from_a_cache_poisoned_every_way_is_the_uncached_report(tmp_path: Path) -> None:
    """Issue #24's acceptance: every entry of a warm cache poisoned (cut, emptied, edited,
    replaced by an unsigned script, a symlink to another file of the user's, a FIFO) gives the
    page byte for byte that an empty cache gives, with none of the planted content."""
    cache = tmp_path / "cache"
    uncached = _report(cache, tmp_path / "uncached")
    entries = sorted(p for p in (cache / _cache.OWN_FOLDER).rglob("*") if p.is_file() and p.name != "CACHEDIR.TAG")
    assert len(entries) >= 6, "too few entries to poison every way"
    secret = tmp_path / "secret.txt"
    secret.write_text("<svg>PLANTED secret</svg>")
    for k, entry in enumerate(entries):
        signed = entry.read_text()
        entry.unlink()
        kind = k % 6
        if kind == 0:
            entry.write_text(signed[: len(signed) // 2])
        elif kind == 1:
            entry.write_text("")
        elif kind == 2:
            entry.write_text(signed[:-20] + "PLANTED" + signed[-13:])
        elif kind == 3:
            entry.write_text("<svg><script>PLANTED</script></svg>")
        elif kind == 4:
            entry.symlink_to(secret)
        else:
            os.mkfifo(entry)
    poisoned = _report(cache, tmp_path / "poisoned")
    assert poisoned == uncached
    assert b"PLANTED" not in poisoned and secret.read_text() == "<svg>PLANTED secret</svg>"
    assert _report(cache, tmp_path / "healed") == uncached  # the entries were written anew, and serve
