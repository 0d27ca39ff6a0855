"""A progress bar with an ETA for batches of long trials (``hcnav eval``), on standard error.

On a terminal one bar line is redrawn every second, each finished trial's line printed above it::

    [3/10] height_constrained seed 2: goal_reached
    eval [#########---------------------]  3/10  1 reused  2.1 min elapsed  ETA 4.9 min

Elsewhere (a log file, CI) every finished trial prints one plain line with the same figures::

    [3/10] height_constrained seed 2: goal_reached; 2.1 min elapsed, ETA 4.9 min

The ETA assumes every trial left takes the median wall time of the trials run so far: the running
ones (``workers`` at a time) end when they have run that long, each queued one starts on the first
worker that frees up. Results reused from an earlier run count toward the count but not toward the
ETA; before the first trial ends the ETA is unknown ("?"). On a terminal it counts down between
two trials' ends.
"""

from __future__ import annotations

import statistics
import sys
import threading
import time
from typing import Callable, TextIO


def clock_text(s: float | None) -> str:
    """``"42 s"``, ``"3.5 min"``, ``"1.2 h"``; ``"?"`` for None."""
    if s is None:
        return "?"
    if s >= 5400:
        return f"{s / 3600:.1f} h"
    return f"{s / 60:.1f} min" if s >= 90 else f"{s:.0f} s"


def eta_s(trial_times_s: list[float], running_since_s: list[float], queued: int, workers: int) -> float | None:
    """Seconds until the running trials (each running for ``running_since_s``) and ``queued`` more
    are done, every trial taking the median of ``trial_times_s``, ``workers`` at a time (a queued
    trial takes the first worker that frees up); None before any trial ran."""
    if not running_since_s and queued <= 0:
        return 0.0
    if not trial_times_s:
        return None
    median = statistics.median(trial_times_s)
    free_at = sorted(max(0.0, median - since) for since in running_since_s)
    free_at += [0.0] * max(0, workers - len(free_at))
    for _ in range(max(0, queued)):
        free_at[0] += median
        free_at.sort()
    return max(free_at)


class Progress:
    """Counts ``total`` trials of which ``to_run`` really run (the rest are reused)."""

    def __init__(self, total: int, to_run: int, workers: int, label: str = "eval",
                 stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic,
                 width: int = 30, refresh_s: float = 1.0) -> None:
        self.total, self.to_run, self.workers, self.label = total, to_run, max(1, workers), label
        self.stream = sys.stderr if stream is None else stream
        self.clock, self.width = clock, width
        self.started = clock()
        self.done = self.reused = 0
        self.trial_times_s: list[float] = []
        self._eta_at: tuple[float, float | None] = (self.started, None if to_run else 0.0)  # (when, ETA then)
        # when each running trial started: the pool keeps ``workers`` of them running, and a worker
        # that finishes one starts the next
        self._running = [self.started] * min(self.workers, to_run)
        self._queued = to_run - len(self._running)
        self._lock = threading.Lock()
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self._stop = threading.Event()
        self._ticker = None
        if self.tty:
            self.stream.write(self.bar())
            self.stream.flush()
        if self.tty and refresh_s > 0:
            self._ticker = threading.Thread(target=self._tick, args=(refresh_s,), daemon=True)
            self._ticker.start()

    # -- figures --------------------------------------------------------------------------------
    def elapsed_s(self) -> float:
        return self.clock() - self.started

    def eta_s(self) -> float | None:
        """The ETA of the last finished trial, counting down since then."""
        when, eta = self._eta_at
        return None if eta is None else max(0.0, eta - (self.clock() - when))

    def finish(self, line: str, trial_s: float | None) -> None:
        """One trial done (``trial_s`` its wall time; None: reused) and its line."""
        with self._lock:
            self.done += 1
            now = self.clock()
            if trial_s is None:
                self.reused += 1
            else:
                self.trial_times_s.append(trial_s)
                if self._running:  # the trial that ended: the one whose start fits its wall time best
                    self._running.remove(min(self._running, key=lambda t0: abs(now - trial_s - t0)))
                if self._queued > 0:
                    self._queued -= 1
                    self._running.append(now)
            self._eta_at = (now, eta_s(self.trial_times_s, [now - t0 for t0 in self._running], self._queued,
                                       self.workers))
            head = f"[{self.done}/{self.total}] {line}"
            if self.tty:
                self.stream.write("\r\033[K" + head + "\n" + self.bar())
            else:
                self.stream.write(f"{head}; {clock_text(self.elapsed_s())} elapsed, ETA {clock_text(self.eta_s())}\n")
            self.stream.flush()

    def bar(self) -> str:
        filled = int(self.width * self.done / self.total) if self.total else self.width
        reused = f"  {self.reused} reused" if self.reused else ""
        return (f"{self.label} [{'#' * filled}{'-' * (self.width - filled)}] {self.done:>{len(str(self.total))}}/"
                f"{self.total}{reused}  {clock_text(self.elapsed_s())} elapsed  ETA {clock_text(self.eta_s())}")

    # -- terminal -------------------------------------------------------------------------------
    def _tick(self, every_s: float) -> None:
        while not self._stop.wait(every_s):
            with self._lock:
                self.stream.write("\r\033[K" + self.bar())
                self.stream.flush()

    def close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        if self.tty:
            with self._lock:
                self.stream.write("\r\033[K" + self.bar() + "\n")
                self.stream.flush()
