"""Agility Cassie written with ``mujoco.MjSpec`` from its published parameters (docs/cassie.md).

The numbers below are Cassie's published link parameters (Agility Robotics' model as distributed
with the Dynamic Robotics Laboratory's cassie-mujoco-sim and MuJoCo Menagerie's agility_cassie):
link frames, masses, centres of mass and full inertia tensors, joint ranges, reflected rotor
inertias (armature), spring stiffness and damping, the four-bar anchor points and the motor gear
ratios and torque limits.  They are given once, for the left leg; the right leg is its mirror image
in the pelvis' x-z plane (``_mirror``).  Collision geometry is primitives only (capsules and an
ellipsoid); there are no meshes.

| quantity | value | source |
|---|---|---|
| total mass | 33.31 kg | sum of the link masses below |
| timestep | 0.5 ms | Cassie's 2 kHz low-level loop |
| shin (knee) spring | 1500 N m/rad, 0.1 N m s/rad, +-20 deg | published |
| heel spring | 1250 N m/rad | published |
| motors | 4.5 / 4.5 / 12.2 / 12.2 / 0.9 N m, gear 25 / 25 / 16 / 16 / 50 | roll/yaw/pitch/knee/foot |
| no-load speed | 2900 / 2900 / 1300 / 1300 / 5500 rpm at the motor | published |

Angles in the tables are degrees, as published; the spec is built in radians.  The spec contains
no ground (``simworld.worlds.add_world`` or a test adds one).  Collision filtering: the pelvis and
hips (contype 2, conaffinity 1) touch only the world; the left leg (contype 4, conaffinity 1|8) and
the right leg (contype 8, conaffinity 1|4) touch the world and each other, never themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from robot_host import biped_constants as bc
from robot_host import cassie_constants as cc
from simworld.cameras import optical_rotation

Vec3 = tuple[float, float, float]
TIMESTEP_S = 0.0005
SOLREF = (0.005, 1.0)          # contact and equality time constant, damping ratio (published)
ROBOT_RGBA = (0.35, 0.38, 0.45, 1.0)


@dataclass(frozen=True)
class JointParams:
    kind: str = "hinge"                          # "hinge" (about the body's z axis) or "ball"
    range_deg: tuple[float, float] | None = None  # None: unlimited
    ref_deg: float = 0.0                         # joint angle of the body frame as given
    stiffness_nm_per_rad: float = 0.0
    damping_nms_per_rad: float = 0.0
    armature_kgm2: float = 0.0


@dataclass(frozen=True)
class Capsule:
    radius_m: float
    from_m: Vec3
    to_m: Vec3


@dataclass(frozen=True)
class LinkParams:
    """One rigid link of the left leg, in its parent's frame."""

    link: str                     # cassie_constants.LEG_LINKS
    parent: str                   # a LEG_LINKS name or "pelvis"
    pos_m: Vec3                   # body origin in the parent frame
    xyaxes: tuple[float, ...] | None   # body x and y axes in the parent frame (None: parent's)
    com_m: Vec3
    mass_kg: float
    inertia: tuple[float, ...]    # full inertia at the COM: ixx iyy izz ixy ixz iyz (kg m^2)
    joint: JointParams | None = None
    mirror_axis: int = 2          # axis of this body's frame that the left/right mirror flips
    collision: tuple[Capsule, ...] = ()
    right_com_m: Vec3 | None = None   # the published right-leg COM where it is not the mirror


