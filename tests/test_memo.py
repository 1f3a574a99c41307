"""Fits remembered by the content of their inputs (ident.fit.memo): a hit is the same bytes as a fit."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ident.fit import memo
from ident.fit.group.model import ChannelData, ChannelPart, GroupStructure
from ident.fit.group.solve import fit_group, fit_poles
from ident.holdout import SCHEMES, fold_sets, folds, validate
from ident.source import load_source
from tests.conftest import SHIPPED_DATA


def test_equal_content_is_one_key_and_any_other_bit_shape_dtype_or_kind_is_another() -> None:
    omega = np.linspace(1.0, 3.0, 5)
    channel = ChannelData(omega, omega * (1 + 1j), np.ones(5))
    same = ChannelData(omega.copy(), (omega * (1 + 1j)).copy(), np.ones(5))
    assert memo.content_key(channel, 0.5, (1, 2)) == memo.content_key(same, 0.5, (1, 2))
    nudged = omega.copy()
    nudged[3] = np.nextafter(nudged[3], 9.0)
    others = [
        (ChannelData(nudged, omega * (1 + 1j), np.ones(5)), 0.5, (1, 2)),  # one bit of one frequency
        (channel, -0.5, (1, 2)),
        (channel, 0.5, (1, 2, 3)),
        (channel, 0.5, ((1, 2),)),
        (ChannelData(omega, omega * (1 + 1j), np.ones(5), phase_sigma_rad=0.05), 0.5, (1, 2)),
    ]
    assert all(memo.content_key(*other) != memo.content_key(channel, 0.5, (1, 2)) for other in others)
    assert memo.content_key(0.0) != memo.content_key(-0.0)
    assert memo.content_key(1) != memo.content_key(1.0) != memo.content_key(True)
    assert memo.content_key(np.zeros(4)) != memo.content_key(np.zeros((2, 2)))
    assert memo.content_key(np.zeros(4)) != memo.content_key(np.zeros(4, dtype=np.int64))
    assert memo.content_key({"a": 1}) is None  # a kind of no known content: not remembered
    assert memo.content_key(np.array([object()])) is None


def test_a_function_is_run_once_for_inputs_of_equal_content_inside_the_block_and_every_time_outside(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = []

    @memo.remembered
    def doubled(values: np.ndarray) -> float:
        calls.append(values)
        return float(2 * values.sum())

    assert doubled(np.array([1.0, 2.0])) == doubled(np.array([1.0, 2.0])) == 6.0
    assert len(calls) == 2  # outside remembering_fits: a plain fit pays no key
    with memo.remembering_fits():
        assert doubled(np.array([1.0, 2.0])) == doubled(np.array([1.0, 2.0])) == 6.0
        assert len(calls) == 3
        with memo.remembering_fits():  # an inner block keeps what the outer one remembers
            doubled(np.array([1.0, 2.0]))
        assert doubled(np.array([1.0, 2.5])) == 7.0 and len(calls) == 4
        monkeypatch.setattr(memo, "LARGEST_INPUT_BYTES", 8)  # a dense sweep: not remembered
        doubled(np.array([1.0, 2.0, 3.0]))
        doubled(np.array([1.0, 2.0, 3.0]))
        assert len(calls) == 6
        assert doubled(pd.Series([1.0, 2.0])) == doubled(pd.Series([1.0, 2.0])) == 6.0  # no key: each time
        assert len(calls) == 8
        monkeypatch.setattr(memo, "LARGEST_INPUT_BYTES", 1 << 22)
        monkeypatch.setattr(memo, "REMEMBERED", 1)  # the least recently used goes first
        doubled(np.array([3.0]))
        doubled(np.array([3.0]))
        assert len(calls) == 9
        doubled(np.array([1.0, 2.0]))
        assert len(calls) == 10
    with memo.remembering_fits():  # forgotten when the block ended
        doubled(np.array([1.0, 2.0]))
    assert len(calls) == 11


def test_a_remembered_result_cannot_be_written_into() -> None:
    """One result goes to every caller with the same inputs: its arrays are read-only."""

    @memo.remembered
    def spread(values: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        return values * 2, [values + 1]

    with memo.remembering_fits():
        doubled, [shifted] = spread(np.array([1.0, 2.0]))
        with pytest.raises(ValueError, match="read-only"):
            doubled[0] = 0.0
        with pytest.raises(ValueError, match="read-only"):
            shifted[0] = 0.0
        assert spread(np.array([1.0, 2.0]))[0].tolist() == [2.0, 4.0]


def test_calls_made_together_are_remembered_as_each_alone_and_only_the_new_ones_are_fitted() -> None:
    """``each``: the results of ``[fit(*a) for a in calls]``, in order; outside the block every call
    is fitted, inside it only those not remembered, once each (a repeat among them takes the first's
    result), and what they give is remembered for a call alone."""
    fitted: list[list[tuple]] = []

    @memo.remembered
    def doubled(values: np.ndarray) -> float:
        return float(2 * values.sum())

    def together(calls: list[tuple]) -> list[float]:
        fitted.append(calls)
        return [doubled.__wrapped__(*call) for call in calls]

    calls = [(np.array([1.0]),), (np.array([2.0]),), (np.array([1.0]),)]
    assert doubled.each(calls, together) == [2.0, 4.0, 2.0] and len(fitted[-1]) == 3
    with memo.remembering_fits():
        assert doubled(np.array([2.0])) == 4.0
        assert doubled.each([*calls, (np.array([5.0]),)], together) == [2.0, 4.0, 2.0, 10.0]
        assert [call[0].tolist() for call in fitted[-1]] == [[1.0], [5.0]]  # [2.0] remembered, [1.0] once
        assert doubled.each(calls, together) == [2.0, 4.0, 2.0] and len(fitted) == 2  # all remembered
        assert doubled.each([(pd.Series([1.0]),)] * 2, together) == [2.0, 2.0]  # no key: each fitted
        assert len(fitted[-1]) == 2


def test_a_remembered_group_fit_is_the_fit_made_afresh_to_the_last_bit() -> None:
    """A fold's data rebuilt from other objects (as another fold builds them) hit the fit already
    made, and that fit is what fitting them afresh gives."""
    omega = np.linspace(0.8, 5.0, 9)
    s = 1j * omega
    responses = [(2 * s + 5) / (s * s + 0.4 * s + 4) + 0.3, (-s + 3) / (s * s + 0.4 * s + 4) - 1.0]
    part = ChannelPart(True, 0)
    structure = GroupStructure(1, 0, (part, part), (part, part))

    def channels() -> list[ChannelData]:
        return [ChannelData(omega.copy(), g.copy(), np.ones(omega.size)) for g in responses]

    afresh = fit_group(channels(), structure)
    with memo.remembering_fits():
        first = fit_group(channels(), structure)
        assert fit_poles(channels(), 1, 0, (part, part), 1.0) is fit_poles(channels(), 1, 0, (part, part), 1.0)
        assert fit_group(channels(), structure) == first
    assert afresh.poles == first.poles
    assert [m.num.tobytes() + m.den.tobytes() for m in afresh.models] == [
        m.num.tobytes() + m.den.tobytes() for m in first.models
    ]


def test_fold_sets_hold_every_fold_once_in_order_each_set_one_group_and_scheme() -> None:
    source = load_source(SHIPPED_DATA)
    kinds = ("shared", "independent")
    expected = [(kind, fold) for kind in kinds for scheme in SCHEMES for fold in folds(source, scheme)]
    sets = fold_sets(source, kinds, SCHEMES)
    assert [(kind, fold) for kind, members in sets for fold in members] == expected
    assert all(len({(f.scheme, f.tank, f.motion) for f in members}) == 1 for _, members in sets)
    assert len(sets) == 2 * len(SCHEMES) * len(source.groups())


def test_validation_with_remembered_fits_is_validation_that_fits_every_fold(monkeypatch: pytest.MonkeyPatch) -> None:
    """LOX roll, loo and pairs: the folds' errors with the fits remembered are those with none kept."""
    source = load_source(SHIPPED_DATA)
    table = source.table
    lox_roll = table[(table["tank"] == "lox") & (table["motion"] == "roll")].reset_index(drop=True)
    source = type(source)(source.path, source.sha256, lox_roll)
    remembering = validate(source, ["shared"], ("loo", "pairs"))
    monkeypatch.setattr(memo, "REMEMBERED", 0)  # every result dropped as soon as it is kept
    fitting = validate(source, ["shared"], ("loo", "pairs"))
    assert remembering.errors == fitting.errors
    assert remembering.notes == fitting.notes
