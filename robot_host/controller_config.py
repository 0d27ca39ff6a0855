"""Configuration of the walking controller (a validated frozen dataclass).

The command it tracks is the wire's ``messages.WalkCommand`` c = [vx, vy, qz, yaw_rate] (heading
frame; m/s, m/s, m, rad/s); its height limits are in ``messages.limits``.

The three rate limits (``accel_limit_mps2`` for vx and vy, ``height_rate_limit_mps``,
``yaw_accel_limit_radps2``) are the command path's only rate limiter (``WalkingController``:
each axis on its own, along the straight segment where that would leave the gate's X_cfeas).
On a stop, vx and vy ramp at ``brake_accel_limit_mps2`` instead (``WalkingController.braking``,
set by ``robot_io.gated_command``): while the command gate's watchdog holds the robot (no valid
command for ``watchdog_s``: the planner is dead or cut off) and on a command to stand
(vx = vy = 0: the planner's stop on stale input, no path, the goal). So the applied command reaches
zero within 0.7 s of the last command from walking speeds up to 0.6 m/s per axis (0.3 s watchdog +
0.4 s ramp).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from runtime.config import require_finite, require_positive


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
    brake_accel_limit_mps2: float = 1.5  # vx, vy ramp on a stop (WalkingController.braking)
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
        require_finite(self, [f.name for f in fields(self)])
        check_gait_timing(self)
        require_positive(self, ("brake_accel_limit_mps2",))


def check_gait_timing(config) -> None:
    """The checks every stepping controller's config shares (this one and
    ``cassie_controller.CassieControllerConfig``): positive period, step time, swing height,
    height gain and rate limits; a step time of whole control periods; phases in [0, 1]."""
    require_positive(config, ("control_period_s", "step_time_s", "swing_height_m", "height_kp",
                              "accel_limit_mps2", "height_rate_limit_mps", "yaw_accel_limit_radps2"))
    ratio = config.step_time_s / config.control_period_s
    if abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(f"step_time_s {config.step_time_s!r} is not a whole number of control "
                         f"periods {config.control_period_s!r}")
    for name in ("initial_phase", "swing_land_phase", "plan_freeze_phase"):
        if not 0.0 <= getattr(config, name) <= 1.0:
            raise ValueError(f"{type(config).__name__}.{name} must be in [0, 1], "
                             f"got {getattr(config, name)!r}")
