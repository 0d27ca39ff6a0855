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
from messages import WalkCommand, limits
from runtime.config import from_dict_strict, require_positive
from robot_host.feasible_set import FeasibleSets, Polytope, load_feasible_sets

# The closed-loop data folder shared with the planning host (package ``closed_loop_data``).
DEFAULT_FEASIBLE_SET = str(DATA_DIR)


@dataclass(frozen=True)
class GateConfig:
    # the command box (``messages.limits``: the envelope hcnav walks in)
    vx_range_mps: tuple[float, float] = limits.BOX_VX_MPS.as_tuple()
    vy_range_mps: tuple[float, float] = limits.BOX_VY_MPS.as_tuple()  # the box's (lo, hi) of vy, m/s (+ left)
    q_z_range_m: tuple[float, float] = limits.BOX_Q_Z_M.as_tuple()  # the box's (lo, hi) of the walking height q_z, m
    yaw_rate_max_radps: float = limits.BOX_YAW_RATE_RADPS.hi  # yaw rates clipped into +-this, rad/s (20 deg/s)
    # with no valid command for this long (s) the target becomes stepping in place at the current
    # walking height (reported once); until the first command the robot steps in place
    watchdog_s: float = 0.3
    # a closed_loop_<slope>.json file, a folder of them (one set per slope), or "none" (box only)
    feasible_set: str = DEFAULT_FEASIBLE_SET
    # w of the projection metric ||(dvx, dvy, w dq_z)||: > 1 slows down rather than rising (feasible_set.py)
    height_weight: float = 30.0
    # which slope's set (closed_loop_data.choose_slope): switch once the estimated ground slope is this
    # much past the boundary between two sets (the planning host's slope_hysteresis_deg default)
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


@dataclass(frozen=True, slots=True)
class GatedCommand:
    """A wire command the gate has accepted and made safe for every measured slope
    (``CommandGate.prepare``, off the control thread): what the 2 kHz tick applies without any
    projection of its own (``CommandGate.apply``).

    ``commands[i]`` is the box-clipped command with p moved onto X_cfeas ∩ box of
    ``FeasibleSets.slopes_deg[i]`` (one entry, the box alone, with ``feasible_set = "none"``);
    ``outside[i]``: the box-clipped p lay outside that set (counted as ``projected`` if applied)."""

    commands: tuple[WalkCommand, ...]
    clipped: bool
    outside: tuple[bool, ...]


