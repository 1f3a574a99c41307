"""The harmonic data behind a fit: the validated table, its path and its SHA-256."""

from __future__ import annotations

import difflib
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ident._files import sha256_of_file
from ident.data.harmonic import (
    channel_frame,
    joined_codes,
    load_harmonic_table,
    name_codes,
    phase_unit_warnings,
    rows_by_code,
    select_channel,
)
from ident.data.resolution import amplitude_step, phase_step_deg
from ident.errors import DataError, ModelSpecError
from ident.models.document import Provenance
from ident.shipped import input_or_shipped, recorded_path
from ident.version import __version__

#: pandas 3 copies on write: a shallow copy then shares the data until either side changes it.
_COPY_ON_WRITE = int(pd.__version__.split(".")[0]) >= 3


@dataclass(frozen=True)
class DataSource:
    """A validated harmonic table and where it came from."""

    path: str
    sha256: str
    table: pd.DataFrame
    #: the tank, motion and channel columns as integer codes, where the reader has them
    #: (:func:`ident.data.harmonic.load_harmonic_table`); else worked out when first asked
    name_codes: dict[str, NDArray] | None = field(default=None, repr=False, compare=False)
    #: what is found once from the table: (tank, name) pairs, a channel's rows
    _found: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def provenance(self) -> Provenance:
        return Provenance(data_file=self.path, data_sha256=self.sha256, ident_version=__version__)

    def channels(self) -> list[tuple[str, str]]:
        """(tank, channel) pairs in file order."""
        return list(self._pairs("channel"))

    def groups(self) -> list[tuple[str, str]]:
        """(tank, motion) pairs in file order."""
        return list(self._pairs("motion"))

    def codes(self) -> dict[str, Any]:
        """The tank, motion and channel columns as integer codes
        (:func:`ident.data.harmonic.name_codes`): the reader's, else worked out once."""
        if "codes" not in self._found:
            self._found["codes"] = self.name_codes if self.name_codes is not None else name_codes(self.table)
        return self._found["codes"]

    def _triples(self) -> list[tuple[str, str, str]]:
        """The (tank, motion, channel) triples in file order, found once on integer codes (the
        table does not change)."""
        if "triples" not in self._found:
            codes = self.codes()
            triple = joined_codes(joined_codes(codes["tank"], codes["motion"]), codes["channel"])
            first = np.flatnonzero(~pd.Series(triple).duplicated().to_numpy())
            names = self.table[["tank", "motion", "channel"]].take(first)
            self._found["triples"] = [(str(t), str(m), str(c)) for t, m, c in names.itertuples(index=False)]
        return self._found["triples"]

    def _pairs(self, column: str) -> tuple[tuple[str, str], ...]:
        # a pair's first row is its first triple's: the same order as the pairs' own first rows
        index = 1 if column == "motion" else 2
        return tuple(dict.fromkeys((t[0], t[index]) for t in self._triples()))

    def resolve(self, kind: Literal["tank", "channel"], given: str, tank: str | None = None) -> str:
        """The ``kind`` name of the file that ``given`` means: itself, else the one name that
        differs from it only in case (``LOX`` for ``lox``); the channels are those of ``tank``.

        Raises
        ------
        DataError
            where no name matches, with the near misses (``lx``: did you mean lox?), or where
            several differ from ``given`` only in case, naming them.
        """
        pairs = self.channels()
        names = list(dict.fromkeys(t for t, _ in pairs) if kind == "tank" else (c for t, c in pairs if t == tank))
        if given in names:
            return given
        folded = [name for name in names if name.casefold() == given.casefold()]
        if len(folded) == 1:
            return folded[0]
        where = "" if kind == "tank" else f" of tank {tank!r}"
        if folded:
            raise DataError(f"{self.path}: {kind} {given!r} could be {' or '.join(map(repr, folded))}: give it exactly")
        by_folded = {name.casefold(): name for name in names}
        close = [by_folded[n] for n in difflib.get_close_matches(given.casefold(), list(by_folded), n=3, cutoff=0.6)]
        hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
        raise DataError(f"{self.path}: no {kind} {given!r}{where}{hint}; the file holds {', '.join(names) or 'none'}")

    def group_channels(self, tank: str, motion: str) -> list[str]:
        """The channels of ``tank`` under ``motion``, in file order.

        Raises
        ------
        ModelSpecError
            where the file has no rows of that tank under that motion, naming the tank's motions.
        """
        found = [c for t, m, c in self._triples() if t == tank and m == motion]  # in file order
        if not found:
            table = self.table
            motions = sorted(set(table.loc[table["tank"] == tank, "motion"]))
            raise ModelSpecError(
                f"{self.path}: no rows for tank {tank!r} under motion {motion!r} "
                f"(its motions: {', '.join(motions) or 'none; no such tank'})"
            )
        return found

    def phase_step_deg(self) -> float | None:
        """The grid the file's phases lie on (:func:`ident.data.resolution.phase_step_deg`),
        found over the whole file: a channel's few phases can lie on a coarser grid by chance."""
        if "phase_step" not in self._found:
            self._found["phase_step"] = phase_step_deg(self.table["output_phase_deg"])
        return self._found["phase_step"]

    def amplitude_step(self) -> float | None:
        """The grid the file's output amplitudes lie on (:func:`ident.data.resolution.amplitude_step`),
        in their units, found over the whole file as :meth:`phase_step_deg` is."""
        if "amplitude_step" not in self._found:
            self._found["amplitude_step"] = amplitude_step(self.table["output_amplitude"])
        return self._found["amplitude_step"]

    def rows(self, tank: str, channel: str) -> pd.DataFrame:
        """The rows of ``tank``/``channel``, sorted by input amplitude then ω (as
        :func:`ident.data.harmonic.select_channel` sorts them): found once, on the integer codes
        of the names, as a fit and its document both ask (comparing 4·10⁶ names took 1.2 s).
        A copy each time, so that no caller can change what the next one gets (under pandas'
        copy-on-write, a lazy one)."""
        key = f"rows\0{tank}\0{channel}"
        if key not in self._found:
            index = self._channel_rows().get((tank, channel))
            if index is None:  # select_channel words the miss
                self._found[key] = select_channel(self.table, tank, channel, self.path)
            else:
                self._found[key] = channel_frame(self.table, index)
        return self._found[key].copy(deep=not _COPY_ON_WRITE)

    def _channel_rows(self) -> dict[tuple[str, str], NDArray[np.intp]]:
        """The row indices of each (tank, channel) pair, in file order."""
        if "channel_rows" not in self._found:
            codes = self.codes()
            table = self.table
            groups = rows_by_code(joined_codes(codes["tank"], codes["channel"]))
            self._found["channel_rows"] = {
                (str(table["tank"].iat[g[0]]), str(table["channel"].iat[g[0]])): g for g in groups
            }
        return self._found["channel_rows"]


