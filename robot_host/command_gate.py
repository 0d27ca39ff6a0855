"""The robot host's command gate: safety filter and watchdog in front of the controller.

Every walking command c = [vx, vy, q_z, yaw_rate] from the wire passes here before the controller
sees it:

1. finiteness and sanity (the codec already refuses NaN/inf and out-of-range wire values; the gate
   refuses them again for commands from any other source), counted as ``rejected``;
2. the command box: a command with a component outside its [lo, hi] limit is counted as ``clipped``
   and its yaw rate is clipped into [-yaw_rate_max, yaw_rate_max] (independent of the rest, paper
   §III-C);
3. X_cfeas: the gait parameter p = [vx, vy, q_z] is replaced by its projection onto X_cfeas ∩ box
   (``feasible_set.py``; Euclidean with the height weighted by ``height_weight``, so an infeasible
   command is slowed down rather than raised), the set of the measured slope that
   ``closed_loop_data.choose_slope`` picks from the estimated ground slope (the planning host's
   rule: nearest, with hysteresis); a command whose box-clipped p lies outside X_cfeas is counted
   as ``projected``.
   With ``feasible_set = "none"`` p is only clipped into the box;
4. watchdog: with no valid command for ``watchdog_s`` the target becomes stepping in place at the
   current walking height (never rising into a ceiling; projected onto X_cfeas as well) and the
   gate reports it once.

The gate does not rate-limit: the controller's target update is the command path's one rate
limiter. The gate hands it X_cfeas ∩ box (``region``); where limiting each axis on its own would
leave that convex set, the limiter moves p along the straight segment from its present target to
the gate's output, both ends in the set, so every target in between is in it too (two limiters in
series, the second limiting each axis on its own regardless, left the set:
``tests/safety/test_command_path.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from closed_loop_data import DATA_DIR
from messages import limits
from runtime.config import from_dict_strict, require_positive
from robot_host.feasible_set import FeasibleSets, Polytope, load_feasible_sets

# The closed-loop data folder shared with the planning host (package ``closed_loop_data``).
DEFAULT_FEASIBLE_SET = str(DATA_DIR)


@dataclass(frozen=True)
class GateConfig:
    # the command box (``messages.limits``: the envelope hcnav walks in)
    vx_range_mps: tuple[float, float] = limits.BOX_VX_MPS.as_tuple()
    vy_range_mps: tuple[float, float] = limits.BOX_VY_MPS.as_tuple()
    q_z_range_m: tuple[float, float] = limits.BOX_Q_Z_M.as_tuple()
    yaw_rate_max_radps: float = limits.BOX_YAW_RATE_RADPS.hi
    watchdog_s: float = 0.3
    # a closed_loop_<slope>.json file, a folder of them (one set per slope), or "none" (box only)
    feasible_set: str = DEFAULT_FEASIBLE_SET
    # w of the projection metric ||(dvx, dvy, w dq_z)||: > 1 slows down rather than rising (feasible_set.py)
    height_weight: float = 30.0
    # which slope's set (closed_loop_data.choose_slope): switch once the estimated ground slope is this
    # much nearer the new slope than the current one (the planning host's slope_hysteresis_deg default)
    slope_hysteresis_deg: float = 2.0

    def __post_init__(self) -> None:
        if not isinstance(self.feasible_set, str) or not self.feasible_set:
            raise ValueError(f"GateConfig.feasible_set must be a path or 'none', got {self.feasible_set!r}")
        for name in ("vx_range_mps", "vy_range_mps", "q_z_range_m"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"GateConfig.{name} must be a finite (lo, hi) with lo < hi, got {(lo, hi)!r}")
        require_positive(self, ("yaw_rate_max_radps", "watchdog_s", "height_weight"))
        if not (math.isfinite(self.slope_hysteresis_deg) and self.slope_hysteresis_deg >= 0):
            raise ValueError(f"GateConfig.slope_hysteresis_deg must be >= 0, got {self.slope_hysteresis_deg!r}")

    @staticmethod
    def from_dict(raw: dict) -> "GateConfig":
        return from_dict_strict(GateConfig, raw, "command gate")


class CommandGate:
    """Feed ``offer(c, now, slope)`` with wire commands and read ``output(now, height)`` every tick.

    Raises :class:`robot_host.feasible_set.FeasibleSetError` (a ``ValueError``) at construction
    when the configured feasible set cannot be loaded: the robot host refuses to start."""

    def __init__(self, config: GateConfig = GateConfig(), initial_height_m: float = 1.0) -> None:
        self.config = config
        self.rejected = 0
        self.clipped = 0
        self.projected = 0
        self.watchdog_trips = 0
        self.watchdog_active = True  # until the first command arrives the robot steps in place
        cfg = config
        self._lows = np.array([cfg.vx_range_mps[0], cfg.vy_range_mps[0], cfg.q_z_range_m[0], -cfg.yaw_rate_max_radps])
        self._highs = np.array([cfg.vx_range_mps[1], cfg.vy_range_mps[1], cfg.q_z_range_m[1], cfg.yaw_rate_max_radps])
        self.feasible_sets: FeasibleSets | None = None
        self.slope_deg: float | None = None  # the slope whose X_cfeas is in use
        if cfg.feasible_set.lower() != "none":
            self.feasible_sets = load_feasible_sets(cfg.feasible_set, self._lows[:3], self._highs[:3],
                                                    cfg.height_weight)
            self.slope_deg = self.feasible_sets.choose(0.0)
        self._target = np.array([0.0, 0.0, initial_height_m, 0.0])
        self._last_valid_s: float | None = None

    def polytope(self) -> Polytope | None:
        """X_cfeas ∩ box of the slope in use (None with ``feasible_set = "none"``)."""
        return None if self.feasible_sets is None else self.feasible_sets.polytope(self.slope_deg)

    def region(self) -> np.ndarray | None:
        """Half-spaces [n, d] (n . p + d <= 0) of X_cfeas ∩ box in use, for the controller's rate
        limiter (``WalkingController.feasible_region``); None without a feasible set (the box is
        axis-aligned: limiting each axis on its own cannot leave it)."""
        polytope = self.polytope()
        return None if polytope is None else polytope.faces

    def _feasible(self, p: np.ndarray) -> np.ndarray:
        """p = [vx, vy, q_z] moved onto X_cfeas ∩ box (onto the box alone without a feasible set)."""
        polytope = self.polytope()
        return np.clip(p, self._lows[:3], self._highs[:3]) if polytope is None else polytope.project(p)

    def offer(self, command: np.ndarray, now_s: float, ground_slope_deg: float = 0.0) -> bool:
        """A command [vx, vy, q_z, yaw_rate]; returns False (and counts it) when refused.

        ``ground_slope_deg``: the estimated slope of the ground along the heading (+ uphill), which
        picks the X_cfeas (``closed_loop_data.choose_slope``, with ``slope_hysteresis_deg``)."""
        c = np.asarray(command, dtype=float)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            self.rejected += 1
            return False
        if self.feasible_sets is not None and math.isfinite(ground_slope_deg):
            self.slope_deg = self.feasible_sets.choose(float(ground_slope_deg), self.slope_deg,
                                                       self.config.slope_hysteresis_deg)
        boxed = np.clip(c, self._lows, self._highs)
        if not np.array_equal(boxed, c):
            self.clipped += 1
        polytope = self.polytope()
        if polytope is None:
            p = boxed[:3]
        else:
            if not polytope.contains(boxed[:3]):
                self.projected += 1
            p = polytope.project(c[:3])  # = boxed[:3] when that is in X_cfeas
        self._target = np.append(p, boxed[3])
        self._last_valid_s = now_s
        self.watchdog_active = False
        return True

    def output(self, now_s: float, current_height_m: float) -> tuple[np.ndarray, bool]:
        """The command for this tick (a new array), and whether the watchdog tripped just now."""
        cfg = self.config
        tripped = False
        if not self.watchdog_active and (self._last_valid_s is None or now_s - self._last_valid_s > cfg.watchdog_s):
            self.watchdog_active = True
            self.watchdog_trips += 1
            tripped = True
            low, high = cfg.q_z_range_m
            stand = np.array([0.0, 0.0, min(max(current_height_m, low), high, self._target[2])])
            self._target = np.append(self._feasible(stand), 0.0)
        return self._target.copy(), tripped