J = JointParams
PELVIS_COM_M = (0.05066, 0.000346, 0.02841)
PELVIS_MASS_KG = 10.33
PELVIS_INERTIA = (0.085821, 0.049222, 0.08626, 1.276e-05, -0.00016022, -0.000414)
PELVIS_ELLIPSOID = ((0.15, 0.12, 0.13), (0.03, 0.0, 0.03))     # semi-axes, centre
PELVIS_SIDE_CAPSULE = Capsule(0.095, (-0.04, 0.14, 0.01), (0.02, 0.14, 0.01))   # left; mirrored
IMU_POS_M = (0.03155, 0.0, -0.07996)
# The simulated cameras on a bracket at the front of the pelvis (not Cassie's published model: the
# paper's robot carries its cameras there): depth camera optical frame pitched down by the biped's
# DEPTH_CAMERA_TILT_RAD, tracking camera in the pelvis axes above it. Massless sites.
DEPTH_CAMERA_POS_M = (0.17, 0.0, 0.08)
TRACKING_CAMERA_POS_M = (0.17, 0.0, 0.12)

LEFT_LEG = (
    LinkParams("hip_roll", "pelvis", (0.021, 0.135, 0.0), (0, 0, -1, 0, 1, 0),
               (-0.01793, 0.0001, -0.04428), 1.82,
               (0.003431, 0.003793, 0.002135, -6.65e-07, -0.00084, 3.99e-06),
               J(range_deg=(-15.0, 22.5), damping_nms_per_rad=1.0, armature_kgm2=0.038125),
               mirror_axis=1, right_com_m=(-0.01793, 0.0001, -0.04428)),
    LinkParams("hip_yaw", "hip_roll", (0.0, 0.0, -0.07), (0, 0, 1, 0, 1, 0),
               (0.0, -1e-05, -0.034277), 1.171,
               (0.002443, 0.002803, 0.000842, -4e-08, 2.462e-07, -2.71e-08),
               J(range_deg=(-22.5, 22.5), damping_nms_per_rad=1.0, armature_kgm2=0.038125),
               mirror_axis=1),
    LinkParams("hip_pitch", "hip_yaw", (0.0, 0.0, -0.09), (0, 0, -1, 1, 0, 0),
               (0.05946, 5e-05, -0.03581), 5.52,
               (0.010898, 0.029714, 0.030257, -0.0002669, -5.721e-05, 9.17e-06),
               J(range_deg=(-50.0, 80.0), damping_nms_per_rad=1.0, armature_kgm2=0.09344),
               collision=(Capsule(0.08, (0.0, 0.0, -0.05), (0.12, 0.0, -0.05)),)),
    LinkParams("achilles_rod", "hip_pitch", (0.0, 0.0, 0.045),
               (0.7922, -0.60599, -0.072096, 0.60349, 0.79547, -0.054922),
               (0.24719, 0.0, 0.0), 0.1567,
               (3.754e-06, 0.004487, 0.004488, -3.74e-08, -1.61e-08, 0.0),
               J(kind="ball", damping_nms_per_rad=0.01)),
    LinkParams("knee", "hip_pitch", (0.12, 0.0, 0.0045),
               (0.70711, -0.70711, 0, 0.70711, 0.70711, 0),
               (0.023, 0.03207, -0.002181), 0.7578,
               (0.001376, 0.0010335, 0.0021637, -0.00039744, -4.085e-05, -5.374e-05),
               J(range_deg=(-164.0, -37.0), ref_deg=-45.0, damping_nms_per_rad=1.0,
                 armature_kgm2=0.09344)),
    LinkParams("knee_spring", "knee", (0.06068, 0.08241, 0.0), None,
               (0.0836, 0.0034, 0.0), 0.186,
               (5.215e-05, 0.00041205, 0.0003669, 6.87e-06, 0.0, 0.0)),
    LinkParams("shin", "knee", (0.06068, 0.04741, 0.0), None,
               (0.18338, 0.001169, 0.0002123), 0.577,
               (0.00035939, 0.014728, 0.014707, -0.00020981, 2.266e-05, -1.2e-07),
               J(range_deg=(-20.0, 20.0), stiffness_nm_per_rad=1500.0, damping_nms_per_rad=0.1),
               collision=(Capsule(0.04, (-0.06, 0.0, 0.0), (0.17, -0.01, 0.0)),
                          Capsule(0.027, (0.17, -0.023, 0.0), (0.38, 0.0, 0.0)),
                          Capsule(0.025, (-0.045, 0.045, 0.0), (0.43476, 0.0, 0.0)))),
    LinkParams("tarsus", "shin", (0.43476, 0.02, 0.0), (0.52992, 0.84805, 0, -0.84805, 0.52992, 0),
               (0.11046, -0.03058, -0.00131), 0.782,
               (0.00039238, 0.013595, 0.013674, 0.00023651, -4.987e-05, -4.82e-06),
               J(range_deg=(50.0, 170.0), ref_deg=58.0, damping_nms_per_rad=0.1),
               collision=(Capsule(0.028, (0.01, -0.03059, 0.00092), (0.23, -0.04, 0.0)),
                          Capsule(0.033, (0.04, -0.07, 0.00092), (0.208, -0.04, 0.0)),
                          Capsule(0.02, (0.208, -0.04, 0.0), (0.43, -0.04, 0.0)))),
    LinkParams("heel_spring", "tarsus", (-0.01269, -0.03059, 0.00092),
               (-0.91211, 0.40829, 0.036948, -0.40992, -0.90952, -0.068841),
               (0.081, 0.0022, 0.0), 0.126,
               (2.959e-05, 0.00022231, 0.0002007, 7.15e-06, -6e-07, 1e-07),
               J(stiffness_nm_per_rad=1250.0)),
    LinkParams("foot_crank", "tarsus", (0.058, -0.034, 0.02275), None,
               (0.00493, 2e-05, -0.00215), 0.1261,
               (2.6941e-05, 4.9621e-05, 6.3362e-05, -2.1e-09, -3.9623e-06, -1.09e-08),
               J(range_deg=(-140.0, -30.0), damping_nms_per_rad=1.0)),
    LinkParams("plantar_rod", "foot_crank", (0.055, 0.0, -0.00791), None,
               (0.17792, 0.0, 0.0), 0.1186,
               (2.779e-06, 0.001774, 0.001775, -2.34e-08, -8.1e-09, 0.0),
               J()),
    LinkParams("foot", "tarsus", (0.408, -0.04, 0.0), None,
               (0.00474, 0.02748, -0.00014), 0.1498,
               (0.00017388, 0.00016793, 0.00033261, 0.00011814, 1.36e-06, -4e-07),
               J(range_deg=(-140.0, -30.0), damping_nms_per_rad=1.0, armature_kgm2=0.01225),
               collision=(Capsule(0.02, (-0.052821, 0.092622, 0.0), (0.069746, -0.010224, 0.0)),)),
)
FOOT_TOE_M = (-0.052821, 0.092622, 0.0)     # ends of the foot capsule in the foot frame
FOOT_HEEL_M = (0.069746, -0.010224, 0.0)

