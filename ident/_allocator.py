"""The C allocator's thresholds for a command: large temporaries reused, not faulted in again.

A fit makes and frees thousands of arrays of a few MiB (a dense choice scores 189 starts at
once: bases of 3.5 MiB). glibc's malloc serves each from a fresh ``mmap`` (above its threshold,
128 KiB at first) or from the top of the heap, which it trims back to the system whenever more
than its trim threshold lies free there; either way the next array's pages are faulted in and
zeroed by the kernel again. Measured on the development machine (2 cores, AMD EPYC): the 12
candidates of a dense structure choice took 0.30–0.45 s of system time, and 0.09–0.14 s with the
thresholds below; 1.8–2.8 s of CPU against 2.2–3.2 s, alternating, with the same peak memory
(90 MiB) and the same numbers to the last bit. Set once per command (:func:`ident.cli.main.run`):
a library that changed its host's allocator would change every other library's memory too.
"""

from __future__ import annotations

import ctypes
import sys

#: mallopt(3)'s parameters.
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
#: Arrays smaller than this come from the heap (and are reused there), larger ones from mmap;
#: free memory at the heap's top is given back past TRIM_THRESHOLD. glibc's own maximum for the
#: first is 32 MiB on 64-bit systems when it adapts it; a sweep's columns of 4·10⁶ rows (32 MiB) still
#: go to mmap, so the largest inputs are returned as soon as they are freed.
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 256 << 20


def reuse_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (:data:`MMAP_THRESHOLD`, :data:`TRIM_THRESHOLD`);
    True where they were set. Elsewhere (macOS, Windows, musl) nothing changes."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
