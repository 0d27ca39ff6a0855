"""Cassie's 2 kHz walking controller: variable-height H-LIP stepping on its compliant legs
(docs/cassie.md).

It tracks the command c = [vx, vy, q_z, yaw_rate] (heading frame; m/s, m/s, m, rad/s) from the
``CassieEstimator``'s state only, and answers the 10 motor torques of ``cassie_user_in_t``
(N m before the gear). The legs are commanded through the stiff-spring Jacobian J_m of
``cassie_kinematics`` (the springs at their measured deflection, the four-bar's tarsus
following the knee); the foot motors keep the soles level.

- Targets follow the command through rate limits (acceleration of vx, vy, height rate, yaw
  acceleration), as on the biped.
- Stance leg (walking) or both legs (``mode = "stand"``): a ground force through the centre of
  mass, F = F_z [x_c / z_c, y_c / z_c, 1] with F_z = m g + K_z (q_z* - q_z) + D_z (dq_z* - dq_z)
  + an integral of the height error (walking; x_c, y_c, z_c the CoM relative to the stance
  foot), or F = [-K_c e - D_c v, F_z] on the CoM's offset e from the middle of the feet (standing,
  shared between the feet), produced by tau = -J_m' F. The stance hip roll and pitch add the
  torques that hold the pelvis level (the pelvis moment M = -K_o [roll, pitch - pitch*] - D_o omega
  solved onto the two hip axes), the stance hip yaw servos the heading.
- Swing leg: the H-LIP step u (``hlip.HlipStepper`` on the CoM height, sagittal period-1,
  lateral period-2) is the landing point of the contact point relative to the stance foot; the
  foot follows the biped's swing curve and is pulled along it in task space,
  tau = J_m' (K_s (p* - p) + D_s (dp* - J_m dq_m)) + G_m (gravity of the leg from the posed model;
  dq_m the leg's motor rates: the damping is on the motors' side of the springs).
  The swing hip yaw pre-turns by yaw_rate T / 2.
- Fixed step time T with instant support transfer; a touchdown record at each transfer.

| symbol | meaning | unit |
|---|---|---|
| q_z*, dq_z* | rate-limited height target and its rate | m, m/s |
| x_c, y_c, z_c | CoM relative to the stance foot's contact point, heading frame | m |
| u | H-LIP step, new stance foot minus old (x forward, y left) | m |
| T | ``step_time_s`` | s |
| J_m | stiff-spring foot Jacobian over hip roll, yaw, pitch, knee | m/rad |

This module is the reference; with the compiled estimator (the default, ``implementation``) the
walking torques (the LIP observer, stance and swing legs) run as ``cassie_kernels.walk_torques``, the
same arithmetic in numba (``robot_host/compiled/cassie_kernels.py``, docs/compiled_2khz.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from messages import WalkCommand
from robot_host import cassie_constants as cc
from robot_host import cassie_model as cm
from robot_host.backend import SensorReading
from robot_host.cassie_estimator import BOTH, CassieEstimator, CassieState, heading_axes
from robot_host.controller import TouchdownRecord, check_command
from robot_host.controller_config import check_gait_timing
from robot_host.gait import GaitController, clamp as _clamp, smooth
from robot_host.hlip import HlipStepper
from runtime.config import require_finite

GRAVITY_MPS2 = 9.81
MODES = ("walk", "stand")


@dataclass(frozen=True)
class CassieControllerConfig:
    """Gains and gait constants of ``CassieController`` (SI units, joint-side torques)."""

    mode: str = "walk"
    control_period_s: float = 0.0005
    step_time_s: float = 0.35
    initial_phase: float = 0.5
    initial_height_m: float = 1.0
    step_width_m: float = 0.27
    min_step_width_m: float = 0.14
    narrow_step_m: float = 0.2
    max_step_m: float = 0.6
    swing_height_m: float = 0.10
    # The swing foot's target at the step's end, below the ground. Crouched, the foot tracked its
    # target 2-3 cm high, so at the (clock-timed) switch the new stance foot was still 1.4-1.7 cm in
    # the air for the first fifth of the step while the estimator took the pelvis velocity from it
    # (off by up to 0.47 m/s; in place at 0.8 m the robot drifted sideways at 0.05 m/s and answered
    # a +-0.1 m/s sideways command with +0.06 / -0.17). 3 cm lands it within 0.6 cm of the ground
    # at 0.8 m (drift 0.001 m/s); 5 cm lands it on time down to 0.65 m, but its slower leftward
    # response when crouched took all five height_constrained runs onto the arch's right post
    # (docs/cassie.md, "Landing").
    landing_depth_m: float = 0.03
    swing_land_phase: float = 0.85
    plan_freeze_phase: float = 0.85
    velocity_ki: float = 0.15                 # sagittal, per step
    # crouched the H-LIP step needs a large sagittal bias: 0.38 m/s at (0.3 m/s, 0.65 m), 0.23 at
    # (1.0, 1.0) (at 0.25 the robot walked 0.227 m/s for 0.3 crouched; docs/cassie.md, "Swing damping")
    velocity_bias_limit_mps: float = 0.4
    lateral_velocity_ki: float = 0.05
    lateral_velocity_bias_limit_mps: float = 0.1
    # the step planner's CoM velocity: LIP prediction corrected toward the estimator's velocity
    velocity_observer_time_constant_s: float = 0.06
    lateral_step_gain: float = 0.8            # of the deadbeat gain, on the lateral orbit
    # Walking while turning, Cassie's velocity trails its heading: at vx 0.35 m/s and 0.25 rad/s
    # its heading-frame vy settled at -0.15 m/s (outward; +0.14 turning the other way, none
    # turning in place), a direction 1.7 s x the yaw rate behind the heading, which the velocity
    # bias (lateral_velocity_ki) took 10 s and more to work off. Planned turns therefore carried
    # the robot outward off its plans (maze_2d: a hip capsule on a box 0.13 m off the plan). The
    # lateral orbit's velocity leads by lateral_turn_lead_s x the yaw rate target x the mean vx
    # of the last two steps (measured: with the vx target, a turn commanded from standing pushed
    # the robot sideways before it walked) (docs/cassie.md, "Turning").
    lateral_turn_lead_s: float = 1.4
    accel_limit_mps2: float = 0.5
    brake_accel_limit_mps2: float = 1.5       # vx, vy ramp on a stop (``braking``), as the biped's
    yaw_accel_limit_radps2: float = 0.5
    height_rate_limit_mps: float = 0.12
    yaw_error_limit_rad: float = 0.3
    height_kp: float = 6000.0
    height_kd: float = 400.0
    height_ki: float = 4000.0
    com_kp: float = 1500.0
    com_kd: float = 300.0
    torso_kp: float = 600.0
    torso_kd: float = 40.0
    torso_pitch_rad: float = 0.0
    yaw_kp: float = 100.0
    yaw_kd: float = 8.0
    # The stance hip yaw servos the pelvis heading only once its foot bears load (shin spring
    # torque, N m): Cassie switches support at a fixed step time, often with the new stance foot
    # still in the air, and the heading servo's torque then spun the unloaded foot (it landed
    # turned by up to 15 deg, one side more than the other, and the robot stepping in place at
    # 0.7-0.8 m drifted sideways and turned by up to 100 deg). Below ``yaw_load_min_n_m`` the
    # hip yaw holds its angle at the switch (the swing's gains), blended linearly to the heading
    # servo at ``yaw_load_full_n_m`` (the stance load is 60-80 N m over the first 0.15 of a step
    # and 120-250 N m after).
    yaw_load_min_n_m: float = 30.0
    yaw_load_full_n_m: float = 120.0
    swing_kp: float = 2000.0
    # The swing PD's damping acts on the foot velocity the leg motors make through the stiff-spring
    # Jacobian (J_m times the motor rates), not on the measured one, which includes the shin and
    # heel springs' rates: damping across the springs (not collocated with the motors) rang the
    # crouched swing leg at about 19 Hz (at 0.65 m its shin spring swung +-140 N m and the foot
    # +-7 cm in height; the foot was still moving at 0.8 m/s when the step switched, and the
    # estimator's lateral velocity was off by +-0.08 m/s with the stance side) (docs/cassie.md,
    # "Swing damping").
    swing_kd: float = 40.0
    swing_yaw_kp: float = 150.0
    swing_yaw_kd: float = 5.0
    cop_half_length_m: float = 0.06
    foot_kp: float = 60.0
    foot_kd: float = 2.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"CassieControllerConfig.mode must be one of {MODES}, got {self.mode!r}")
        require_finite(self, [f.name for f in fields(self) if f.name != "mode"])
        check_gait_timing(self)
        if not self.velocity_observer_time_constant_s > 0:
            raise ValueError("CassieControllerConfig.velocity_observer_time_constant_s must be > 0, "
                             f"got {self.velocity_observer_time_constant_s!r}")


class CassieController(GaitController):
    """Call ``tick(reading)`` every physics step; it returns the 10 motor torques (N m, motor side).

    The command side is the biped's (``gait.GaitController``): the targets follow the command
    through the same rate limiter, inside the command gate's ``feasible_region`` when one is set,
    and brake harder on a stop (``braking``)."""

    n_motors = cc.NU

    def __init__(self, config: CassieControllerConfig = CassieControllerConfig(),
                 implementation: str | None = None) -> None:
        self.config = config
        # ``implementation``: the estimator's leg kinematics, "compiled" (default) or "python"
        # (robot_host/cassie_kinematics.py); None reads $HCNAV_2KHZ
        self.estimator = CassieEstimator(implementation=implementation)
        self.touchdowns: list[TouchdownRecord] = []
        self.command = WalkCommand(0.0, 0.0, config.initial_height_m, 0.0)
        self._init_command_targets()
        self._mass_kg = cm.total_mass_kg()
        gears = np.array([mp.gear for _ in cc.LEG_SIDES for mp in cm.MOTORS])
        self._inv_gear = 1.0 / gears
        self._limit_joint = np.array([mp.torque_limit_nm * mp.gear for _ in cc.LEG_SIDES for mp in cm.MOTORS])
        self._hlip = HlipStepper(config.step_time_s)
        # the compiled walking torques (cassie_kernels.walk_torques) with the compiled estimator
        self._ck = self.estimator._kernel if config.mode == "walk" else None
        if self._ck is not None:
            self._cs = np.zeros(self._ck.CS_SIZE)
            self._cp = self._ck.controller_params(config, self._mass_kg, GRAVITY_MPS2)
            self._tau_joint = np.zeros(cc.NU)
            # numba compiles (or loads) walk_torques at its first call: make it now, on scratch state
            e, out = self.estimator.warm_up_arrays[3:5]
            self._ck.walk_torques(e, out, np.zeros(3), np.zeros(cc.NU + 6), np.zeros(cc.NU + 6), 0, 0.0, 0.0,
                                  np.zeros(self._ck.CS_SIZE), self._cp, np.zeros(cc.NU))
        self.reset()

    # -- public API ------------------------------------------------------------------------------
    def reset(self) -> None:
        cfg = self.config
        self.estimator.reset()
        self.touchdowns.clear()
        self._reset_gait(cc.LEFT, cfg.initial_height_m)
        self._z_int = 0.0
        self._swing_prev: np.ndarray | None = None
        self._vel_sum = np.zeros(2)
        self._vel_bias = np.zeros(2)
        self._lip_vel: np.ndarray | None = None
        self._yaw_hold_rad: float | None = None   # the stance hip yaw angle at the support switch
        self._turn_gain = 0.0   # the lateral orbit's lead in a turn per rad/s (lateral_turn_lead_s), s m/s
        self._prev_step_vx = 0.0   # the mean vx of the step before the last
        self._last_state: CassieState | None = None
        self._last_arrays: tuple | None = None   # the compiled tick's estimate, built into a state when asked
        if self._ck is not None:
            self._cs[:] = 0.0

    def set_command(self, command: WalkCommand) -> None:
        self.command = check_command(command)

    @property
    def targets(self) -> tuple[float, float, float, float]:
        """Rate-limited internal targets (vx, vy, q_z, yaw_rate)."""
        return self._python_targets()

    @property
    def last_state(self) -> CassieState | None:
        """The estimate of the last tick (None before the first); safe to read from another thread
        (the compiled path's arrays are fresh each tick)."""
        arrays = self._last_arrays
        if arrays is not None:
            state = self._last_state
            if state is None or state.stamp_s != arrays[0]:
                state = self._last_state = self.estimator.state_of(arrays)
            return state
        return self._last_state

    def estimated_height_m(self) -> float | None:
        """The last tick's estimated walking height q_z (None before the first tick), read without
        building ``last_state`` on the compiled path (the 2 kHz command path's watchdog)."""
        arrays = self._last_arrays
        if arrays is not None:
            return float(arrays[3][self._ck.E_QZ])
        return None if self._last_state is None else float(self._last_state.q_z_m)

    def estimated_heading_slope_deg(self) -> float | None:
        """The last tick's estimated ground slope along the heading, degrees (+ uphill; None before
        the first tick), read without building ``last_state`` on the compiled path."""
        arrays = self._last_arrays
        if arrays is not None:
            return math.degrees(math.atan(float(arrays[3][self._ck.E_SLOPE])))
        return None if self._last_state is None else math.degrees(math.atan(self._last_state.ground_slope[0]))

    @property
    def phase(self) -> float:
        """Fraction of the current step elapsed, in [0, 1)."""
        return self._python_phase()

    def tick(self, reading: SensorReading) -> np.ndarray:
        cfg = self.config
        t = reading.stamp_s
        standing = cfg.mode == "stand"
        dt, switched = self._advance_clock(t, walking=not standing)
        if self._ck is not None:
            return self._tick_compiled(reading, dt, switched)
        self._reading_pos, self._reading_vel = reading.joint_pos_rad, reading.joint_vel_radps
        self._foot_rate = (float(reading.joint_vel_radps[cc.NU + 2]),
                           float(reading.joint_vel_radps[cc.NU + 5]))
        est = self.estimator.update(reading, BOTH if standing else self.stance_leg)
        self._last_state = est
        if self._yaw_target is None:
            self._yaw_target = est.yaw_rad
        self._follow_gated_command(dt, est.yaw_rad)
        tau = np.zeros(cc.NU)
        if standing:
            self._standing_torques(est, tau)
        else:
            stance, swing = self.stance_leg, 1 - self.stance_leg
            if switched:
                self._record_touchdown(est)
                self._yaw_hold_rad = float(reading.joint_pos_rad[5 * stance + cc.HIP_YAW])
            if self._swing_start is None or switched:
                fs, fw = est.feet_rel_pelvis_m[stance], est.feet_rel_pelvis_m[swing]
                self._swing_start = (float(fw[0] - fs[0]), float(fw[1] - fs[1]))
                self._swing_prev = None
            self._vel_sum += est.vel_mps[:2]
            self._vel_count += 1
            self._observe_lip_velocity(est, dt)
            self._stance_torques(est, stance, tau, dt)
            self._swing_torques(est, swing, t - self._step_start_s, tau)
        return self._motor_torques(tau)

    # -- internals -------------------------------------------------------------------------------
    def _tick_compiled(self, reading: SensorReading, dt: float, switched: bool) -> np.ndarray:
        """``tick``'s walking path on the compiled estimator and walking torques: the same steps,
        reading the estimate's arrays (``CassieEstimator.run_kernel``) instead of a ``CassieState``,
        which ``last_state`` builds only when asked."""
        ck = self._ck
        arrays = self.estimator.run_kernel(reading, self.stance_leg)
        self._last_arrays = arrays
        e = arrays[3]
        yaw = float(e[ck.E_YAW])
        if self._yaw_target is None:
            self._yaw_target = yaw
        self._follow_gated_command(dt, yaw)
        stance = self.stance_leg
        if switched:
            self._record_touchdown(self.last_state)
            self._yaw_hold_rad = float(reading.joint_pos_rad[5 * stance + cc.HIP_YAW])
        if self._swing_start is None or switched:
            fs, fw = ck.E_FEET + 3 * stance, ck.E_FEET + 3 * (1 - stance)
            self._swing_start = (float(e[fw] - e[fs]), float(e[fw + 1] - e[fs + 1]))
            self._swing_prev = None
        vel_sum = self._vel_sum
        vel_sum[0] += e[ck.E_VEL]
        vel_sum[1] += e[ck.E_VEL + 1]
        self._vel_count += 1
        tau = self._walk_torques_compiled(arrays, reading, stance, reading.stamp_s - self._step_start_s, dt)
        return self._motor_torques(tau)

    def _motor_torques(self, tau_joint: np.ndarray) -> np.ndarray:
        """Joint-side torques within the motors' limits, as motor torques (before the gear)."""
        lim = self._limit_joint
        return np.minimum(np.maximum(tau_joint, -lim), lim) * self._inv_gear

    def _walk_torques_compiled(self, arrays: tuple, reading: SensorReading, stance: int, t_in_step: float,
                               dt: float) -> np.ndarray:
        """``_observe_lip_velocity``, ``_stance_torques`` and ``_swing_torques`` in one numba call
        (``robot_host/compiled/cassie_kernels.py``), on this tick's estimate ``arrays``
        (``CassieEstimator.run_kernel``), targets and step state."""
        ck, cs = self._ck, self._cs
        if self._swing_prev is None:
            # a new step (``tick`` set the swing's start, the touchdown record the velocity bias, the
            # switch the yaw hold; all three change only here): no previous swing target
            cs[ck.CS_HAS_PREV] = 0.0
            self._swing_prev = cs[ck.CS_SWING_PREV:ck.CS_SWING_PREV + 3]   # the kernel's, from now on
            if self._yaw_hold_rad is not None:
                cs[ck.CS_YAW_HOLD], cs[ck.CS_HAS_HOLD] = self._yaw_hold_rad, 1.0
            cs[ck.CS_SWING_START], cs[ck.CS_SWING_START + 1] = self._swing_start
            cs[ck.CS_VEL_BIAS], cs[ck.CS_VEL_BIAS + 1] = self._vel_bias
            cs[ck.CS_TURN_GAIN] = self._turn_gain
        # this tick's targets: CS_VX, CS_VY, CS_Z_TARGET, CS_Z_RATE, CS_YAW_RATE, CS_YAW_TARGET in a row
        cs[ck.CS_VX:ck.CS_YAW_TARGET + 1] = (self._vx, self._vy, self._z_target, self._z_rate, self._yaw_rate,
                                            self._yaw_target)
        e, out = arrays[3], arrays[4]
        tau = self._tau_joint
        ck.walk_torques(e, out, np.ascontiguousarray(reading.gyro_radps, dtype=float),
                        np.ascontiguousarray(reading.joint_pos_rad, dtype=float),
                        np.ascontiguousarray(reading.joint_vel_radps, dtype=float), int(stance), float(t_in_step),
                        float(dt), cs, self._cp, tau)
        self._step_u = (float(cs[ck.CS_STEP_U]), float(cs[ck.CS_STEP_U + 1]))
        return tau   # the kernel's buffer: ``tick`` clips it into a new array

    def _to_pelvis(self, est: CassieState, v_heading) -> np.ndarray:
        c, s = math.cos(est.yaw_rad), math.sin(est.yaw_rad)
        vw = np.array((c * v_heading[0] - s * v_heading[1], s * v_heading[0] + c * v_heading[1],
                       v_heading[2]))
        return est.rot.T @ vw

    def _height_force(self, est: CassieState, dt: float) -> float:
        cfg = self.config
        err = self._z_target - est.q_z_m
        self._z_int = _clamp(self._z_int + err * dt, 0.05)
        fz = (self._mass_kg * GRAVITY_MPS2 + cfg.height_kp * err + cfg.height_ki * self._z_int
              + cfg.height_kd * (self._z_rate - est.q_z_rate_mps))
        return max(fz, 0.0)

    def _torso_torques(self, est: CassieState, legs: tuple[int, ...], tau: np.ndarray) -> None:
        """Hip roll and pitch torques of the stance leg(s) giving the pelvis the levelling moment."""
        cfg = self.config
        w = est.gyro_radps
        moment = -np.array((cfg.torso_kp * est.roll_rad + cfg.torso_kd * w[0],
                            cfg.torso_kp * (est.pitch_rad - cfg.torso_pitch_rad) + cfg.torso_kd * w[1]))
        share = 1.0 / len(legs)
        for leg in legs:
            axes = est.legs[leg].hip_axes[(0, 2), :2]      # rows: roll axis, pitch axis (x, y)
            # a joint torque tau about axis a acts on the pelvis as -tau a
            t_roll, t_pitch = np.linalg.solve(axes.T, -share * moment)
            o = 5 * leg
            tau[o + cc.HIP_ROLL] += t_roll
            tau[o + cc.HIP_PITCH] += t_pitch

    def _yaw_torque(self, est: CassieState, leg: int) -> float:
        """Hip yaw torque of a stance leg giving the pelvis the heading servo's moment."""
        cfg = self.config
        err = math.remainder(est.yaw_rad - self._yaw_target, 2 * math.pi)
        moment = -(cfg.yaw_kp * err + cfg.yaw_kd * (est.yaw_rate_radps - self._yaw_rate))
        return -moment / float(est.legs[leg].hip_axes[1, 2])

    def _stance_yaw_torque(self, est: CassieState, leg: int) -> float:
        """The heading servo's hip yaw torque, weighted by the stance foot's load; the rest holds
        the hip yaw at its angle at the switch (``yaw_load_min_n_m``)."""
        cfg = self.config
        servo = self._yaw_torque(est, leg)
        if self._yaw_hold_rad is None:
            return servo
        span = cfg.yaw_load_full_n_m - cfg.yaw_load_min_n_m
        w = min(1.0, max(0.0, (est.leg_load_n_m[leg] - cfg.yaw_load_min_n_m) / span))
        if w >= 1.0:
            return servo
        j = 5 * leg + cc.HIP_YAW
        hold = (cfg.swing_yaw_kp * (self._yaw_hold_rad - float(self._reading_pos[j]))
                - cfg.swing_yaw_kd * float(self._reading_vel[j]))
        return w * servo + (1.0 - w) * hold

    def _foot_flat(self, est: CassieState, leg: int, tau: np.ndarray, kp: float, kd: float) -> None:
        """Foot motor: the sole along the estimated ground (its heel-to-toe line d in the plane
        z = g . (x, y): d_z = g_x d_x + g_y d_y in the heading frame; level on flat ground)."""
        ls = est.legs[leg]
        d = heading_axes(est.yaw_rad, est.rot @ ls.sole_dir)
        gx, gy = est.ground_slope
        # world z of the sole direction above the ground plane's rise along it
        sz = float(d[2]) - (gx * d[0] + gy * d[1])
        gain = float(est.rot[2] @ ls.sole_turn)       # d sz / d q_foot
        if abs(gain) < 0.2:
            return
        # q_foot to level the sole: dq = -sz / gain; rate of the error from the foot joint encoder
        dq_foot = self._foot_rate[leg]
        tau[5 * leg + cc.FOOT] += kp * (-sz / gain) - kd * dq_foot

    def _standing_torques(self, est: CassieState, tau: np.ndarray) -> None:
        """Double support: the wrench on the CoM (height and CoM position PD, pelvis levelling
        moment) shared by the two feet; the roll moment by their vertical forces, pitch and yaw
        moments by the feet (ankle torque), each foot's wrench through -J' w."""
        cfg = self.config
        fz = self._height_force(est, cfg.control_period_s)
        feet = est.feet_rel_pelvis_m
        com = est.com_rel_pelvis_m
        mid = 0.5 * (feet[0] + feet[1])
        e = com[:2] - mid[:2]
        w = est.gyro_radps
        yaw_err = math.remainder(est.yaw_rad - self._yaw_target, 2 * math.pi)
        moment = -np.array((cfg.torso_kp * est.roll_rad + cfg.torso_kd * w[0],
                            cfg.torso_kp * (est.pitch_rad - cfg.torso_pitch_rad) + cfg.torso_kd * w[1],
                            cfg.yaw_kp * yaw_err + cfg.yaw_kd * (est.yaw_rate_radps - self._yaw_rate)))
        f = 0.5 * np.array((-cfg.com_kp * e[0] - cfg.com_kd * est.vel_mps[0],
                            -cfg.com_kp * e[1] - cfg.com_kd * est.vel_mps[1], fz))
        forces = [f.copy(), f.copy()]
        arms = [feet[i] - com for i in (0, 1)]
        residual = moment - sum(np.cross(arms[i], forces[i]) for i in (0, 1))
        dy = float(feet[0][1] - feet[1][1])
        delta = _clamp(residual[0] / dy if abs(dy) > 0.05 else 0.0, 0.45 * f[2])
        forces[0][2] += delta
        forces[1][2] -= delta
        residual = moment - sum(np.cross(arms[i], forces[i]) for i in (0, 1))
        for leg in (cc.LEFT, cc.RIGHT):
            m = 0.5 * residual
            m[0] = 0.0
            m[1] = _clamp(m[1], cfg.cop_half_length_m * forces[leg][2])
            ls = est.legs[leg]
            o = 5 * leg
            tau[o:o + 5] = -(ls.jac_motor.T @ self._to_pelvis(est, forces[leg])
                             + ls.jac_rot_motor.T @ self._to_pelvis(est, m))

    def _stance_torques(self, est: CassieState, leg: int, tau: np.ndarray, dt: float) -> None:
        cfg = self.config
        fz = self._height_force(est, dt)
        com = est.pelvis_rel_stance_m + est.com_rel_pelvis_m
        zc = max(com[2], 0.3)
        force = np.array((fz * com[0] / zc, fz * com[1] / zc, fz))
        o = 5 * leg
        tau[o:o + 5] = -est.legs[leg].jac_motor.T @ self._to_pelvis(est, force)
        tau[o + cc.HIP_YAW] += self._stance_yaw_torque(est, leg)
        self._torso_torques(est, (leg,), tau)
        self._foot_flat(est, leg, tau, 0.3 * cfg.foot_kp, cfg.foot_kd)

    def _observe_lip_velocity(self, est: CassieState, dt: float) -> None:
        """The CoM velocity the step is planned from: v <- v + lambda^2 c dt (the LIP's acceleration
        at the CoM c relative to the stance foot, which the stance force F ~ c / z_c makes), then
        v <- v + (dt / tau)(v_est - v) toward the estimator's velocity. The estimator's velocity
        jumps by up to 0.9 m/s while a new stance foot lands and the swing leg swings; through
        the deadbeat gain (0.4 s near touchdown) such a jump moved the planned step by 0.2 m or more."""
        v_est = est.vel_mps[:2]
        if self._lip_vel is None:
            self._lip_vel = v_est.copy()
        com = est.pelvis_rel_stance_m + est.com_rel_pelvis_m
        lam2 = GRAVITY_MPS2 / max(float(com[2]), 0.3)
        self._lip_vel += lam2 * com[:2] * dt
        self._lip_vel += min(1.0, dt / self.config.velocity_observer_time_constant_s) * (v_est - self._lip_vel)

    def _plan_step(self, est: CassieState, swing: int, t_left_s: float) -> tuple[float, float]:
        """The H-LIP step from the CoM and the observed LIP velocity (``_observe_lip_velocity``);
        the inner step of the lateral orbit (w - |v| T) is kept at least ``narrow_step_m``."""
        com = est.pelvis_rel_stance_m + est.com_rel_pelvis_m
        self._hlip.set_height(max(float(com[2]), 0.3))
        x, y = float(com[0]), float(com[1])
        v = est.vel_mps if self._lip_vel is None else self._lip_vel
        vx, vy = float(v[0]), float(v[1])
        cfg = self.config
        bias = (self._vel_bias[0], self._vel_bias[1] + self._turn_gain * self._yaw_rate)
        return self._hlip_steps(x, vx, y, vy, swing == cc.LEFT, t_left_s, bias,
                                cfg.narrow_step_m, cfg.lateral_step_gain)

    def _swing_torques(self, est: CassieState, leg: int, t_in_step: float, tau: np.ndarray) -> None:
        cfg = self.config
        period = cfg.step_time_s
        s, fx, fy, lift = self._swing_curve(est, leg, t_in_step)
        stance_foot = est.feet_rel_pelvis_m[1 - leg]
        gx, gy = est.ground_slope
        target = self._to_pelvis(est, (stance_foot[0] + fx, stance_foot[1] + fy,
                                       stance_foot[2] + gx * fx + gy * fy + lift))
        prev = self._swing_prev
        self._swing_prev = target
        vel_target = np.zeros(3) if prev is None else (target - prev) / cfg.control_period_s
        ls = est.legs[leg]
        o = 5 * leg
        # damping on the foot velocity the motors make (stiff springs), not the measured one: see
        # ``swing_kd``
        motor_vel = ls.jac_motor @ self._reading_vel[o:o + 5]
        force = cfg.swing_kp * (target - ls.foot_m) + cfg.swing_kd * (vel_target - motor_vel)
        tau[o:o + 4] += ls.jac_motor[:, :4].T @ force + ls.gravity_motor_nm[:4]
        # the swing hip turns the foot to the heading target, ahead by yaw_rate T / 2 (the pelvis'
        # own yaw wobbles by 3-6 deg with the steps: a foot swung along the pelvis landed that far
        # off the heading, and the stance that followed turned the robot by as much)
        off = _clamp(math.remainder(self._yaw_target - est.yaw_rad, 2 * math.pi), cfg.yaw_error_limit_rad)
        yaw_joint = (off + 0.5 * self._yaw_rate * period * smooth(s)) / float(ls.hip_axes[1, 2])
        jp, jv = self._reading_pos, self._reading_vel
        tau[o + cc.HIP_YAW] = (cfg.swing_yaw_kp * (yaw_joint - jp[o + cc.HIP_YAW])
                               - cfg.swing_yaw_kd * jv[o + cc.HIP_YAW] + ls.gravity_motor_nm[1])
        tau[o + cc.FOOT] += ls.gravity_motor_nm[4]
        self._foot_flat(est, leg, tau, cfg.foot_kp, cfg.foot_kd)

    def _record_touchdown(self, est: CassieState) -> None:
        leg = self.stance_leg
        foot = est.feet_rel_pelvis_m[leg]
        n = max(self._vel_count, 1)
        cfg = self.config
        mean = self._vel_sum / n
        # the lead's gain for the coming step: lateral_turn_lead_s x the mean forward velocity of
        # the last two steps (one left, one right stance: turning in place crouched, the step means
        # alternated 0 / 0.1 m/s, and a lead alternating with them rocked the lateral orbit up to
        # its 0.6 m steps); the yaw rate is the tick's target (``_plan_step``)
        step_vx = float(mean[0])
        self._turn_gain = cfg.lateral_turn_lead_s * 0.5 * (step_vx + self._prev_step_vx)
        self._prev_step_vx = step_vx
        self._update_velocity_bias(mean, ((cfg.velocity_ki, cfg.velocity_bias_limit_mps),
                                          (cfg.lateral_velocity_ki, cfg.lateral_velocity_bias_limit_mps)))
        length = float(np.linalg.norm(foot))
        self._keep_touchdown(TouchdownRecord(
            stamp_s=est.stamp_s, stance_leg=leg, leg_length_m=length,
            leg_angle_rad=math.atan2(float(foot[0]), -float(foot[2])),
            abduction_rad=math.atan2(float(foot[1]), -float(foot[2])),
            foot_rel_pelvis_m=tuple(float(v) for v in foot), vx_mps=float(mean[0]),
            vy_mps=float(mean[1]), q_z_m=est.q_z_m, command=self._command_tuple()))
        self._vel_sum[:] = 0.0
        self._vel_count = 0
