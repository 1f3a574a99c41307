"""A channel's model structure: numerator order, denominator order and the delay."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from ident.errors import ModelSpecError
from ident.fit.delay import FREE, NONE
from ident.paper.table2 import table2_orders


@dataclass(frozen=True)
class Structure:
    """The shape of :math:`e^{-\\tau s} N(s)/D(s)`.

    ``delay`` is ``"auto"`` (τ ≥ 0 is fitted), ``"none"`` (τ = 0) or a fixed τ in seconds.
    """

    num_order: int
    den_order: int
    delay: str | float = NONE

    def __post_init__(self) -> None:
        for name in ("num_order", "den_order"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                raise ModelSpecError(f"{name} must be a whole number >= 0, got {value!r}")
        if isinstance(self.delay, str):
            if self.delay not in (FREE, NONE):
                raise ModelSpecError(f"delay must be 'auto', 'none' or seconds, got {self.delay!r}")
        elif not math.isfinite(self.delay) or self.delay < 0:
            raise ModelSpecError(f"a fixed delay must be a finite number of seconds >= 0, got {self.delay!r}")

    @property
    def delay_is_free(self) -> bool:
        return self.delay == FREE

    @property
    def fixed_delay_s(self) -> float:
        """τ when it is not fitted (0 for ``"none"``)."""
        return 0.0 if isinstance(self.delay, str) else float(self.delay)

    @property
    def n_real_parameters(self) -> int:
        """Real parameters to estimate: m+1 numerator and n denominator coefficients, and τ."""
        return self.num_order + 1 + self.den_order + int(self.delay_is_free)

    def describe(self) -> str:
        if self.delay == FREE:
            delay = "fitted delay"
        elif self.delay == NONE:
            delay = "no delay"
        else:
            delay = f"delay fixed at {self.delay} s"
        return f"num order {self.num_order}, den order {self.den_order}, {delay}"


@cache
def table2_preset() -> dict[tuple[str, str], Structure]:
    """The paper's structure for each of its 12 channels (Table 2, :func:`ident.paper.table2.table2_orders`):
    orders, and a delay or not; the ``table2`` preset of independent fits.

    Examples
    --------
    >>> table2_preset()["lox", "Fsz"], table2_preset()["lox", "Msy"].delay
    (Structure(num_order=2, den_order=0, delay='none'), 'auto')
    """
    return {key: Structure(m, n, FREE if delay else NONE) for key, (m, n, delay) in table2_orders().items()}


def resolve_structure(
    tank: str,
    channel: str,
    num_order: int | None = None,
    den_order: int | None = None,
    delay: str | float | None = None,
) -> Structure:
    """The structure to fit: the ``table2`` preset, with any order or delay given overriding it.

    Raises
    ------
    ModelSpecError
        for a channel outside the preset when an order is not given.
    """
    preset = table2_preset().get((tank, channel))
    if preset is None and (num_order is None or den_order is None):
        raise ModelSpecError(
            f"{tank}/{channel} is not one of the paper's 12 channels, so the table2 preset has no structure "
            "for it: give --num-order and --den-order"
        )
    return Structure(
        num_order=preset.num_order if num_order is None else num_order,
        den_order=preset.den_order if den_order is None else den_order,
        delay=(preset.delay if preset else NONE) if delay is None else delay,
    )