def model_filename(tank: str, channel: str) -> str:
    """``<tank>_<channel>.json``, with characters unsafe in file names replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", f"{tank}_{channel}") + ".json"


def load_source(path: str | os.PathLike[str], name: str | None = None) -> DataSource:
    """Load and validate a harmonic CSV, remembering its path and SHA-256.

    ``name`` is the path recorded in provenance (default: ``path`` as given; the package's copy of
    the Appendix-B data as ``cfd_data/appendix_b.csv``, see :mod:`ident.shipped`). The path
    ``cfd_data/appendix_b.csv`` in a folder that lacks it reads the package's copy, as the
    command line does.
    """
    path = input_or_shipped(Path(path))
    table, codes = load_harmonic_table(path)
    source = DataSource(path=name or recorded_path(path), sha256=sha256_of_file(path), table=table, name_codes=codes)
    _check_file_names(source)
    return source


def _check_file_names(source: DataSource) -> None:
    """Refuse two (tank, channel) pairs whose models would share one file (``aft`` + ``lox_Fsx``
    and ``aft_lox`` + ``Fsx``, or names that differ only in characters a file name cannot hold):
    one would overwrite the other."""
    seen: dict[str, tuple[str, str]] = {}
    for pair in source.channels():
        name = model_filename(*pair)
        if name in seen:
            first = "/".join(seen[name])
            raise DataError(
                f"{source.path}: {first} and {'/'.join(pair)} would both be written to {name}: rename a tank or "
                "a channel"
            )
        seen[name] = pair


def data_warnings(source: DataSource) -> list[str]:
    """What looks wrong in the data without being invalid (phases that look like radians)."""
    return phase_unit_warnings(source.table, source.path, source.codes())
