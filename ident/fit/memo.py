"""Fits remembered by the content of their inputs, within one process.

Validation refits the same reduced data many times over: ``ident validate``'s ``loo`` fold
without ω_a fits, in its own structure choice, the data without ω_a and ω_b, and the fold
without ω_b fits the very same data again. The fits are deterministic functions of their inputs (:mod:`ident.fit.
search` starts from a fixed grid), so a fit of inputs equal to the last bit is the fit already
made, and :func:`remembered` returns it instead of running it again: the numbers are the same
bytes, only sooner. Fits are remembered only inside :func:`remembering_fits` (a set of
validation folds, :func:`ident.holdout.fold_sets`), and forgotten when it ends: a plain ``ident
fit`` never repeats a fit, and pays no key.

The key is the SHA-256 of every input's content: an array's dtype, shape and bytes; a float's
exact value (its 8 bytes); a dataclass's fields; a sequence's items, in order. The results
kept are frozen dataclasses and tuples, and every array in them is made read-only
(:func:`_read_only`), so one result may be handed to several callers: a caller that wrote into
it would fail at once, not change what the next one is given. At most
:data:`REMEMBERED` results are kept, the least recently used going first: the fits of one
group's validation, not a campaign's. The key holds the inputs, not the module constants
(:data:`ident.fit.group.solve.LOCAL_SEARCHES` and the like), which nothing changes inside a
set of folds. Inputs of more than
:data:`LARGEST_INPUT_BYTES` (a dense sweep) are fitted without a key: hashing them costs more
than a repeat, which validation does not make of them, would save. So are inputs of a kind the
key does not know (a pandas Series passed to :func:`ident.fit.channel.optimize.fit_rational`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import struct
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import ParamSpec, TypeVar

import numpy as np

__all__ = ["REMEMBERED", "content_key", "remembered", "remembering_fits"]

#: The most fit results kept per process.
REMEMBERED = 4096
#: Inputs with more array bytes than this are not remembered (a sweep of 10⁵ rows has 4 MB).
LARGEST_INPUT_BYTES = 1 << 22

Parameters = ParamSpec("Parameters")
Result = TypeVar("Result")

_STORES: list[OrderedDict] = []  # every remembered function's results, forgotten together
_remembering = False  # inside remembering_fits
_MISSING = object()  # a result not found yet


@functools.cache
def _field_names(kind: type) -> tuple[str, ...]:
    return tuple(item.name for item in dataclasses.fields(kind))


class _NoKey(Exception):
    """The inputs hold a value of no known content (a pandas Series, an array of objects), or
    more than :data:`LARGEST_INPUT_BYTES` of arrays: they are fitted without a key."""


class _Digest:
    """SHA-256 that counts the array bytes fed to it."""

    def __init__(self) -> None:
        self.hash = hashlib.sha256()
        self.update = self.hash.update
        self.array_bytes = 0


def _feed(digest: _Digest, value: object) -> None:
    """Add ``value``'s content to ``digest``, tagged by kind so that no two kinds collide."""
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:  # its bytes are addresses, not content
            raise _NoKey
        digest.array_bytes += value.nbytes
        if digest.array_bytes > LARGEST_INPUT_BYTES:
            raise _NoKey
        digest.update(f"a{value.dtype.str}{value.shape}".encode())
        digest.update(np.ascontiguousarray(value).data)
    elif isinstance(value, float):
        digest.update(b"f" + struct.pack("<d", value))
    elif isinstance(value, bool | int | str | type(None)):
        digest.update(f"{type(value).__name__}:{value!r};".encode())
    elif isinstance(value, list | tuple):
        digest.update(b"s%d[" % len(value))
        for item in value:
            _feed(digest, item)
        digest.update(b"]")
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        digest.update(f"d{type(value).__qualname__}(".encode())
        for name in _field_names(type(value)):
            _feed(digest, getattr(value, name))
        digest.update(b")")
    elif isinstance(value, np.floating | np.integer | np.bool_):
        _feed(digest, value.item())
    else:
        raise _NoKey


def content_key(*values: object) -> bytes | None:
    """The SHA-256 of ``values``' content (see the module docstring); None for inputs that are
    not remembered: more than :data:`LARGEST_INPUT_BYTES` of arrays, or a value of another kind
    than arrays, numbers, strings, None, sequences and dataclasses of them (a pandas Series).

    Examples
    --------
    >>> content_key(np.array([1.0, 2.0]), 0.5) == content_key(np.array([1.0, 2.0]), 0.5)
    True
    >>> content_key(np.array([1.0, 2.0])) == content_key(np.array([1.0, 2.0 + 2**-51]))
    False
    """
    digest = _Digest()
    try:
        for value in values:
            _feed(digest, value)
    except _NoKey:
        return None
    return digest.hash.digest()


def _read_only(value: object) -> None:
    """Make every array in ``value`` (a result: dataclasses, tuples, lists) read-only."""
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif isinstance(value, list | tuple):
        for item in value:
            _read_only(item)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for name in _field_names(type(value)):
            _read_only(getattr(value, name))


def remembered(fit: Callable[Parameters, Result]) -> Callable[Parameters, Result]:
    """``fit``, returning the result it gave before for inputs of the same content (a keyword
    argument is keyed by its name: the same inputs passed by position are another key, a miss)."""
    kept: OrderedDict[bytes, Result] = OrderedDict()
    _STORES.append(kept)

    @functools.wraps(fit)
    def remembering(*args: Parameters.args, **kwargs: Parameters.kwargs) -> Result:
        if not _remembering:
            return fit(*args, **kwargs)
        key = content_key(args, sorted(kwargs.items()))
        if key is None:
            return fit(*args, **kwargs)
        if key in kept:
            kept.move_to_end(key)
            return kept[key]
        result = fit(*args, **kwargs)
        _keep(key, result)
        return result

    def _keep(key: bytes, result: Result) -> None:
        _read_only(result)
        kept[key] = result
        while len(kept) > REMEMBERED:
            kept.popitem(last=False)

    def each(calls: Sequence[tuple], fit_many: Callable[[list[tuple]], list[Result]]) -> list[Result]:
        """``[fit(*arguments) for arguments in calls]``, remembered alike, where the calls that are
        not remembered are made together by one call of ``fit_many`` (the same results, found at
        once: :func:`ident.fit.group.solve.fit_poles_each`)."""
        if not _remembering:
            return fit_many(list(calls))
        keys = [content_key(arguments, []) for arguments in calls]
        results: list = [_MISSING] * len(calls)
        new = []  # each call not remembered, once: a repeat within the calls takes the first's result
        for k, key in enumerate(keys):
            if key is not None and key in kept:
                kept.move_to_end(key)
                results[k] = kept[key]
            elif key is None or key not in keys[:k]:
                new.append(k)
        for k, result in zip(new, fit_many([calls[k] for k in new]) if new else [], strict=True):
            results[k] = result
            if keys[k] is not None:
                _keep(keys[k], result)
        first = [keys.index(key) for key in keys]
        return [results[first[k]] if result is _MISSING else result for k, result in enumerate(results)]

    remembering.each = each  # type: ignore[attr-defined]
    return remembering


@contextmanager
def remembering_fits() -> Iterator[None]:
    """Remember the fits made inside this block; forget them all when the outermost block ends."""
    global _remembering
    outermost = not _remembering
    _remembering = True
    try:
        yield
    finally:
        if outermost:
            _remembering = False
            for kept in _STORES:
                kept.clear()
