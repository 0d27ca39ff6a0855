"""Limits of the walking command c = [vx, vy, q_z, yaw_rate] (heading frame): every bound once, with its reason.

Three nested layers, each inside the one before it; every reader takes its bound from here:

| layer | vx m/s | vy m/s | q_z m | yaw rate | read by |
|---|---|---|---|---|---|
| ``WIRE_*`` | -3 .. 3 | -2 .. 2 | 0.3 .. 1.3 | +-3 rad/s | the codec (``messages.types.WalkCommand``) and whoever clamps onto the wire |
| ``CONTROLLER_Q_Z_M`` | | | 0.5 .. 1.05 | | ``WalkingController.set_command``, the characterization's sweep heights |
| ``BOX_*`` | -0.6 .. 1.2 | -0.5 .. 0.5 | 0.65 .. 1.0 | +-20 deg/s | the command gate's box (its defaults); the OCP's lowest height |

Why each:

- **wire**: sanity only. A value outside is no walking command for a person-sized biped (a
  corrupted or mis-scaled message) and the codec drops it (``dropped_malformed/control/cmd``).
  The range is wider than anything the robot walks on purpose, so a planner's over-eager command
  reaches the gate, which clips it and counts it (``cmd_clipped``) instead of losing it.
- **controller height**: what ``WalkingController`` can hold a stance at. Two 0.55 m leg segments
  are nearly straight at 1.05 m (the knee is bent 66 deg at 1.0 m); crouching bends the knee
  further and its stance torque grows (about 140 N m at 0.7 m) towards its 195 N m limit, which
  it nears below 0.5 m. The controller refuses a command outside; the characterization may sweep
  any height inside.
- **command box**: the envelope hcnav walks in. Its heights are those the closed loop was
  characterized over (the X_cfeas files span 0.65-1.0 m), so the gate never commands a height
  the data say nothing about, and the planner never plans below the lowest one (a ceiling lower
  than 0.65 m is refused, not planned under while the gate would raise the robot back to 0.65 m).
  Its speeds stay inside the measured sets' fastest corners (flat: forward 1.38, backward 1.21,
  sideways 0.52 m/s); its turning rate is well inside the measured yaw-rate ranges (-35.6 ..
  +24.4 deg/s on the 10 deg downhill, +-60 deg/s elsewhere).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BOX_Q_Z_M", "BOX_VX_MPS", "BOX_VY_MPS", "BOX_YAW_RATE_RADPS", "CONTROLLER_Q_Z_M", "Range",
           "WIRE_Q_Z_M", "WIRE_VX_MPS", "WIRE_VY_MPS", "WIRE_YAW_RATE_RADPS"]


@dataclass(frozen=True)
class Range:
    """A closed interval [lo, hi] of one command component."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise ValueError(f"a range needs finite lo < hi, got [{self.lo!r}, {self.hi!r}]")

    def contains(self, value: float) -> bool:
        return self.lo <= value <= self.hi

    def clip(self, value: float) -> float:
        return min(max(value, self.lo), self.hi)

    def as_tuple(self) -> tuple[float, float]:
        return (self.lo, self.hi)


# the wire's sanity limits (control/cmd)
WIRE_VX_MPS = Range(-3.0, 3.0)
WIRE_VY_MPS = Range(-2.0, 2.0)
WIRE_Q_Z_M = Range(0.3, 1.3)
WIRE_YAW_RATE_RADPS = Range(-3.0, 3.0)

# the heights the walking controller can hold
CONTROLLER_Q_Z_M = Range(0.5, 1.05)

# the command box hcnav walks in (the command gate's default box)
BOX_VX_MPS = Range(-0.6, 1.2)
BOX_VY_MPS = Range(-0.5, 0.5)
BOX_Q_Z_M = Range(0.65, 1.0)
BOX_YAW_RATE_RADPS = Range(-math.radians(20.0), math.radians(20.0))
