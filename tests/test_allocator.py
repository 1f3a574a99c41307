"""The allocator thresholds that a command sets (:mod:`ident._allocator`)."""

from __future__ import annotations

import ctypes
import platform
import sys

import pytest

from ident import _allocator


def test_glibc_takes_the_thresholds() -> None:
    """On Linux with glibc, mallopt accepts both thresholds (it returns 0 for a value it
    refuses); on any other system nothing is set."""
    glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert _allocator.reuse_freed_memory() == glibc


def test_elsewhere_nothing_is_changed(monkeypatch: pytest.MonkeyPatch) -> None:
    """On another system, or a C library without mallopt, the call does nothing and says so."""
    monkeypatch.setattr(sys, "platform", "darwin")
    assert not _allocator.reuse_freed_memory()
    monkeypatch.setattr(sys, "platform", "linux")

    def missing(_name: str) -> None:
        raise OSError("no libc.so.6")

    monkeypatch.setattr(ctypes, "CDLL", missing)
    assert not _allocator.reuse_freed_memory()
