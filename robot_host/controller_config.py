"""Walking command and controller configuration (validated frozen dataclasses).

WalkCommand is the paper's c = [vx, vy, q_z, yaw_rate] (§III-C), heading frame:

| field | unit | meaning |
|---|---|---|
| vx_mps | m/s | sagittal velocity |
| vy_mps | m/s | lateral velocity (left positive) |
| q_z_m | m | walking height (pelvis above ground) |
| yaw_rate_radps | rad/s | turning rate (left positive) |
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


def _finite(obj, name: str) -> float:
    value = getattr(obj, name)
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{type(obj).__name__}.{name} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True, slots=True)
class WalkCommand:
    """c = [vx, vy, q_z, yaw_rate] in the heading frame (SI units, rad/s)."""

    vx_mps: float
    vy_mps: float
    q_z_m: float
    yaw_rate_radps: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite(self, f.name)
        if not 0.5 <= self.q_z_m <= 1.05:
            raise ValueError(f"WalkCommand.q_z_m must be in [0.5, 1.05] m, got {self.q_z_m!r}")

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.vx_mps, self.vy_mps, self.q_z_m, self.yaw_rate_radps)


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and gait constants of ``WalkingController`` (SI units)."""

    control_period_s: float = 0.0005
    step_time_s: float = 0.4
    initial_phase: float = 0.5
    initial_height_m: float = 1.0
    com_below_pelvis_m: float = 0.08
    step_width_m: float = 0.20
    min_step_width_m: float = 0.08
    max_step_m: float = 0.75
    swing_height_m: float = 0.08
    landing_depth_m: float = 0.01
    swing_land_phase: float = 0.85
    plan_freeze_phase: float = 0.85
    velocity_ki: float = 0.3
    velocity_bias_limit_mps: float = 0.4
    accel_limit_mps2: float = 0.5
    yaw_accel_limit_radps2: float = 0.5
    height_rate_limit_mps: float = 0.12
    yaw_error_limit_rad: float = 0.3
    height_kp: float = 8000.0
    height_kd: float = 600.0
    torso_kp: float = 500.0
    torso_kd: float = 40.0
    torso_pitch_rad: float = 0.0
    yaw_kp: float = 80.0
    yaw_kd: float = 8.0
    swing_kp: tuple[float, float, float, float] = (600.0, 200.0, 600.0, 400.0)
    swing_kd: tuple[float, float, float, float] = (15.0, 5.0, 15.0, 10.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"ControllerConfig.{f.name} must be finite, got {value!r}")
        for name in ("control_period_s", "step_time_s", "swing_height_m", "height_kp",
                     "accel_limit_mps2", "height_rate_limit_mps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"ControllerConfig.{name} must be > 0, "
                                 f"got {getattr(self, name)!r}")
        ratio = self.step_time_s / self.control_period_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"step_time_s {self.step_time_s!r} is not a whole number of control "
                             f"periods {self.control_period_s!r}")
        for name in ("initial_phase", "swing_land_phase", "plan_freeze_phase"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"ControllerConfig.{name} must be in [0, 1], "
                                 f"got {getattr(self, name)!r}")