# (body1, body2, anchor in body1's frame): the rod ends that close the four-bar chains
CONNECTS = (("plantar_rod", "foot", (0.35012, 0.0, 0.0)),
            ("achilles_rod", "heel_spring", (0.5012, 0.0, 0.0)))


@dataclass(frozen=True)
class MotorParams:
    kind: str
    gear: float
    torque_limit_nm: float      # at the motor, before the gear
    no_load_rpm: float


MOTORS = (MotorParams("hip_roll", 25.0, 4.5, 2900.0), MotorParams("hip_yaw", 25.0, 4.5, 2900.0),
          MotorParams("hip_pitch", 16.0, 12.2, 1300.0), MotorParams("knee", 16.0, 12.2, 1300.0),
          MotorParams("foot", 50.0, 0.9, 5500.0))

# A published standing pose (pelvis 1.006 m above flat ground, rods closed): qpos, left then right.
HOME_QPOS = (0.0, 0.0, 1.0059301, 1.0, 0.0, 0.0, 0.0,
             0.00449956, 0.0, 0.497301, 0.97861, -0.0164104, 0.0177766, -0.204298, -1.1997, 0.0,
             1.42671, -2.25907e-06, -1.52439, 1.50645, -1.59681,
             -0.00449956, 0.0, 0.497301, 0.97874, 0.0038687, -0.0151572, -0.204509, -1.1997, 0.0,
             1.42671, 0.0, -1.52439, 1.50645, -1.59681)


