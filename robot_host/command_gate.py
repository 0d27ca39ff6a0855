"""The robot host's command gate: safety filter and watchdog in front of the controller.

Every walking command from the wire passes here before the controller sees it:

1. finiteness and sanity (the codec already refuses NaN/inf and out-of-range wire values; the gate
   refuses them again for commands from any other source);
2. clipping into the command box [vx, vy, q_z, yaw_rate] limits (counted as ``clipped``);
3. rate limiting of each component (m/s^2, m/s, rad/s^2), so a jump never reaches the legs;
4. watchdog: with no valid command for ``watchdog_s`` the target decelerates to stepping in place
   at the current walking height (never rising into a ceiling) and the gate reports it once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hcnav.config import from_dict_strict


@dataclass(frozen=True)
class GateConfig:
    vx_range_mps: tuple[float, float] = (-0.6, 1.2)
    vy_range_mps: tuple[float, float] = (-0.5, 0.5)
    q_z_range_m: tuple[float, float] = (0.65, 1.0)
    yaw_rate_max_radps: float = math.radians(20.0)
    accel_max_mps2: float = 1.0
    height_rate_max_mps: float = 0.3
    yaw_accel_max_radps2: float = 1.0
    watchdog_s: float = 0.3

    def __post_init__(self) -> None:
        for name in ("vx_range_mps", "vy_range_mps", "q_z_range_m"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"GateConfig.{name} must be a finite (lo, hi) with lo < hi, got {(lo, hi)!r}")
        for name in ("yaw_rate_max_radps", "accel_max_mps2", "height_rate_max_mps",
                     "yaw_accel_max_radps2", "watchdog_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"GateConfig.{name} must be positive, got {value!r}")

    @staticmethod
    def from_dict(raw: dict) -> "GateConfig":
        return from_dict_strict(GateConfig, raw, "command gate")


class CommandGate:
    """Feed ``offer(c, now)`` with wire commands and read ``output(now, height)`` every tick."""

    def __init__(self, config: GateConfig = GateConfig(), initial_height_m: float = 1.0) -> None:
        self.config = config
        self.rejected = 0
        self.clipped = 0
        self.watchdog_trips = 0
        self.watchdog_active = True  # until the first command arrives the robot steps in place
        self._target = np.array([0.0, 0.0, initial_height_m, 0.0])
        self._out = self._target.copy()
        self._last_valid_s: float | None = None
        self._last_s: float | None = None

    def offer(self, command: np.ndarray, now_s: float) -> bool:
        """A command [vx, vy, q_z, yaw_rate]; returns False (and counts it) when refused."""
        c = np.asarray(command, dtype=float)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            self.rejected += 1
            return False
        cfg = self.config
        lows = np.array([cfg.vx_range_mps[0], cfg.vy_range_mps[0], cfg.q_z_range_m[0], -cfg.yaw_rate_max_radps])
        highs = np.array([cfg.vx_range_mps[1], cfg.vy_range_mps[1], cfg.q_z_range_m[1], cfg.yaw_rate_max_radps])
        clipped = np.clip(c, lows, highs)
        if not np.array_equal(clipped, c):
            self.clipped += 1
        self._target = clipped
        self._last_valid_s = now_s
        self.watchdog_active = False
        return True

    def output(self, now_s: float, current_height_m: float) -> tuple[np.ndarray, bool]:
        """The rate-limited command for this tick, and whether the watchdog tripped just now."""
        cfg = self.config
        tripped = False
        if not self.watchdog_active and (self._last_valid_s is None or now_s - self._last_valid_s > cfg.watchdog_s):
            self.watchdog_active = True
            self.watchdog_trips += 1
            tripped = True
            low, high = cfg.q_z_range_m
            self._target = np.array([0.0, 0.0, min(max(current_height_m, low), high, self._out[2]), 0.0])
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        step = np.array([cfg.accel_max_mps2, cfg.accel_max_mps2, cfg.height_rate_max_mps,
                         cfg.yaw_accel_max_radps2]) * dt
        self._out = self._out + np.clip(self._target - self._out, -step, step)
        return self._out.copy(), tripped
