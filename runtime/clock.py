"""Clocks: wall time and simulation time behind one interface.

Stamps on the wire are seconds of the clock in use. ``WallClock`` is UNIX time (comparable across
processes on one machine, and across NTP-synchronised computers). ``SimClock`` follows the
``clock`` topic that the simulating robot host publishes; ``ManualClock`` is advanced directly by
the in-process runtime.
"""

from __future__ import annotations

import threading
import time


class Clock:
    """Seconds since the clock's epoch; ``wait_until`` blocks until then (or ``stop`` is set)."""

    is_simulated = False

    def now(self) -> float:
        raise NotImplementedError

    def wait_until(self, t_s: float, stop: threading.Event) -> bool:
        """Block until ``now() >= t_s``; False when ``stop`` was set first."""
        raise NotImplementedError


class WallClock(Clock):
    def now(self) -> float:
        return time.time()

    def wait_until(self, t_s: float, stop: threading.Event) -> bool:
        while not stop.is_set():
            remaining = t_s - time.time()
            if remaining <= 0:
                return True
            if remaining > 0.002:
                stop.wait(remaining - 0.001)
            else:
                time.sleep(0)  # short final spin keeps high-rate loops on time
        return False


class SimClock(Clock):
    """Simulation time, advanced by ``advance`` (the ``clock`` subscriber calls it)."""

    is_simulated = True

    def __init__(self, start_s: float = 0.0) -> None:
        self._now = start_s
        self._cond = threading.Condition()
        self.real_time_factor = 0.0

    def now(self) -> float:
        return self._now

    def advance(self, t_s: float, real_time_factor: float = 0.0) -> None:
        with self._cond:
            if t_s > self._now:
                self._now = t_s
            self.real_time_factor = real_time_factor
            self._cond.notify_all()

    def wait_until(self, t_s: float, stop: threading.Event) -> bool:
        with self._cond:
            while self._now < t_s:
                if stop.is_set():
                    return False
                self._cond.wait(0.05)
        return not stop.is_set()


class ManualClock(Clock):
    """Time set by its owner only (the in-process runtime); never waits."""

    is_simulated = True

    def __init__(self, start_s: float = 0.0) -> None:
        self._now = start_s

    def now(self) -> float:
        return self._now

    def set(self, t_s: float) -> None:
        if t_s < self._now:
            raise ValueError(f"time cannot go back from {self._now} to {t_s}")
        self._now = t_s

    def wait_until(self, t_s: float, stop: threading.Event) -> bool:
        raise RuntimeError("ManualClock does not wait; the in-process runtime advances it")
