"""The stepping logic the biped's and Cassie's Python walking controllers share (docs/design.md §3).

``GaitController`` is the base of ``controller.WalkingController`` (the biped's Python reference)
and ``cassie_controller.CassieController``. It owns what the two do alike, in one place:

- the phase clock: fixed step time T, instant support transfer, the stance leg swapping when
  T has elapsed, whole periods only so that a late reading keeps the phase grid;
- the rate-limited targets (vx, vy, q_z, yaw rate) following the command, with the yaw target
  kept within ``yaw_error_limit_rad`` of the estimated heading; vx, vy, q_z move along the straight
  segment to the command where a step axis by axis would leave a convex region (the biped's
  X_cfeas, ``WalkingController.feasible_region``);
- the H-LIP step (``hlip.HlipStepper``: sagittal period-1, lateral period-2 with a nominal width
  that keeps the inner step at least a given length) and the swing foot's curve (quintic blend
  to the step, bell-shaped lift, landing depth);
- the per-step velocity bias (an integral of the step-mean velocity error, clamped per axis);
- the touchdown records (``touchdowns``, a list of the newest ``TOUCHDOWN_HISTORY`` to
  ``2 TOUCHDOWN_HISTORY``: trimmed so that a robot host walking for days keeps a bounded history;
  ``steps_taken`` counts every touchdown, so ``steps_taken - n`` records are new since it was n).

What differs stays in the controllers: the estimators, the legs' Jacobians and torques, the
height and CoM they step from. The biped's compiled path (``compiled/kernels.py``) is the same
arithmetic as this module and ``controller.py`` in numba and is tested against them to 1e-9 N m.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from robot_host.hlip import HlipStepper, nominal_steps


TOUCHDOWN_HISTORY = 4096  # touchdown records kept at least (27 min of 0.4 s steps), 2x at most
REGION_TOL = 1e-9  # as ``feasible_set.INSIDE_TOL``


def clamp(value: float, bound: float) -> float:
    """value limited to [-bound, bound] (bound >= 0)."""
    return bound if value > bound else (-bound if value < -bound else value)


def smooth(s: float) -> float:
    """Quintic smoothstep of s clamped to [0, 1]: 0 -> 0, 1 -> 1, zero slope and curvature at both."""
    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def segment_step_scale(delta: tuple[float, ...], max_step: tuple[float, ...]) -> float:
    """The fraction of ``delta`` to move this tick: the largest s <= 1 with |s delta_i| <= max_step_i
    for every component, so the point moves along the straight segment to its target."""
    scale = 1.0
    for d, step in zip(delta, max_step):
        if abs(d) > step:
            scale = min(scale, step / abs(d))
    return scale


class GaitController:
    """Phase clock, targets, H-LIP step and swing curve of a two-legged stepping controller.

    A subclass sets ``config`` (with ``step_time_s``, ``initial_phase``, the rate limits
    ``height_rate_limit_mps`` and ``yaw_accel_limit_radps2``, ``yaw_error_limit_rad``, the step
    constants ``step_width_m``, ``min_step_width_m``, ``max_step_m``, the swing constants
    ``swing_height_m``, ``landing_depth_m``, ``swing_land_phase``, ``plan_freeze_phase``),
    ``command`` (a ``messages.WalkCommand``) and ``_hlip`` (an ``HlipStepper`` on
    ``step_time_s``), calls ``_reset_gait`` from its ``reset`` and defines ``_plan_step``.
    """

    config: object
    _hlip: HlipStepper

    # -- the command side: the gate's region, braking (both controllers alike) ------------------
    def _init_command_targets(self) -> None:
        """No region, not braking; ``config`` needs ``accel_limit_mps2`` and
        ``brake_accel_limit_mps2``."""
        self._region: np.ndarray | None = None
        self._region_rows: tuple[tuple[float, float, float, float], ...] = ()
        self._braking = False
        self._accel_mps2 = self.config.accel_limit_mps2

    def _limits_changed(self) -> None:
        """Called after ``braking`` or ``feasible_region`` changed (a compiled copy follows)."""

    @property
    def braking(self) -> bool:
        """vx and vy ramp at ``brake_accel_limit_mps2`` (a stop) instead of ``accel_limit_mps2``;
        set by the command path every tick (``robot_io.gated_command``)."""
        return self._braking

    @braking.setter
    def braking(self, on: bool) -> None:
        on = bool(on)
        if on == self._braking:
            return
        self._braking = on
        self._accel_mps2 = self.config.brake_accel_limit_mps2 if on else self.config.accel_limit_mps2
        self._limits_changed()

    @property
    def feasible_region(self) -> np.ndarray | None:
        """Half-spaces n . p + d <= 0 (rows [n_vx, n_vy, n_qz, d]) of the convex set the targets
        p = [vx, vy, q_z] must stay in (the command gate's X_cfeas ∩ box), or None."""
        return self._region

    @feasible_region.setter
    def feasible_region(self, halfspaces: np.ndarray | None) -> None:
        if halfspaces is self._region:
            return
        rows = () if halfspaces is None else tuple(tuple(float(v) for v in row) for row in halfspaces)
        if any(len(row) != 4 for row in rows):
            raise ValueError("feasible_region must be rows [n_vx, n_vy, n_qz, d]")
        self._region, self._region_rows = halfspaces, rows
        self._limits_changed()

    def _in_region(self, p: tuple[float, float, float]) -> bool:
        a, b, c = p
        for nx, ny, nz, d in self._region_rows:
            if nx * a + ny * b + nz * c + d > REGION_TOL:
                return False
        return True

    def _follow_gated_command(self, dt: float, yaw_rad: float) -> None:
        """``_follow_command`` at this tick's vx/vy rate (``braking``) inside ``feasible_region``."""
        self._follow_command(dt, yaw_rad, self._accel_mps2, None if self._region is None else self._in_region)

    def _reset_gait(self, stance_leg: int, initial_height_m: float) -> None:
        self.stance_leg = stance_leg
        self.steps_taken = 0
        self._step_start_s: float | None = None
        self._last_stamp_s: float | None = None
        self._vx = self._vy = self._yaw_rate = 0.0
        self._z_target = initial_height_m
        self._z_rate = 0.0
        self._yaw_target: float | None = None
        self._swing_start: tuple[float, float] | None = None
        self._step_u = (0.0, 0.0)
        self._vel_count = 0

    def _python_targets(self) -> tuple[float, float, float, float]:
        return self._vx, self._vy, self._z_target, self._yaw_rate

    def _python_phase(self) -> float:
        if self._step_start_s is None or self._last_stamp_s is None:
            return 0.0
        return (self._last_stamp_s - self._step_start_s) / self.config.step_time_s

    def _advance_clock(self, t: float, walking: bool = True) -> tuple[float, bool]:
        """(dt since the last tick, whether the stance leg changed at this tick)."""
        period = self.config.step_time_s
        if self._step_start_s is None:
            self._step_start_s = t - self.config.initial_phase * period
            self._last_stamp_s = t
        dt = max(t - self._last_stamp_s, 0.0)
        self._last_stamp_s = t
        switched = walking and t - self._step_start_s >= period
        if switched:
            self.stance_leg = 1 - self.stance_leg
            # whole periods, so a late reading keeps the phase grid
            self._step_start_s += period * math.floor((t - self._step_start_s) / period)
            self.steps_taken += 1
        return dt, switched

    def _follow_command(self, dt: float, yaw_rad: float, accel_mps2: float,
                        in_region: Callable[[tuple[float, float, float]], bool] | None = None) -> None:
        """Targets one tick towards the command: vx, vy at ``accel_mps2``, q_z at the height rate,
        along the straight segment where ``in_region`` (None: no region) rejects the axis-wise step;
        the yaw rate at its acceleration limit and the yaw target ahead of the heading ``yaw_rad``."""
        cfg, cmd = self.config, self.command
        vx, vy, z = self._vx, self._vy, self._z_target
        dv, dz_max = accel_mps2 * dt, cfg.height_rate_limit_mps * dt
        step_z = clamp(cmd.qz_m - z, dz_max)
        new = (vx + clamp(cmd.vx_mps - vx, dv), vy + clamp(cmd.vy_mps - vy, dv), z + step_z)
        # (a step that arrives at the command, or stays, is in the region: no check needed)
        if (in_region is not None and new != (cmd.vx_mps, cmd.vy_mps, cmd.qz_m) and new != (vx, vy, z)
                and not in_region(new)):
            # each axis on its own would leave the region: along the straight segment instead
            scale = segment_step_scale((cmd.vx_mps - vx, cmd.vy_mps - vy, cmd.qz_m - z), (dv, dv, dz_max))
            if scale >= 1.0:
                new = (cmd.vx_mps, cmd.vy_mps, cmd.qz_m)
            else:
                new = (vx + scale * (cmd.vx_mps - vx), vy + scale * (cmd.vy_mps - vy), z + scale * (cmd.qz_m - z))
            step_z = new[2] - z
        self._vx, self._vy, self._z_target = new
        self._z_rate = step_z / dt if dt > 0 else 0.0
        self._yaw_rate += clamp(cmd.yaw_rate_radps - self._yaw_rate, cfg.yaw_accel_limit_radps2 * dt)
        err = math.remainder(self._yaw_target + self._yaw_rate * dt - yaw_rad, 2 * math.pi)
        self._yaw_target = yaw_rad + clamp(err, cfg.yaw_error_limit_rad)

    def _hlip_steps(self, x: float, vx: float, y: float, vy: float, swing_left: bool, t_left_s: float,
                    bias: tuple[float, float], inner_step_m: float,
                    lateral_gain: float = 1.0) -> tuple[float, float]:
        """The H-LIP step (ux, uy) of the swing leg from the CoM state relative to the stance foot
        (the stepper's height already set): sagittal period-1 at vx* + bias, lateral period-2 at
        vy* + bias with the nominal width widened so the inner step stays ``inner_step_m``; ux
        within ``max_step_m``, uy to the swing leg's own side by at least ``min_step_width_m``.
        ``lateral_gain`` scales the lateral feedback u - u*_a (1: deadbeat)."""
        cfg, hlip = self.config, self._hlip
        period = cfg.step_time_s
        u = (self._vx + bias[0]) * period
        ux = hlip.step(x, vx, t_left_s, u, u)
        sign = 1.0 if swing_left else -1.0
        v_lat = self._vy + bias[1]
        width = max(cfg.step_width_m, abs(v_lat) * period + inner_step_m)
        ua, ub = nominal_steps(v_lat, period, width, sign)
        uy = hlip.step(y, vy, t_left_s, ua, ub)
        if lateral_gain != 1.0:
            uy = ua + lateral_gain * (uy - ua)
        ux = min(max(ux, -cfg.max_step_m), cfg.max_step_m)
        # the swing foot must not cross under the stance foot
        if sign > 0:
            uy = min(max(uy, cfg.min_step_width_m), cfg.max_step_m)
        else:
            uy = max(min(uy, -cfg.min_step_width_m), -cfg.max_step_m)
        return ux, uy

    def _plan_step(self, est, swing: int, t_left_s: float) -> tuple[float, float]:
        raise NotImplementedError

    def _swing_curve(self, est, leg: int, t_in_step: float) -> tuple[float, float, float, float]:
        """(s, fx, fy, lift): the step's phase s and the swing foot's point this tick, relative to the
        stance foot (heading frame; lift above the ground plane). The step is replanned until
        ``plan_freeze_phase``."""
        cfg = self.config
        period = cfg.step_time_s
        s = t_in_step / period
        if s < cfg.plan_freeze_phase:
            self._step_u = self._plan_step(est, leg, period - t_in_step)
        blend = smooth(s / cfg.swing_land_phase)
        x0, y0 = self._swing_start
        fx = x0 + (self._step_u[0] - x0) * blend
        fy = y0 + (self._step_u[1] - y0) * blend
        s_c = min(s, 1.0)
        lift = cfg.swing_height_m * 16.0 * s_c * s_c * (1 - s_c) * (1 - s_c)
        lift -= cfg.landing_depth_m * s_c * s_c * s_c
        return s, fx, fy, lift

    def _update_velocity_bias(self, mean: tuple[float, float],
                              gains: tuple[tuple[float, float], tuple[float, float]]) -> None:
        """At a touchdown: each axis' bias += ki (target - step-mean velocity), within +-limit
        (``gains``: (ki, limit) for vx and vy)."""
        for i, (target, (ki, limit)) in enumerate(zip((self._vx, self._vy), gains)):
            self._vel_bias[i] = clamp(self._vel_bias[i] + ki * (target - mean[i]), limit)

    def _keep_touchdown(self, record) -> None:
        """Append a touchdown record; past 2 ``TOUCHDOWN_HISTORY`` the oldest are dropped down to
        ``TOUCHDOWN_HISTORY`` (a list stays a list: slices and indices work, amortised O(1))."""
        self.touchdowns.append(record)
        if len(self.touchdowns) > 2 * TOUCHDOWN_HISTORY:
            del self.touchdowns[:-TOUCHDOWN_HISTORY]

    def touchdowns_since(self, steps_taken: int) -> list:
        """The records of the touchdowns after ``steps_taken`` was the given count (the newest
        ``len(touchdowns)`` at most)."""
        new = self.steps_taken - steps_taken
        if new < 0:
            raise ValueError(f"steps_taken {steps_taken} is ahead of the controller's {self.steps_taken}")
        return self.touchdowns[len(self.touchdowns) - min(new, len(self.touchdowns)):]

    def _command_tuple(self) -> tuple[float, float, float, float]:
        cmd = self.command
        return (cmd.vx_mps, cmd.vy_mps, cmd.qz_m, cmd.yaw_rate_radps)
