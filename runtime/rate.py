"""Periodic tasks that tick at declared rates on any clock, counting overruns.

A tick that finishes after the next deadline is an overrun: the missed deadlines are skipped (never
bunched up) and counted, so a slow task degrades its rate instead of its latency.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable


@dataclass
class Periodic:
    name: str
    rate_hz: float
    callback: Callable[[float], None]
    next_s: float = 0.0
    ticks: int = 0
    overruns: int = 0
    busy_s: float = field(default=0.0)

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"periodic task {self.name!r}: rate_hz must be positive, got {self.rate_hz}")
        self.period_s = 1.0 / self.rate_hz

    def start(self, now_s: float) -> None:
        self.next_s = now_s

    def due(self, now_s: float) -> bool:
        return now_s >= self.next_s - 1e-12

    def finish(self, now_s: float) -> None:
        """Advance the deadline after a tick that ended at ``now_s``; count skipped deadlines."""
        self.ticks += 1
        self.next_s += self.period_s
        if now_s > self.next_s:
            missed = int((now_s - self.next_s) / self.period_s) + 1
            self.overruns += missed
            self.next_s += missed * self.period_s
