"""The hcnav Cassie-class biped, written with ``mujoco.MjSpec`` (docs/design.md §3 "The simulated biped").

A floating pelvis (most of the mass) carries a 0.25 m sensor head on top and two legs.  Each leg
has hip roll, hip yaw, hip pitch and knee (all actuated, Cassie's joint order q1..q4) and a
sphere foot with no ankle, so the robot is underactuated like Cassie (whose feet cannot roll).
All three hip axes meet in one point, which makes the leg kinematics analytic
(``leg_kinematics.py``).

| symbol | value | meaning |
|---|---|---|
| m | 31.6 kg | total mass (``total_mass_kg``) |
| a | 0.55 m | thigh and shin length (equal segments) |
| rho | 0.02 m | foot sphere radius |
| hip offset | (0, +-0.10, -0.06) m | hip joint centre in the pelvis frame |
| q_z nominal | 1.0 m | pelvis height above the ground, knees bent about 66 deg |
| knee limit | 195 N m | Cassie knee peak (12.2 N m motor, 16:1 gear) |
| hip limits | 112.5 / 112.5 / 195 N m | roll / yaw / pitch (Cassie 4.5 N m x 25, 12.2 N m x 16) |
| omega_0 | 12.1 / 12.1 / 8.5 / 8.5 rad/s | joint speed where motor torque reaches 0 (assumed) |
| joint ranges | roll -15..22, yaw +-22, pitch -72..50, knee 17..155 deg | Cassie-like |
| stall ratio | 2 | tau_max = min(peak, 2 peak (1 - abs(omega) / omega_0)) while motoring |
| dt | 0.5 ms | physics timestep; the controller runs every step (2 kHz) |

The spec contains no ground or obstacles: ``worlds.add_world(spec, scenario)`` adds them.
Collision filtering: robot geoms have contype 2 / conaffinity 1, so they collide with world
geoms that keep MuJoCo's default contype = conaffinity = 1 and never with each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robot_host import biped_constants as bc
from robot_host.leg_kinematics import inverse_kinematics
from runtime.config import require_positive


@dataclass(frozen=True)
class BipedGeometry:
    """Dimensions and masses of the biped (SI units)."""

    segment_length_m: float = 0.55
    foot_radius_m: float = 0.02
    hip_lateral_m: float = 0.10
    hip_below_pelvis_m: float = 0.06
    sensor_head_height_m: float = 0.25
    pelvis_mass_kg: float = 22.5
    sensor_head_mass_kg: float = 1.5
    hip_link_mass_kg: float = 0.8
    thigh_mass_kg: float = 1.6
    shin_mass_kg: float = 0.6
    hip_roll_torque_nm: float = 112.5
    hip_yaw_torque_nm: float = 112.5
    hip_pitch_torque_nm: float = 195.0
    knee_torque_nm: float = 195.0
    hip_abduction_no_load_speed_radps: float = 12.1
    pitch_knee_no_load_speed_radps: float = 8.5
    stall_to_peak_torque_ratio: float = 2.0
    # Cassie-like joint ranges (rad); roll is for the left leg (positive = abduction), mirrored
    # on the right.  Hip pitch: negative = flexion (thigh forward), 72 deg; extension 50 deg.
    hip_roll_range_rad: tuple[float, float] = (-0.26, 0.39)
    hip_yaw_range_rad: tuple[float, float] = (-0.39, 0.39)
    hip_pitch_range_rad: tuple[float, float] = (-1.25, 0.87)
    knee_range_rad: tuple[float, float] = (0.30, 2.70)
    joint_armature_kgm2: float = 0.05
    joint_damping_nms: float = 0.5
    timestep_s: float = 0.0005

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if name.endswith("_range_rad"):
                if not (len(value) == 2 and all(math.isfinite(v) for v in value)
                        and value[0] < value[1]):
                    raise ValueError(f"BipedGeometry.{name} must be (low, high), got {value!r}")
                continue
            require_positive(self, (name,))

    @property
    def total_mass_kg(self) -> float:
        leg = self.hip_link_mass_kg * 2 + self.thigh_mass_kg + self.shin_mass_kg
        return self.pelvis_mass_kg + self.sensor_head_mass_kg + 2 * leg

    @property
    def torque_limits_nm(self) -> tuple[float, float, float, float]:
        """Per-leg motor torque limits in joint order (roll, yaw, pitch, knee)."""
        return (self.hip_roll_torque_nm, self.hip_yaw_torque_nm, self.hip_pitch_torque_nm,
                self.knee_torque_nm)

    @property
    def no_load_speeds_radps(self) -> tuple[float, float, float, float]:
        """Per-leg joint speeds (roll, yaw, pitch, knee) at which a motor's torque falls to 0."""
        return (self.hip_abduction_no_load_speed_radps, self.hip_abduction_no_load_speed_radps,
                self.pitch_knee_no_load_speed_radps, self.pitch_knee_no_load_speed_radps)

    def hip_offset_m(self, side_sign: float) -> tuple[float, float, float]:
        """Hip joint centre in the pelvis frame; side_sign is +1 (left) or -1 (right)."""
        return (0.0, side_sign * self.hip_lateral_m, -self.hip_below_pelvis_m)


