#!/usr/bin/env python3
"""Print how long three small Python workloads take here: run it on the host and in the QEMU guest, and the ratio
is how much slower the guest runs the rig's kind of code (a node's tick: interpreted arithmetic, small numpy ops).

    python3 scripts/python_speed.py
    scripts/vcan-vm -- python3 scripts/python_speed.py

The interpreter's start and the imports are outside the timings (in the guest a fresh process pays ~1.5 s and
``import numpy, cantools, can`` 6-11 s: docs/vcan-vm.md). Prints figures; asserts nothing.
"""
from __future__ import annotations

import time

import numpy as np


def integer_loop(n: int = 2_000_000) -> int:
    total = 0
    for i in range(n):
        total += i * i
    return total


def float_loop(n: int = 1_000_000) -> float:
    y = 1.0
    for _ in range(n):
        y = y * 1.0000001 + 0.1
    return y


def small_numpy(n: int = 100_000) -> float:
    x = np.ones(3)
    for _ in range(n):
        x = x * 1.0001 + 0.5
    return float(x[0])


def main() -> None:
    figures = []
    for label, work in (("integer loop (2e6)", integer_loop), ("float loop (1e6)", float_loop),
                        ("3-element numpy ops (1e5)", small_numpy)):
        started = time.perf_counter()
        work()
        figures.append(f"{label}: {time.perf_counter() - started:.3f} s")
    print("; ".join(figures))


if __name__ == "__main__":
    main()
