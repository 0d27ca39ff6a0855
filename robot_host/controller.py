"""The 2 kHz walking controller: H-LIP stepping on virtual legs (docs/design.md §3, paper §III-C).

It tracks the command c = [vx, vy, q_z, yaw_rate] (heading frame; m/s, m/s, m, rad/s) with fixed
0.4 s steps and instant support transfer, from ``EstimatedState`` only:

1. Internal targets follow the command through the command path's one rate limiter: each of
   vx, vy, q_z moves towards the command at its own limit (acceleration, height rate), unless
   that step would leave ``feasible_region`` (the command gate's convex X_cfeas ∩ box); then the
   gait parameter p = [vx, vy, q_z] moves along the straight segment towards the command, as
   fast as the slowest component's limit allows. The present target and the command (projected
   by the gate) both lie in the convex region, so every target in between does too. The yaw
   rate follows its acceleration limit on its own.
2. Stance leg: a ground force through the CoM, F = F_z [x / z, y / z, 1] with
   F_z = m g + K_z (q_z* - q_z) + D_z (dq_z* - dq_z), is produced by tau = -J' F (J: foot
   Jacobian of the virtual leg); this sets the virtual leg length.  The stance hip roll and
   pitch add PD torques that hold the torso upright, the stance hip yaw servos the heading.
3. Swing leg: the H-LIP step u (``hlip.py``, sagittal period-1, lateral period-2) is the landing
   point relative to the stance foot; the foot follows a smooth curve from its lift-off point
   (quintic blend, bell-shaped lift of ``swing_height_m`` above the estimated ground plane)
   and the joints track the analytic IK of that curve with PD.  The swing hip yaw pre-turns
   by yaw_rate T / 2.
4. At every touchdown a ``TouchdownRecord`` stores the new stance leg's virtual leg length,
   angle and abduction and the gait parameter p = [vx, vy, q_z] of the step just ended
   (foot-placement heuristics, paper §IV-C eq. 5-6).

Two implementations of the same arithmetic: this module (with ``estimator.py``, ``hlip.py`` and
``leg_kinematics.py``) is the Python reference; ``robot_host/compiled/kernels.py`` compiles estimator and
controller into one numba call per tick and runs by default (``implementation`` "compiled" or
"python", default from $HCNAV_2KHZ, else "compiled").  They give the same torques to 1e-9 N m on
a recorded walk (``tests/robot_host/test_compiled_controller.py``).

Height limits on speed come from the robot, not from a table here: crouched, the knee is bent
further (l = 2 a cos(kappa/2)), so the thigh is already flexed and the hip flexion limit leaves
less forward leg angle; long steps then land short and the robot falls (1.0 m/s walks at
0.95 m and falls at 0.7 m).  Near 1.0 m the leg's length limits the reach instead.

| symbol | meaning | unit |
|---|---|---|
| x, y, z | pelvis relative to the stance foot, heading frame | m |
| q_z*, dq_z* | rate-limited height target and its rate | m, m/s |
| K_z, D_z | ``height_kp``, ``height_kd`` | N/m, N s/m |
| u | H-LIP step, new stance foot minus old (x forward, y left) | m |
| T | step time (0.4) | s |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from messages import WalkCommand, limits
from robot_host import biped_constants as bc
from robot_host.backend import SensorReading
from robot_host.biped_model import DEFAULT_GEOMETRY, BipedGeometry
from robot_host.compiled import resolve_implementation
from robot_host.controller_config import ControllerConfig
from robot_host.estimator import EstimatedState, StateEstimator, rot_apply_t
from robot_host.gait import GaitController, smooth
from robot_host.hlip import HlipStepper
from robot_host.leg_kinematics import inverse_kinematics
from runtime.config import require_finite

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class TouchdownRecord:
    """New stance leg at touchdown and the gait parameter of the step that just ended.

    Leg coordinates are in the heading frame, hip centre to foot centre:
    leg_angle_rad = atan2(dx, -dz) (positive: foot ahead of the hip),
    abduction_rad = atan2(dy, -dz) (positive: foot left of the hip).
    """

    stamp_s: float
    stance_leg: int
    leg_length_m: float
    leg_angle_rad: float
    abduction_rad: float
    foot_rel_pelvis_m: tuple[float, float, float]
    vx_mps: float
    vy_mps: float
    q_z_m: float
    command: tuple[float, float, float, float]


def check_command(command: WalkCommand) -> WalkCommand:
    """``command`` if the controller can follow it; ValueError (naming the field) for a non-finite
    component or a height outside ``messages.limits.CONTROLLER_Q_Z_M``."""
    if not isinstance(command, WalkCommand):
        raise ValueError(f"command must be a messages.WalkCommand, got {command!r}")
    values = (command.vx_mps, command.vy_mps, command.qz_m, command.yaw_rate_radps)
    if not (type(values[0]) is float and type(values[1]) is float and type(values[2]) is float
            and type(values[3]) is float and math.isfinite(sum(values))):   # (the 2 kHz path's quick test)
        require_finite(command, ("vx_mps", "vy_mps", "qz_m", "yaw_rate_radps"), "WalkCommand")
    if not limits.CONTROLLER_Q_Z_M.contains(command.qz_m):
        raise ValueError(f"WalkCommand.qz_m {command.qz_m!r} m is outside the controller's heights "
                         f"{limits.CONTROLLER_Q_Z_M.as_tuple()} m")
    return command


class WalkingController(GaitController):
    """Call ``tick(reading)`` every physics step; it returns the 8 motor torques (N m).

    ``implementation``: "compiled" (``kernels.tick``, the default) or "python" (this module);
    None reads $HCNAV_2KHZ. Raises ``robot_host.compiled.CompiledPathUnavailable`` when the compiled path
    is asked for and cannot be loaded."""

    def __init__(self, geometry: BipedGeometry = DEFAULT_GEOMETRY,
                 config: ControllerConfig = ControllerConfig(),
                 implementation: str | None = None) -> None:
        self.geometry = geometry
        self.config = config
        self.implementation = resolve_implementation(implementation)
        self.estimator = StateEstimator(geometry, implementation=self.implementation)
        self.touchdowns: list[TouchdownRecord] = []
        self.command = WalkCommand(0.0, 0.0, config.initial_height_m, 0.0)
        self._last_state: EstimatedState | None = None
        self._kernels = k = self.estimator.kernels
        if k is not None:
            self._kernel_params = k.make_params(geometry, self.estimator.config, config)
            self._kernel_state = np.zeros(k.CS_SIZE)   # kernels.CS_* layout
            self._kernel_td = np.zeros(k.T_SIZE)
            self._kernel_tau = np.zeros(bc.N_JOINTS)
            self._state_cache: tuple[float, EstimatedState] | None = None   # (kernels.E_SEQ, state)
            self._kernel_region = np.zeros((0, 4))   # feasible_region as the kernel reads it
        self._init_command_targets()
        self._a = geometry.segment_length_m
        self._rho = geometry.foot_radius_m
        self._hips = (geometry.hip_offset_m(1.0), geometry.hip_offset_m(-1.0))
        leg_mass = (2 * geometry.hip_link_mass_kg + geometry.thigh_mass_kg
                    + geometry.shin_mass_kg)
        self._supported_mass_kg = geometry.total_mass_kg - leg_mass
        self._limits = geometry.torque_limits_nm * 2
        self._hlip = HlipStepper(config.step_time_s)
        self.reset()

    # -- public API ------------------------------------------------------------------------------
    def reset(self) -> None:
        cfg = self.config
        self.estimator.reset()
        self.touchdowns.clear()
        self._reset_gait(bc.LEFT, cfg.initial_height_m)
        self._q_swing_prev: tuple[float, ...] | None = None
        self._vel_sum = [0.0, 0.0]
        self._vel_bias = [0.0, 0.0]
        self._last_state = None
        if self._kernels is not None:
            self._kernels.reset_controller_state(self._kernel_state, cfg.initial_height_m, self.stance_leg)
            self._set_kernel_command(self.command)
            self._state_cache = None

    def set_command(self, command: WalkCommand) -> None:
        """The command to track (``check_command``: ValueError for one it cannot follow)."""
        self.command = check_command(command)
        if self._kernels is not None:
            self._set_kernel_command(command)

    @property
    def last_state(self) -> EstimatedState | None:
        """The estimate of the last tick (None before the first); safe to read from another thread."""
        k = self._kernels
        if k is None:
            return self._last_state
        e = self.estimator.kernel_estimate
        seq = float(e[k.E_SEQ])
        if seq == 0.0:
            return None
        cache = self._state_cache
        if cache is None or cache[0] != seq:
            state = k.estimated_state(e)
            cache = self._state_cache = (seq, state)
        return cache[1]

    def estimated_height_m(self) -> float | None:
        """The last tick's estimated walking height q_z (None before the first tick): read straight
        from the estimate, without building ``last_state`` (the 2 kHz command path's watchdog)."""
        k = self._kernels
        if k is None:
            return None if self._last_state is None else float(self._last_state.q_z_m)
        e = self.estimator.kernel_estimate
        return None if e[k.E_SEQ] == 0.0 else float(e[k.E_QZ])

    def estimated_heading_slope_deg(self) -> float | None:
        """The last tick's estimated ground slope along the heading, degrees (+ uphill; None before
        the first tick), without building ``last_state``."""
        k = self._kernels
        if k is None:
            return None if self._last_state is None else math.degrees(math.atan(self._last_state.ground_slope[0]))
        e = self.estimator.kernel_estimate
        return None if e[k.E_SEQ] == 0.0 else math.degrees(math.atan(float(e[k.E_SLOPE])))

    @property
    def targets(self) -> tuple[float, float, float, float]:
        """Rate-limited internal targets (vx, vy, q_z, yaw_rate)."""
        k = self._kernels
        if k is not None:
            s = self._kernel_state
            return float(s[k.CS_VX]), float(s[k.CS_VY]), float(s[k.CS_Z_TARGET]), float(s[k.CS_YAW_RATE])
        return self._python_targets()

    @property
    def phase(self) -> float:
        """Fraction of the current step elapsed, in [0, 1)."""
        k = self._kernels
        if k is not None:
            s = self._kernel_state
            if math.isnan(s[k.CS_STEP_START]):
                return 0.0
            return float(s[k.CS_LAST_STAMP] - s[k.CS_STEP_START]) / self.config.step_time_s
        return self._python_phase()

    def tick(self, reading: SensorReading) -> np.ndarray:
        if self._kernels is not None:
            return self._tick_compiled(reading)
        t = reading.stamp_s
        dt, switched = self._advance_clock(t)
        est = self.estimator.update(reading, self.stance_leg)
        self._last_state = est
        stance, swing = self.stance_leg, 1 - self.stance_leg
        if switched:
            self._record_touchdown(est)
        if self._swing_start is None or switched:
            fs, fw = est.foot_rel_pelvis_m[stance], est.foot_rel_pelvis_m[swing]
            self._swing_start = (fw[0] - fs[0], fw[1] - fs[1])
            self._q_swing_prev = None
        if self._yaw_target is None:
            self._yaw_target = est.yaw_rad
        self._vel_sum[0] += est.vel_mps[0]
        self._vel_sum[1] += est.vel_mps[1]
        self._vel_count += 1

        self._update_targets(dt, est)
        tau = [0.0] * bc.N_JOINTS
        t_in_step = t - self._step_start_s
        self._stance_torques(est, stance, tau)
        self._swing_torques(est, swing, t_in_step, tau)
        return np.array([lim if t > lim else (-lim if t < -lim else t)
                         for t, lim in zip(tau, self._limits)])

    # -- internals -------------------------------------------------------------------------------
    def _limits_changed(self) -> None:
        if self._kernels is not None:
            self._kernel_params[self._kernels.P_ACCEL] = self._accel_mps2
            self._kernel_region = np.array(self._region_rows, dtype=float).reshape(-1, 4)

    def _set_kernel_command(self, command: WalkCommand) -> None:
        s, i = self._kernel_state, self._kernels.CS_CMD
        s[i], s[i + 1], s[i + 2], s[i + 3] = command.vx_mps, command.vy_mps, command.qz_m, command.yaw_rate_radps

    def _tick_compiled(self, reading: SensorReading) -> np.ndarray:
        """One ``kernels.tick`` call; Python work only at a stance change (the touchdown record)."""
        est, tau = self.estimator, self._kernel_tau
        switched = self._kernels.tick(
            reading.stamp_s, reading.imu_quat_wxyz, reading.gyro_radps, reading.accel_mps2,
            reading.joint_pos_rad, reading.joint_vel_radps, reading.motor_torque_nm,
            est.kernel_state, self._kernel_state, self._kernel_params, self._kernel_region, est.kernel_estimate,
            self._kernel_td, tau)
        if switched:
            self.stance_leg = 1 - self.stance_leg
            self.steps_taken += 1
            k, td = self._kernels, self._kernel_td.tolist()
            self._keep_touchdown(TouchdownRecord(
                stamp_s=reading.stamp_s, stance_leg=self.stance_leg, leg_length_m=td[k.T_LENGTH],
                leg_angle_rad=td[k.T_ANGLE], abduction_rad=td[k.T_ABDUCTION],
                foot_rel_pelvis_m=tuple(td[k.T_FOOT:k.T_FOOT + 3]), vx_mps=td[k.T_VX],
                vy_mps=td[k.T_VY], q_z_m=td[k.T_QZ],
                command=self._command_tuple()))
        return tau.copy()

    def _update_targets(self, dt: float, est: EstimatedState) -> None:
        """One tick of the rate limiter: ``GaitController._follow_command`` at this tick's vx/vy
        rate (``braking``) inside ``feasible_region`` (``kernels._update_targets`` in numba)."""
        self._follow_gated_command(dt, est.yaw_rad)

    def _to_leg_frame(self, est: EstimatedState, v_heading: tuple[float, float, float]):
        cy, sy = math.cos(est.yaw_rad), math.sin(est.yaw_rad)
        vw = (cy * v_heading[0] - sy * v_heading[1], sy * v_heading[0] + cy * v_heading[1],
              v_heading[2])
        return rot_apply_t(est.rot, vw)

    def _stance_torques(self, est: EstimatedState, leg: int, tau: list[float]) -> None:
        cfg = self.config
        x, y, z = est.pelvis_rel_stance_m
        fz = (self._supported_mass_kg * GRAVITY_MPS2
              + cfg.height_kp * (self._z_target - est.q_z_m)
              + cfg.height_kd * (self._z_rate - est.q_z_rate_mps))
        fz = max(fz, 0.0)
        zc = max(z - cfg.com_below_pelvis_m, 0.2)
        force = self._to_leg_frame(est, (fz * x / zc, fz * y / zc, fz))
        cols = est.leg_jac[leg]
        o = leg * bc.N_LEG_JOINTS
        for j in range(4):
            c = cols[j]
            tau[o + j] = -(c[0] * force[0] + c[1] * force[1] + c[2] * force[2])
        wx, wy, _ = est.gyro_radps
        tau[o + bc.HIP_ROLL] += cfg.torso_kp * est.roll_rad + cfg.torso_kd * wx
        tau[o + bc.HIP_PITCH] += (cfg.torso_kp * (est.pitch_rad - cfg.torso_pitch_rad)
                                  + cfg.torso_kd * wy)
        yaw_err = math.remainder(est.yaw_rad - self._yaw_target, 2 * math.pi)
        tau[o + bc.HIP_YAW] += (cfg.yaw_kp * yaw_err
                                + cfg.yaw_kd * (est.yaw_rate_radps - self._yaw_rate))

    def _plan_step(self, est: EstimatedState, swing: int, t_left_s: float) -> tuple[float, float]:
        """The H-LIP step from the pelvis (the CoM ``com_below_pelvis_m`` below the height target)."""
        cfg = self.config
        self._hlip.set_height(max(self._z_target - cfg.com_below_pelvis_m, 0.3))
        x, y, _ = est.pelvis_rel_stance_m
        vx, vy, _ = est.vel_mps
        return self._hlip_steps(x, vx, y, vy, swing == bc.LEFT, t_left_s, self._vel_bias, cfg.min_step_width_m)

    def _swing_torques(self, est: EstimatedState, leg: int, t_in_step: float,
                       tau: list[float]) -> None:
        cfg = self.config
        period = cfg.step_time_s
        s, fx, fy, lift = self._swing_curve(est, leg, t_in_step)
        x, y, _ = est.pelvis_rel_stance_m
        gx, gy = est.ground_slope
        stance_z = est.foot_rel_pelvis_m[1 - leg][2]
        target = (fx - x, fy - y, stance_z + gx * fx + gy * fy + lift)
        p = self._to_leg_frame(est, target)
        hip = self._hips[leg]
        yaw_joint = 0.5 * self._yaw_rate * period * smooth(s)
        q_des = inverse_kinematics((p[0] - hip[0], p[1] - hip[1], p[2] - hip[2]), yaw_joint,
                                   self._a)
        prev = self._q_swing_prev
        self._q_swing_prev = q_des
        q, dq = est.leg_q[leg], est.leg_dq[leg]
        o = leg * bc.N_LEG_JOINTS
        inv_dt = 1.0 / cfg.control_period_s
        if prev is None:
            prev = q_des
        for j, (qd, qp, qj, dqj, kp, kd) in enumerate(zip(q_des, prev, q, dq, cfg.swing_kp,
                                                          cfg.swing_kd)):
            tau[o + j] = kp * (qd - qj) + kd * ((qd - qp) * inv_dt - dqj)

    def _record_touchdown(self, est: EstimatedState) -> None:
        leg = self.stance_leg
        foot = est.foot_rel_pelvis_m[leg]
        hip_heading = self._pelvis_to_heading(est, self._hips[leg])
        dx, dy, dz = foot[0] - hip_heading[0], foot[1] - hip_heading[1], foot[2] - hip_heading[2]
        n = max(self._vel_count, 1)
        cfg = self.config
        mean = (self._vel_sum[0] / n, self._vel_sum[1] / n)
        gain = (cfg.velocity_ki, cfg.velocity_bias_limit_mps)
        self._update_velocity_bias(mean, (gain, gain))
        self._keep_touchdown(TouchdownRecord(
            stamp_s=est.stamp_s, stance_leg=leg,
            leg_length_m=math.sqrt(dx * dx + dy * dy + dz * dz),
            leg_angle_rad=math.atan2(dx, -dz), abduction_rad=math.atan2(dy, -dz),
            foot_rel_pelvis_m=foot,
            vx_mps=mean[0], vy_mps=mean[1], q_z_m=est.q_z_m, command=self._command_tuple()))
        self._vel_sum = [0.0, 0.0]
        self._vel_count = 0

    @staticmethod
    def _pelvis_to_heading(est: EstimatedState, v_pelvis: tuple[float, float, float]):
        """A pelvis-frame vector in heading-frame axes."""
        r = est.rot
        w = (r[0] * v_pelvis[0] + r[1] * v_pelvis[1] + r[2] * v_pelvis[2],
             r[3] * v_pelvis[0] + r[4] * v_pelvis[1] + r[5] * v_pelvis[2],
             r[6] * v_pelvis[0] + r[7] * v_pelvis[1] + r[8] * v_pelvis[2])
        cy, sy = math.cos(est.yaw_rad), math.sin(est.yaw_rad)
        return (cy * w[0] + sy * w[1], -sy * w[0] + cy * w[1], w[2])
