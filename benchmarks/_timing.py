"""Per-call timing helpers shared by the benchmark scripts (median and p99, in us)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


def per_call_us(
    fn: Callable[..., Any], args: Sequence[tuple[Any, ...]], repeat: int = 1
) -> tuple[float, float]:
    """Time ``fn(*a)`` for each ``a`` in ``args`` (``repeat`` passes); return (median, p99) [us]."""
    samples = np.empty(len(args) * repeat)
    k = 0
    clock = time.perf_counter_ns
    for _ in range(repeat):
        for a in args:
            t0 = clock()
            fn(*a)
            samples[k] = clock() - t0
            k += 1
    # Subtract the timer's own overhead (an empty call), measured the same way.
    empty = np.empty(2000)
    for i in range(empty.size):
        t0 = clock()
        empty[i] = clock() - t0
    overhead = float(np.median(empty))
    samples = np.maximum(samples - overhead, 0.0) / 1e3
    return float(np.median(samples)), float(np.percentile(samples, 99))


def best_run(build: Callable[[], Any], repeat: int,
             clock: Callable[[], float] = time.perf_counter) -> tuple[float, Any]:
    """Best time [s] of ``build().run()`` over ``repeat`` passes after a warm-up pass
    (which loads or compiles the kernels), and the last object built."""
    best = float("inf")
    obj = None
    for _ in range(repeat + 1):
        obj = build()
        t0 = clock()
        obj.run()
        best = min(best, clock() - t0)
    return best, obj