class CommandGate:
    """Feed ``offer(c, now, slope)`` with wire commands and read ``output(now, height)`` every tick.

    The robot host splits ``offer`` in two: ``prepare(c)`` where the command is decoded (the node
    thread: checks, box, the projection onto X_cfeas of each measured slope) and ``apply(g, now,
    slope)`` on the control tick (picks the slope's ready command: no projection, no allocation);
    ``poll(now, height)`` then runs the watchdog, and ``command`` is this tick's command (the same
    object until the target changes).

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
        self._slope_index = 0
        self._regions: tuple[np.ndarray | None, ...] = (None,)
        # per slope: the half-spaces (n_z, d) that bound standing still, p = (0, 0, z)
        self._stand_rows: tuple[tuple[tuple[float, float], ...], ...] | None = None
        if cfg.feasible_set.lower() != "none":
            self.feasible_sets = load_feasible_sets(cfg.feasible_set, self._lows[:3], self._highs[:3],
                                                    cfg.height_weight)
            self.slope_deg = self.feasible_sets.choose(0.0)
            self._slope_index = self.feasible_sets.slopes_deg.index(self.slope_deg)
            self._regions = tuple(poly.faces for poly in self.feasible_sets.polytopes)
            self._stand_rows = tuple(tuple((float(n[2]), float(n[3])) for n in poly.equations)
                                     for poly in self.feasible_sets.polytopes)
        self._command = WalkCommand(0.0, 0.0, float(initial_height_m), 0.0)
        self._target: tuple[WalkCommand, np.ndarray] | None = None   # (command, as an array): ``target``
        self._last_valid_s: float | None = None

    def polytope(self) -> Polytope | None:
        """X_cfeas ∩ box of the slope in use (None with ``feasible_set = "none"``)."""
        return None if self.feasible_sets is None else self.feasible_sets.polytopes[self._slope_index]

    def region(self) -> np.ndarray | None:
        """Half-spaces [n, d] (n . p + d <= 0) of X_cfeas ∩ box in use, for the controller's rate
        limiter (``WalkingController.feasible_region``); None without a feasible set (the box is
        axis-aligned: limiting each axis on its own cannot leave it). The same array object while
        the slope in use stays the same."""
        return self._regions[self._slope_index]

    @property
    def command(self) -> WalkCommand:
        """The gate's present output (the same object until the target changes)."""
        return self._command

    @property
    def target(self) -> np.ndarray:
        """The present output [vx, vy, q_z, yaw_rate] (read-only; a new array when it changes,
        built when first read: any thread may read it)."""
        command, cached = self._command, self._target
        if cached is not None and cached[0] is command:
            return cached[1]
        target = np.array([command.vx_mps, command.vy_mps, command.qz_m, command.yaw_rate_radps])
        target.flags.writeable = False
        self._target = (command, target)   # one reference: a reader on another thread sees a pair
        return target

    def _feasible(self, p: np.ndarray) -> np.ndarray:
        """p = [vx, vy, q_z] moved onto X_cfeas ∩ box (onto the box alone without a feasible set)."""
        polytope = self.polytope()
        return np.clip(p, self._lows[:3], self._highs[:3]) if polytope is None else polytope.project(p)

    def prepare(self, command: np.ndarray) -> GatedCommand | None:
        """Check, box-clip and project ``command`` [vx, vy, q_z, yaw_rate] onto X_cfeas ∩ box of
        every measured slope; None (counted as ``rejected``) for a command of the wrong shape or
        with a non-finite component. Thread-safe: it reads only the gate's fixed sets."""
        c = np.asarray(command, dtype=float)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            self.rejected += 1
            return None
        boxed = np.clip(c, self._lows, self._highs)
        yaw = float(boxed[3])
        if self.feasible_sets is None:
            p = boxed[:3]
            return GatedCommand((WalkCommand(float(p[0]), float(p[1]), float(p[2]), yaw),),
                                not np.array_equal(boxed, c), (False,))
        commands, outside = [], []
        for polytope in self.feasible_sets.polytopes:
            outside.append(not polytope.contains(boxed[:3]))
            p = polytope.project(c[:3])  # = boxed[:3] when that is in X_cfeas
            commands.append(WalkCommand(float(p[0]), float(p[1]), float(p[2]), yaw))
        return GatedCommand(tuple(commands), not np.array_equal(boxed, c), tuple(outside))

    def apply(self, gated: GatedCommand, now_s: float, ground_slope_deg: float = 0.0) -> None:
        """Make a prepared command the target: the one of the slope ``closed_loop_data.choose_slope``
        picks from ``ground_slope_deg`` (the estimated slope along the heading, + uphill, with
        ``slope_hysteresis_deg``). The 2 kHz tick's part of ``offer``: no projection."""
        sets = self.feasible_sets
        if sets is not None and math.isfinite(ground_slope_deg):
            slope = sets.choose(float(ground_slope_deg), self.slope_deg, self.config.slope_hysteresis_deg)
            if slope != self.slope_deg:
                self.slope_deg = slope
                self._slope_index = sets.slopes_deg.index(slope)
        i = self._slope_index
        if gated.clipped:
            self.clipped += 1
        if gated.outside[i]:
            self.projected += 1
        self._command = gated.commands[i]
        self._last_valid_s = now_s
        self.watchdog_active = False

    def offer(self, command: np.ndarray, now_s: float, ground_slope_deg: float = 0.0) -> bool:
        """A command [vx, vy, q_z, yaw_rate]; returns False (and counts it) when refused.

        ``ground_slope_deg``: the estimated slope of the ground along the heading (+ uphill), which
        picks the X_cfeas (``closed_loop_data.choose_slope``, with ``slope_hysteresis_deg``).
        ``prepare`` then ``apply`` in one call."""
        gated = self.prepare(command)
        if gated is None:
            return False
        self.apply(gated, now_s, ground_slope_deg)
        return True


    def poll(self, now_s: float, current_height_m: float) -> bool:
        """The watchdog, once per tick: True when it tripped just now (the target is then stepping
        in place at the current walking height, never above the last target, in X_cfeas ∩ box)."""
        if self.watchdog_active or not (self._last_valid_s is None
                                        or now_s - self._last_valid_s > self.config.watchdog_s):
            return False
        self.watchdog_active = True
        self.watchdog_trips += 1
        low, high = self.config.q_z_range_m
        z = min(max(current_height_m, low), high, self._command.qz_m)
        rows = None if self._stand_rows is None else self._stand_rows[self._slope_index]
        if rows is not None and all(nz * z + d <= 0.0 for nz, d in rows):
            p = (0.0, 0.0, z)   # standing there is in X_cfeas ∩ box: its own projection
        else:   # (the box alone, or a height X_cfeas has no standing point at: rare, once a trip)
            p = self._feasible(np.array([0.0, 0.0, z]))
        self._command = WalkCommand(float(p[0]), float(p[1]), float(p[2]), 0.0)
        return True

    def output(self, now_s: float, current_height_m: float) -> tuple[np.ndarray, bool]:
        """The command for this tick (a new array), and whether the watchdog tripped just now."""
        tripped = self.poll(now_s, current_height_m)
        return self.target.copy(), tripped
