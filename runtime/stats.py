"""Bounded statistics for long-running daemons: the most recent samples in a ring buffer.

A daemon that appends every loop period or solve time to a list grows without bound (or, capped,
freezes its statistics once the cap is reached). ``RecentSamples`` keeps the last ``capacity``
values in fixed memory and counts every value ever added, so percentiles always describe the
recent past and memory stays flat however long the daemon runs.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

__all__ = ["RecentSamples"]


class RecentSamples:
    """The last ``capacity`` samples of one statistic and the number ever added (``count``).

    One thread may ``add`` while another reads: ``values`` takes a snapshot (CPython copies a
    deque of floats without releasing the interpreter lock)."""

    def __init__(self, capacity: int) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be a positive integer, got {capacity!r}")
        self.capacity = capacity
        self.count = 0
        self._recent: deque[float] = deque(maxlen=capacity)

    def add(self, value: float) -> None:
        self._recent.append(float(value))
        self.count += 1

    def __len__(self) -> int:
        return len(self._recent)

    def values(self) -> np.ndarray:
        """The recent samples, oldest first (a new array)."""
        return np.array(list(self._recent), dtype=np.float64)

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0..100) of the recent samples; NaN when there are none."""
        values = self.values()
        return float(np.percentile(values, q)) if values.size else math.nan