def total_mass_kg() -> float:
    return PELVIS_MASS_KG + 2 * sum(link.mass_kg for link in LEFT_LEG)


# -- mirror ------------------------------------------------------------------------------------
def _flip(v, axis: int) -> tuple[float, ...]:
    return tuple(-x if i == axis else x for i, x in enumerate(v))


def _flip_inertia(inertia, axis: int) -> tuple[float, ...]:
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    products = {0: (-ixy, -ixz, iyz), 1: (-ixy, ixz, -iyz), 2: (ixy, -ixz, -iyz)}[axis]
    return (ixx, iyy, izz, *products)


def _mirror(link: LinkParams, parent_axis: int) -> LinkParams:
    """The right leg's link: reflect the parent frame (``parent_axis``) and the body frame.

    A frame R maps to M_parent R M_body: the body's x and y axes are reflected in the parent's
    mirror axis (and the body's own mirror axis reverses); positions and COM flip one coordinate,
    inertia products involving it change sign,
    and a hinge about z turns the other way unless z is the mirror axis.
    """
    xyaxes = None
    if link.xyaxes is not None:
        x_axis, y_axis = _flip(link.xyaxes[:3], parent_axis), _flip(link.xyaxes[3:], parent_axis)
        if link.mirror_axis == 1:    # column k of M_parent R M_body: the body's y axis reverses
            y_axis = tuple(-v for v in y_axis)
        xyaxes = x_axis + y_axis
    joint = link.joint
    if joint is not None and joint.kind == "hinge" and link.mirror_axis != 2:
        rng = None if joint.range_deg is None else (-joint.range_deg[1], -joint.range_deg[0])
        joint = replace(joint, range_deg=rng, ref_deg=-joint.ref_deg)
    com = link.right_com_m if link.right_com_m is not None else _flip(link.com_m, link.mirror_axis)
    return replace(link, pos_m=_flip(link.pos_m, parent_axis), xyaxes=xyaxes, com_m=com,
                   inertia=_flip_inertia(link.inertia, link.mirror_axis), joint=joint,
                   collision=tuple(Capsule(c.radius_m, _flip(c.from_m, link.mirror_axis),
                                           _flip(c.to_m, link.mirror_axis))
                                   for c in link.collision))


def leg_links(side: str) -> tuple[LinkParams, ...]:
    """The links of leg ``side`` in tree order, in their parents' frames."""
    if side == "left":
        return LEFT_LEG
    if side != "right":
        raise ValueError(f"unknown leg side {side!r}")
    axes = {"pelvis": 1, **{link.link: link.mirror_axis for link in LEFT_LEG}}
    return tuple(_mirror(link, axes[link.parent]) for link in LEFT_LEG)


def _xyaxes_quat(xyaxes) -> np.ndarray:
    x = np.asarray(xyaxes[:3], float)
    y = np.asarray(xyaxes[3:], float)
    x = x / np.linalg.norm(x)
    y = y - x * (x @ y)
    y = y / np.linalg.norm(y)
    mat = np.column_stack([x, y, np.cross(x, y)])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.reshape(-1))
    return quat


# -- spec --------------------------------------------------------------------------------------
def _collision_bits(side: str | None) -> tuple[int, int]:
    if side is None:
        return 2, 1
    return (4, 1 | 8) if side == "left" else (8, 1 | 4)


