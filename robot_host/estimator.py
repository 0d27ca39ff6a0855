"""State estimation for the walking controller from a ``SensorReading`` only (docs/design.md §3).

- Orientation R (world <- pelvis) and angular rate come from the IMU (its orientation output and
  gyro), roll/pitch/yaw are Z-Y-X angles of R; the heading frame is the world rotated by yaw.
- Leg kinematics with the stance foot fixed on the ground: with p_s the stance foot centre
  relative to the pelvis origin (pelvis frame, ``leg_kinematics``), the pelvis relative to the
  stance foot is r = -R p_s and its velocity is v_kin = -R (omega x p_s + J_s dq_s).
- Walking height q_z = -(R p_s)_z + rho (foot radius): pelvis height above the ground under the
  stance foot.
- Velocity: complementary filter, v <- v + (R a - g) dt, then v <- v + (dt / tau_v)(v_kin - v):
  the accelerometer carries the fast part, kinematics the slow part (impacts are smoothed).
- Ground: at each stance change both feet are on the ground; the foothold step (dx, dy, dz)
  updates a ground gradient g by normalised LMS, dz = g_x dx + g_y dy (slopes, the slopes scenario), and
  q_z is measured from that plane under the pelvis: q_z = -(R p_s)_z + rho + g . (R p_s)_xy.
- Stance: the controller's phase clock decides the stance leg (fixed 0.4 s steps); the estimator
  reports each leg's axial load F = -tau_knee / (a sin(kappa/2)) (N, positive when pushing),
  from which touchdown and lift-off can be seen.

Two implementations of the same arithmetic: this module is the Python reference, and
``robot_host/compiled/kernels.py`` the compiled one (numba) that runs by default; ``implementation``
("compiled" or "python", default from the environment variable ``HCNAV_2KHZ``, else "compiled")
picks one.

| symbol | meaning | unit |
|---|---|---|
| R | pelvis orientation, world <- pelvis | - |
| omega | gyro, pelvis frame | rad/s |
| p_s | stance foot centre relative to pelvis origin, pelvis frame | m |
| v | pelvis velocity relative to the ground, world axes | m/s |
| q_z | walking height | m |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from robot_host import biped_constants as bc
from robot_host.backend import SensorReading
from robot_host.biped_model import DEFAULT_GEOMETRY, BipedGeometry
from robot_host.compiled import load_kernels, resolve_implementation
from robot_host.leg_kinematics import Vec3, foot_jacobian, foot_position

GRAVITY_MPS2 = 9.81

@dataclass(frozen=True)
class EstimatorConfig:
    """Filter constants of the estimator."""

    velocity_time_constant_s: float = 0.03
    slope_gain: float = 0.5
    max_slope: float = 0.35

    def __post_init__(self) -> None:
        if not 0.0 <= self.slope_gain <= 1.0:
            raise ValueError(f"slope_gain must be in [0, 1], got {self.slope_gain!r}")
        if not 0.0 <= self.max_slope < 1.0:
            raise ValueError(f"max_slope must be in [0, 1), got {self.max_slope!r}")
        if not (self.velocity_time_constant_s > 0 and math.isfinite(self.velocity_time_constant_s)):
            raise ValueError(f"velocity_time_constant_s must be > 0, got "
                             f"{self.velocity_time_constant_s!r}")


class EstimatedState(NamedTuple):
    """What the controller knows about the robot at one tick (heading frame unless noted).

    An immutable record built 2000 times a second (a NamedTuple costs a tenth of a frozen
    dataclass to construct).
    """

    stamp_s: float
    rot: tuple[float, ...]          # world <- pelvis, row-major 3x3
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gyro_radps: Vec3                # pelvis frame
    yaw_rate_radps: float           # world z
    stance_leg: int                 # biped_constants.LEFT or RIGHT
    pelvis_rel_stance_m: Vec3       # heading frame
    vel_mps: Vec3                   # heading frame
    q_z_m: float                    # above the ground plane under the pelvis
    q_z_rate_mps: float
    ground_slope: tuple[float, float]   # dz/dx, dz/dy of the ground, heading frame
    foot_rel_pelvis_m: tuple[Vec3, Vec3]   # per leg, heading frame
    leg_q: tuple[tuple[float, ...], tuple[float, ...]]
    leg_dq: tuple[tuple[float, ...], tuple[float, ...]]
    leg_jac: tuple  # per leg: Jacobian columns (pelvis frame) for the stance leg, None for swing
    leg_load_n: tuple[float, float]


def quat_to_rot(w: float, x: float, y: float, z: float) -> tuple[float, ...]:
    """Row-major rotation matrix of a unit quaternion (w, x, y, z)."""
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def rot_apply(rot: tuple[float, ...], v: Vec3) -> Vec3:
    return (rot[0] * v[0] + rot[1] * v[1] + rot[2] * v[2],
            rot[3] * v[0] + rot[4] * v[1] + rot[5] * v[2],
            rot[6] * v[0] + rot[7] * v[1] + rot[8] * v[2])


def rot_apply_t(rot: tuple[float, ...], v: Vec3) -> Vec3:
    """R^T v."""
    return (rot[0] * v[0] + rot[3] * v[1] + rot[6] * v[2],
            rot[1] * v[0] + rot[4] * v[1] + rot[7] * v[2],
            rot[2] * v[0] + rot[5] * v[1] + rot[8] * v[2])


class StateEstimator:
    """Stateful estimator; call ``update`` once per controller tick.

    ``implementation``: "compiled" (``kernels.estimate``) or "python" (this module); None reads
    $HCNAV_2KHZ. Raises CompiledPathUnavailable when the compiled path cannot be loaded."""

    def __init__(self, geometry: BipedGeometry = DEFAULT_GEOMETRY,
                 config: EstimatorConfig = EstimatorConfig(),
                 implementation: str | None = None) -> None:
        self.geometry = geometry
        self.config = config
        self.implementation = resolve_implementation(implementation)
        self._a = geometry.segment_length_m
        self._hips = (geometry.hip_offset_m(1.0), geometry.hip_offset_m(-1.0))
        self.kernels = load_kernels(self.implementation)
        if self.kernels is not None:
            k = self.kernels
            self.kernel_params = k.make_params(geometry, config)
            self.kernel_state = np.zeros(k.ES_SIZE)   # filter state, kernels.ES_* layout
            self.kernel_estimate = np.zeros(k.E_SIZE)  # latest estimate, kernels.E_* layout
        self.reset()

    def reset(self) -> None:
        self._vel_world: list[float] | None = None
        self._last_stamp_s: float | None = None
        self._last_stance: int | None = None
        self._slope = (0.0, 0.0)
        if self.kernels is not None:
            self.kernels.reset_estimator_state(self.kernel_state)
            self.kernel_estimate[:] = 0.0

    def _update_ground_slope(self, new_foot: Vec3, old_foot: Vec3) -> None:
        """Normalised LMS on the foothold step: dz = g_x dx + g_y dy (world axes)."""
        cfg = self.config
        dx, dy, dz = new_foot[0] - old_foot[0], new_foot[1] - old_foot[1], new_foot[2] - old_foot[2]
        n2 = dx * dx + dy * dy
        if n2 < 0.01:
            return
        gx, gy = self._slope
        err = dz - (gx * dx + gy * dy)
        gx += cfg.slope_gain * err * dx / n2
        gy += cfg.slope_gain * err * dy / n2
        norm = math.hypot(gx, gy)
        if norm > cfg.max_slope:
            gx, gy = gx * cfg.max_slope / norm, gy * cfg.max_slope / norm
        self._slope = (gx, gy)

    def update(self, reading: SensorReading, stance_leg: int) -> EstimatedState:
        if stance_leg not in (bc.LEFT, bc.RIGHT):
            raise ValueError(f"stance_leg must be 0 (left) or 1 (right), got {stance_leg!r}")
        k = self.kernels
        if k is not None:
            k.estimate(reading.stamp_s, reading.imu_quat_wxyz, reading.gyro_radps, reading.accel_mps2,
                       reading.joint_pos_rad, reading.joint_vel_radps, reading.motor_torque_nm,
                       stance_leg, self.kernel_state, self.kernel_params, self.kernel_estimate)
            return k.estimated_state(self.kernel_estimate)
        qw, qx, qy, qz = reading.imu_quat_wxyz.tolist()
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        rot = quat_to_rot(qw / norm, qx / norm, qy / norm, qz / norm)
        roll = math.atan2(rot[7], rot[8])
        pitch = -math.asin(-1.0 if rot[6] < -1.0 else (1.0 if rot[6] > 1.0 else rot[6]))
        yaw = math.atan2(rot[3], rot[0])
        cy, sy = math.cos(yaw), math.sin(yaw)
        wx, wy, wz = reading.gyro_radps.tolist()
        jpos = reading.joint_pos_rad.tolist()
        jvel = reading.joint_vel_radps.tolist()
        jtau = reading.motor_torque_nm.tolist()
        a = self._a

        feet_heading = [None, None]
        feet_world = [None, None]
        jacs = [None, None]
        loads = [0.0, 0.0]
        legs_q = (tuple(jpos[0:4]), tuple(jpos[4:8]))
        legs_dq = (tuple(jvel[0:4]), tuple(jvel[4:8]))
        stance_rel_world = stance_vel_world = None
        for leg in (bc.LEFT, bc.RIGHT):
            q = legs_q[leg]
            hip = self._hips[leg]
            if leg == stance_leg:
                p_leg, cols = foot_jacobian(q, a)
                jacs[leg] = cols
            else:
                p_leg = foot_position(q, a)
            p = (p_leg[0] + hip[0], p_leg[1] + hip[1], p_leg[2] + hip[2])
            pw = rot_apply(rot, p)
            feet_heading[leg] = (cy * pw[0] + sy * pw[1], -sy * pw[0] + cy * pw[1], pw[2])
            feet_world[leg] = pw
            loads[leg] = -jtau[4 * leg + 3] / (a * max(math.sin(0.5 * q[3]), 0.05))
            if leg == stance_leg:
                dq = legs_dq[leg]
                c0, c1, c2, c3 = cols
                jd0 = c0[0] * dq[0] + c1[0] * dq[1] + c2[0] * dq[2] + c3[0] * dq[3]
                jd1 = c0[1] * dq[0] + c1[1] * dq[1] + c2[1] * dq[2] + c3[1] * dq[3]
                jd2 = c0[2] * dq[0] + c1[2] * dq[1] + c2[2] * dq[2] + c3[2] * dq[3]
                rel_vel = (wy * p[2] - wz * p[1] + jd0, wz * p[0] - wx * p[2] + jd1,
                           wx * p[1] - wy * p[0] + jd2)
                vw = rot_apply(rot, rel_vel)
                stance_rel_world = pw
                stance_vel_world = (-vw[0], -vw[1], -vw[2])

        dt = 0.0 if self._last_stamp_s is None else reading.stamp_s - self._last_stamp_s
        self._last_stamp_s = reading.stamp_s
        if self._vel_world is None or dt <= 0.0:
            self._vel_world = list(stance_vel_world)
        else:
            acc = rot_apply(rot, reading.accel_mps2.tolist())
            k = min(1.0, dt / self.config.velocity_time_constant_s)
            v = self._vel_world
            pred = (v[0] + acc[0] * dt, v[1] + acc[1] * dt, v[2] + (acc[2] - GRAVITY_MPS2) * dt)
            sv = stance_vel_world
            self._vel_world = [pred[0] + k * (sv[0] - pred[0]), pred[1] + k * (sv[1] - pred[1]),
                               pred[2] + k * (sv[2] - pred[2])]
        if self._last_stance is not None and stance_leg != self._last_stance:
            self._update_ground_slope(feet_world[stance_leg], feet_world[self._last_stance])
        self._last_stance = stance_leg
        v = self._vel_world
        r = stance_rel_world
        gx, gy = self._slope
        return EstimatedState(
            stamp_s=reading.stamp_s, rot=rot, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw,
            gyro_radps=(wx, wy, wz),
            yaw_rate_radps=rot[6] * wx + rot[7] * wy + rot[8] * wz,
            stance_leg=stance_leg,
            pelvis_rel_stance_m=(-(cy * r[0] + sy * r[1]), -(-sy * r[0] + cy * r[1]), -r[2]),
            vel_mps=(cy * v[0] + sy * v[1], -sy * v[0] + cy * v[1], v[2]),
            q_z_m=-r[2] + self.geometry.foot_radius_m + gx * r[0] + gy * r[1],
            q_z_rate_mps=v[2] - gx * v[0] - gy * v[1],
            ground_slope=(cy * gx + sy * gy, -sy * gx + cy * gy),
            foot_rel_pelvis_m=(feet_heading[0], feet_heading[1]),
            leg_q=legs_q, leg_dq=legs_dq,
            leg_jac=(jacs[0], jacs[1]), leg_load_n=(loads[0], loads[1]),
        )