DEFAULT_GEOMETRY = BipedGeometry()
ROBOT_RGBA = (0.35, 0.38, 0.45, 1.0)
HEAD_RGBA = (0.85, 0.55, 0.15, 1.0)


def _robot_geom(body: mujoco.MjsBody, name: str, **kwargs) -> mujoco.MjsGeom:
    kwargs.setdefault("contype", 2)
    kwargs.setdefault("conaffinity", 1)
    kwargs.setdefault("rgba", ROBOT_RGBA)
    return body.add_geom(name=name, group=bc.ROBOT_GEOM_GROUP, **kwargs)


def _camera_quat(tilt_down_rad: float) -> np.ndarray:
    """Quaternion of an optical frame (x right, y down, z forward) pitched down by tilt."""
    c, s = math.cos(tilt_down_rad), math.sin(tilt_down_rad)
    z_axis = np.array([c, 0.0, -s])
    x_axis = np.array([0.0, -1.0, 0.0])
    y_axis = np.cross(z_axis, x_axis)
    mat = np.column_stack([x_axis, y_axis, z_axis])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.reshape(-1))
    return quat


def _add_leg(spec: mujoco.MjSpec, pelvis: mujoco.MjsBody, side: str, geo: BipedGeometry) -> None:
    sign = 1.0 if side == "left" else -1.0
    a = geo.segment_length_m
    names = bc.LEG_JOINTS[side]
    roll = geo.hip_roll_range_rad
    roll_range = roll if sign > 0 else (-roll[1], -roll[0])
    ranges = (roll_range, geo.hip_yaw_range_rad, geo.hip_pitch_range_rad, geo.knee_range_rad)
    axes = ((1, 0, 0), (0, 0, 1), (0, 1, 0), (0, 1, 0))
    small_inertia = (0.002, 0.002, 0.002)

    roll_body = pelvis.add_body(name=bc.leg_body(side, "hip_roll"), pos=geo.hip_offset_m(sign),
                                mass=geo.hip_link_mass_kg, inertia=small_inertia)
    yaw_body = roll_body.add_body(name=bc.leg_body(side, "hip_yaw"),
                                  mass=geo.hip_link_mass_kg, inertia=small_inertia)
    thigh = yaw_body.add_body(name=bc.leg_body(side, "thigh"), ipos=(0, 0, -0.4 * a),
                              mass=geo.thigh_mass_kg, inertia=(0.04, 0.04, 0.002))
    shin = thigh.add_body(name=bc.leg_body(side, "shin"), pos=(0, 0, -a), ipos=(0, 0, -0.6 * a),
                          mass=geo.shin_mass_kg, inertia=(0.015, 0.015, 0.0005))
    foot_body_pos = (0.0, 0.0, -a)
    for body, joint_name, axis, rng in zip((roll_body, yaw_body, thigh, shin), names, axes, ranges):
        body.add_joint(name=joint_name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis,
                       range=rng, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                       armature=geo.joint_armature_kgm2, damping=geo.joint_damping_nms)
    _robot_geom(roll_body, f"robot/{side}_hip", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=(0.05, 0, 0), mass=0.0, contype=0, conaffinity=0)
    _robot_geom(thigh, f"robot/{side}_thigh", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=(0, 0, -0.06, 0, 0, -a + 0.04), size=(0.035, 0, 0), mass=0.0)
    _robot_geom(shin, f"robot/{side}_shin", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=(0, 0, -0.04, 0, 0, -a + 0.05), size=(0.022, 0, 0), mass=0.0)
    foot = _robot_geom(shin, f"robot/{side}_foot", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                       pos=foot_body_pos, size=(geo.foot_radius_m, 0, 0), mass=0.0,
                       condim=4, friction=(1.0, 0.03, 0.0001))
    foot.priority = 1
    shin.add_site(name=f"robot/{side}_foot_site", pos=foot_body_pos, size=(0.01, 0, 0),
                  group=bc.ROBOT_GEOM_GROUP)
    limits = geo.torque_limits_nm
    for joint_name, limit in zip(names, limits):
        act = spec.add_actuator(name=joint_name.replace("robot/", "robot/motor_"),
                                target=joint_name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = (-limit, limit)


def build_biped_spec(geometry: BipedGeometry = DEFAULT_GEOMETRY) -> mujoco.MjSpec:
    """Return a fresh MjSpec of the biped (no ground; see ``worlds.add_world``)."""
    geo = geometry
    spec = mujoco.MjSpec()
    spec.modelname = "hcnav_biped"
    spec.compiler.degree = False
    spec.option.timestep = geo.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC

    pelvis = spec.worldbody.add_body(name=bc.PELVIS_BODY, pos=(0, 0, 1.0), ipos=(0, 0, 0),
                                     mass=geo.pelvis_mass_kg, inertia=(0.30, 0.25, 0.25))
    pelvis.add_freejoint(name=bc.FREE_JOINT)
    _robot_geom(pelvis, bc.PELVIS_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=(0, 0, -0.06), size=(0.10, 0.15, 0.06), mass=0.0)
    pelvis.add_site(name=bc.IMU_SITE, size=(0.01, 0, 0), group=bc.ROBOT_GEOM_GROUP)

    h = geo.sensor_head_height_m
    head = pelvis.add_body(name=bc.SENSOR_HEAD_BODY, pos=(0, 0, 0.5 * h),
                           mass=geo.sensor_head_mass_kg, inertia=(0.01, 0.01, 0.005))
    _robot_geom(head, bc.SENSOR_HEAD_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                size=(0.06, 0.08, 0.5 * h), mass=0.0, rgba=HEAD_RGBA)
    head.add_site(name=bc.DEPTH_CAMERA_SITE, pos=(0.065, 0.0, 0.15 * h),
                  quat=_camera_quat(bc.DEPTH_CAMERA_TILT_RAD), size=(0.01, 0, 0),
                  group=bc.ROBOT_GEOM_GROUP)
    head.add_site(name=bc.TRACKING_CAMERA_SITE, pos=(0.065, 0.0, 0.35 * h), size=(0.01, 0, 0),
                  group=bc.ROBOT_GEOM_GROUP)

    for side in bc.LEG_SIDES:
        _add_leg(spec, pelvis, side, geo)

    _add_sensors(spec)
    return spec


def _add_sensors(spec: mujoco.MjSpec) -> None:
    site = mujoco.mjtObj.mjOBJ_SITE
    s = mujoco.mjtSensor
    spec.add_sensor(name=bc.SENSOR_IMU_QUAT, type=s.mjSENS_FRAMEQUAT, objtype=site,
                    objname=bc.IMU_SITE)
    spec.add_sensor(name=bc.SENSOR_IMU_GYRO, type=s.mjSENS_GYRO, objtype=site, objname=bc.IMU_SITE)
    spec.add_sensor(name=bc.SENSOR_IMU_ACCEL, type=s.mjSENS_ACCELEROMETER, objtype=site,
                    objname=bc.IMU_SITE)
    joint = mujoco.mjtObj.mjOBJ_JOINT
    # all positions, then all velocities: each block is contiguous in sensordata
    for joint_name, pos_name in zip(bc.JOINT_NAMES, bc.SENSOR_JOINT_POS):
        spec.add_sensor(name=pos_name, type=s.mjSENS_JOINTPOS, objtype=joint, objname=joint_name)
    for joint_name, vel_name in zip(bc.JOINT_NAMES, bc.SENSOR_JOINT_VEL):
        spec.add_sensor(name=vel_name, type=s.mjSENS_JOINTVEL, objtype=joint, objname=joint_name)


def standing_qpos(model: mujoco.MjModel, height_m: float,
                  geometry: BipedGeometry = DEFAULT_GEOMETRY, yaw_rad: float = 0.0,
                  xy_m: tuple[float, float] = (0.0, 0.0), ground_z_m: float = 0.0,
                  lateral_shift_m: float = 0.0) -> np.ndarray:
    """qpos with the pelvis at ``height_m`` above ``ground_z_m`` and both feet on the ground.

    The feet are under the hips; the pelvis is then moved ``lateral_shift_m`` to its left
    (the legs lean to keep the feet in place), knees bent as the height requires.
    """
    geo = geometry
    leg_length = height_m - geo.hip_below_pelvis_m - geo.foot_radius_m
    if not 0.3 < leg_length < 2 * geo.segment_length_m * 0.99:
        raise ValueError(f"standing height {height_m!r} m is outside the leg's reach")
    if abs(lateral_shift_m) > 0.2:
        raise ValueError(f"lateral_shift_m must be within 0.2 m, got {lateral_shift_m!r}")
    qpos = np.array(model.qpos0, dtype=float)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    qpos[bc.QPOS_PELVIS_POS] = (xy_m[0] - s * lateral_shift_m, xy_m[1] + c * lateral_shift_m,
                                ground_z_m + height_m)
    qpos[bc.QPOS_PELVIS_QUAT] = (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))
    joints = np.zeros(bc.N_JOINTS)
    for leg in (bc.LEFT, bc.RIGHT):
        q = inverse_kinematics((0.0, -lateral_shift_m, -leg_length), 0.0, geo.segment_length_m)
        joints[bc.LEG_SLICES[leg]] = q
    qpos[bc.QPOS_JOINTS] = joints
    return qpos
