"""Benchmark: the small kernel of the channel fit's inner loop against numpy's own.

``ident.fit.channel.problem`` multiplies the denominator's factors at 15–40 frequencies, some
10⁵ times in an automatic structure. This prints, per call, the time of its ``_product`` against
``np.prod``, on the sizes of the paper's channels, so that the kernel stays only while it is
faster (a hand-written Horner loop was 1.14× ``np.polyval``, within the noise, and went).

Run from the repository root::

    python benchmarks/bench_kernels.py
"""

from __future__ import annotations

import platform
import timeit

import numpy as np

from ident.fit.channel.problem import _product


def per_call_us(statement, number: int = 20000) -> float:
    return min(timeit.repeat(statement, number=number, repeat=5)) / number * 1e6


def main() -> None:
    s = 1j * np.linspace(0.5, 1.8, 18)
    factors = [s * s + 0.3 * s + 1.0, s + 0.8, s * s + 0.1 * s + 2.0]
    print(f"machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}")
    print("| kernel | ident µs | numpy µs | numpy / ident |")
    print("|---|---|---|---|")
    for name, ours, theirs in (
        ("product of 3 factors, 18 points", lambda: _product(factors), lambda: np.prod(factors, axis=0)),
    ):
        a, b = per_call_us(ours), per_call_us(theirs)
        print(f"| {name} | {a:.2f} | {b:.2f} | {b / a:.2f}× |")


if __name__ == "__main__":
    main()