def _add_link(parent: mujoco.MjsBody, side: str, link: LinkParams) -> mujoco.MjsBody:
    body = parent.add_body(name=cc.leg_body(side, link.link), pos=link.pos_m)
    if link.xyaxes is not None:
        body.quat = _xyaxes_quat(link.xyaxes)
    body.explicitinertial = True
    body.mass = link.mass_kg
    body.ipos = link.com_m
    body.fullinertia = link.inertia
    j = link.joint
    if j is not None:
        name = f"{cc.PREFIX}{side}_{link.link}"
        if j.kind == "ball":
            joint = body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_BALL)
        else:
            joint = body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=(0, 0, 1),
                                   ref=math.radians(j.ref_deg))
            if j.range_deg is not None:
                joint.range = tuple(math.radians(a) for a in j.range_deg)
                joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            else:
                joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            joint.stiffness = (j.stiffness_nm_per_rad, 0.0, 0.0)   # linear spring
        joint.damping = (j.damping_nms_per_rad, 0.0, 0.0)
        joint.armature = j.armature_kgm2
    contype, conaffinity = _collision_bits(side if link.link not in ("hip_pitch",) else None)
    for i, cap in enumerate(link.collision):
        geom_name = (cc.FOOT_GEOMS[cc.LEG_SIDES.index(side)] if link.link == "foot"
                     else f"{cc.PREFIX}{side}_{link.link}_{i}")
        geom = body.add_geom(name=geom_name, type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                             fromto=(*cap.from_m, *cap.to_m), size=(cap.radius_m, 0, 0),
                             contype=contype, conaffinity=conaffinity, condim=3, solref=SOLREF,
                             group=cc.ROBOT_GEOM_GROUP, rgba=ROBOT_RGBA)
        if link.link == "foot":
            # the foot's contact takes Cassie's solref, not the mean with the world's default
            # (0.02 s): on the light foot the mixed contact let it sink 2-3 cm into the ground
            geom.priority = 1
    if link.link == "foot":
        k = cc.LEG_SIDES.index(side)
        toe, heel = FOOT_TOE_M, FOOT_HEEL_M
        if side == "right":
            toe, heel = _flip(toe, link.mirror_axis), _flip(heel, link.mirror_axis)
        body.add_site(name=cc.TOE_SITES[k], pos=toe, size=(0.005, 0, 0), group=cc.ROBOT_GEOM_GROUP)
        body.add_site(name=cc.HEEL_SITES[k], pos=heel, size=(0.005, 0, 0),
                      group=cc.ROBOT_GEOM_GROUP)
    return body


def build_cassie_spec(timestep_s: float = TIMESTEP_S) -> mujoco.MjSpec:
    """A fresh MjSpec of Cassie (no ground), standing pose ``HOME_QPOS`` as keyframe ``home``."""
    if not (math.isfinite(timestep_s) and 0 < timestep_s <= 0.002):
        raise ValueError(f"timestep_s must be in (0, 2 ms], got {timestep_s!r}")
    spec = mujoco.MjSpec()
    spec.modelname = "hcnav_cassie"
    spec.compiler.degree = False
    spec.option.timestep = timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC

    pelvis = spec.worldbody.add_body(name=cc.PELVIS_BODY, pos=HOME_QPOS[:3])
    pelvis.explicitinertial = True
    pelvis.mass = PELVIS_MASS_KG
    pelvis.ipos = PELVIS_COM_M
    pelvis.fullinertia = PELVIS_INERTIA
    pelvis.add_freejoint(name=cc.FREE_JOINT)
    contype, conaffinity = _collision_bits(None)
    size, centre = PELVIS_ELLIPSOID
    common = dict(contype=contype, conaffinity=conaffinity, condim=3, solref=SOLREF,
                  group=cc.ROBOT_GEOM_GROUP, rgba=ROBOT_RGBA)
    pelvis.add_geom(name=cc.PELVIS_BODY, type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=size,
                    pos=centre, **common)
    for side, axis_sign in (("left", 1), ("right", -1)):
        cap = PELVIS_SIDE_CAPSULE
        a, b = cap.from_m, cap.to_m
        if axis_sign < 0:
            a, b = _flip(a, 1), _flip(b, 1)
        pelvis.add_geom(name=f"{cc.PREFIX}{side}_hip_cover", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                        fromto=(*a, *b), size=(cap.radius_m, 0, 0), **common)
    pelvis.add_site(name=cc.IMU_SITE, pos=IMU_POS_M, size=(0.01, 0, 0), group=cc.ROBOT_GEOM_GROUP)
    camera_quat = np.zeros(4)
    mujoco.mju_mat2Quat(camera_quat, optical_rotation(0.0, bc.DEPTH_CAMERA_TILT_RAD).reshape(-1))
    pelvis.add_site(name=bc.DEPTH_CAMERA_SITE, pos=DEPTH_CAMERA_POS_M, quat=camera_quat,
                    size=(0.01, 0, 0), group=cc.ROBOT_GEOM_GROUP)
    pelvis.add_site(name=bc.TRACKING_CAMERA_SITE, pos=TRACKING_CAMERA_POS_M, size=(0.01, 0, 0),
                    group=cc.ROBOT_GEOM_GROUP)

    for side in cc.LEG_SIDES:
        bodies = {"pelvis": pelvis}
        for link in leg_links(side):
            bodies[link.link] = _add_link(bodies[link.parent], side, link)
        for body1, body2, anchor in CONNECTS:
            eq = spec.add_equality(name=f"{cc.PREFIX}{side}_{body1}",
                                   type=mujoco.mjtEq.mjEQ_CONNECT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                                   name1=cc.leg_body(side, body1), name2=cc.leg_body(side, body2))
            data = np.zeros(len(eq.data))
            data[:3] = anchor
            eq.data = data
            eq.solref = SOLREF
        for motor in MOTORS:
            act = spec.add_actuator(name=f"{cc.PREFIX}motor_{side}_{motor.kind}",
                                    target=f"{cc.PREFIX}{side}_{motor.kind}",
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_motor()
            act.gear = (motor.gear, 0, 0, 0, 0, 0)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = (-motor.torque_limit_nm, motor.torque_limit_nm)
    _add_sensors(spec)
    spec.add_key(name="home", qpos=list(HOME_QPOS))
    return spec


def _add_sensors(spec: mujoco.MjSpec) -> None:
    s = mujoco.mjtSensor
    obj = mujoco.mjtObj
    act, joint, site = obj.mjOBJ_ACTUATOR, obj.mjOBJ_JOINT, obj.mjOBJ_SITE
    encoder_joints = tuple(f"{cc.PREFIX}{side}_{kind}" for side in cc.LEG_SIDES
                           for kind in cc.ENCODER_KINDS)
    for name, target in zip(cc.SENSOR_MOTOR_POS, cc.ACTUATOR_NAMES):
        spec.add_sensor(name=name, type=s.mjSENS_ACTUATORPOS, objtype=act, objname=target)
    for name, target in zip(cc.SENSOR_JOINT_POS, encoder_joints):
        spec.add_sensor(name=name, type=s.mjSENS_JOINTPOS, objtype=joint, objname=target)
    for name, target in zip(cc.SENSOR_MOTOR_VEL, cc.ACTUATOR_NAMES):
        spec.add_sensor(name=name, type=s.mjSENS_ACTUATORVEL, objtype=act, objname=target)
    for name, target in zip(cc.SENSOR_JOINT_VEL, encoder_joints):
        spec.add_sensor(name=name, type=s.mjSENS_JOINTVEL, objtype=joint, objname=target)
    for name, kind in ((cc.SENSOR_IMU_QUAT, s.mjSENS_FRAMEQUAT),
                       (cc.SENSOR_IMU_GYRO, s.mjSENS_GYRO),
                       (cc.SENSOR_IMU_ACCEL, s.mjSENS_ACCELEROMETER),
                       (cc.SENSOR_IMU_MAG, s.mjSENS_MAGNETOMETER)):
        spec.add_sensor(name=name, type=kind, objtype=site, objname=cc.IMU_SITE)
