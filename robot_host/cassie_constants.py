"""MuJoCo names and index layout of the Cassie model (``cassie_model.build_cassie_spec``).

Cassie is a floating pelvis with two legs of seven bodies in a chain plus two closing rods:

| link | joint | kind | actuated | measured on Cassie |
|---|---|---|---|---|
| hip_roll | hip_roll | hinge | motor, 25:1 | motor encoder |
| hip_yaw | hip_yaw | hinge | motor, 25:1 | motor encoder |
| hip_pitch | hip_pitch | hinge | motor, 16:1 | motor encoder |
| achilles_rod | achilles_rod | ball (3 dof) | - | - |
| knee | knee | hinge | motor, 16:1 | motor encoder |
| shin | shin | hinge, spring 1500 N m/rad | - | joint encoder (``shinJoint``) |
| tarsus | tarsus | hinge | - | joint encoder (``tarsusJoint``) |
| heel_spring | heel_spring | hinge, spring 1250 N m/rad | - | - |
| foot_crank | foot_crank | hinge | - | - |
| plantar_rod | plantar_rod | hinge | - | - |
| foot | foot | hinge | motor, 50:1 | motor and joint encoder (``footJoint``) |

Two ``connect`` equalities per leg close the four-bar chains: the achilles rod's end to the heel
spring (hip pitch -> knee/shin -> tarsus) and the plantar rod's end to the foot (foot crank ->
foot).  The knee-spring body is rigidly fixed to the knee (no joint).

qpos layout (35): [0:3] pelvis position (world), [3:7] pelvis quaternion (w, x, y, z), then 14 per
leg, left then right: hip roll, hip yaw, hip pitch, achilles rod quaternion (4), knee, shin,
tarsus, heel spring, foot crank, plantar rod, foot.  qvel layout (32): [0:3] pelvis linear
velocity (world), [3:6] angular velocity (pelvis frame), then 13 per leg (the ball has 3 dof).

Actuators (10) follow ``cassie_user_in_t.torque``: left then right, (hip roll, hip yaw, hip pitch,
knee, foot); ``ctrl`` is the motor torque in N m before the gear.
"""

from __future__ import annotations

PREFIX = "robot/"
LEG_SIDES = ("left", "right")
LEFT, RIGHT = 0, 1

# -- bodies ------------------------------------------------------------------------------------
PELVIS_BODY = "robot/pelvis"
LEG_LINKS = ("hip_roll", "hip_yaw", "hip_pitch", "achilles_rod", "knee", "knee_spring", "shin",
             "tarsus", "heel_spring", "foot_crank", "plantar_rod", "foot")


def leg_body(side: str, link: str) -> str:
    """Body name of ``link`` (one of LEG_LINKS) on leg ``side``."""
    if side not in LEG_SIDES or link not in LEG_LINKS:
        raise ValueError(f"unknown Cassie leg body {side!r}/{link!r}")
    return f"{PREFIX}{side}_{link}"


# -- joints --------------------------------------------------------------------------------------
FREE_JOINT = "robot/root"
LEG_JOINT_KINDS = ("hip_roll", "hip_yaw", "hip_pitch", "achilles_rod", "knee", "shin", "tarsus",
                   "heel_spring", "foot_crank", "plantar_rod", "foot")
LEG_JOINTS = {side: tuple(f"{PREFIX}{side}_{kind}" for kind in LEG_JOINT_KINDS)
              for side in LEG_SIDES}
SPRING_KINDS = ("shin", "heel_spring")

NQ, NV, NU = 35, 32, 10
NQ_LEG, NV_LEG = 14, 13
QPOS_PELVIS_POS = slice(0, 3)
QPOS_PELVIS_QUAT = slice(3, 7)
QVEL_PELVIS_LIN = slice(0, 3)
QVEL_PELVIS_ANG = slice(3, 6)
QPOS_LEG = (slice(7, 7 + NQ_LEG), slice(7 + NQ_LEG, 7 + 2 * NQ_LEG))
QVEL_LEG = (slice(6, 6 + NV_LEG), slice(6 + NV_LEG, 6 + 2 * NV_LEG))

# qpos / qvel offsets of each joint inside one leg's block
_QPOS_WIDTH = {"achilles_rod": 4}
_QVEL_WIDTH = {"achilles_rod": 3}


def _offsets(widths: dict[str, int]) -> dict[str, int]:
    out, k = {}, 0
    for kind in LEG_JOINT_KINDS:
        out[kind] = k
        k += widths.get(kind, 1)
    return out


QPOS_IN_LEG = _offsets(_QPOS_WIDTH)     # e.g. QPOS_IN_LEG["knee"] == 7
QVEL_IN_LEG = _offsets(_QVEL_WIDTH)     # e.g. QVEL_IN_LEG["knee"] == 6


def qpos_index(side: str, kind: str) -> int:
    """Index in qpos of hinge ``kind`` (or the first quaternion element of the achilles rod)."""
    return QPOS_LEG[LEG_SIDES.index(side)].start + QPOS_IN_LEG[kind]


def qvel_index(side: str, kind: str) -> int:
    return QVEL_LEG[LEG_SIDES.index(side)].start + QVEL_IN_LEG[kind]


# -- motors (cassie_user_in_t.torque order) -----------------------------------------------------
MOTOR_KINDS = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "foot")
MOTOR_JOINTS = tuple(f"{PREFIX}{side}_{kind}" for side in LEG_SIDES for kind in MOTOR_KINDS)
ACTUATOR_NAMES = tuple(f"{PREFIX}motor_{side}_{kind}" for side in LEG_SIDES for kind in MOTOR_KINDS)
HIP_ROLL, HIP_YAW, HIP_PITCH, KNEE, FOOT = range(5)   # index of a motor inside one leg

# -- equalities, geometries, sites ----------------------------------------------------------------
EQUALITY_NAMES = tuple(f"{PREFIX}{side}_{rod}" for side in LEG_SIDES
                       for rod in ("plantar_rod", "achilles_rod"))
ROBOT_GEOM_GROUP = 2
FOOT_GEOMS = ("robot/left_foot", "robot/right_foot")
IMU_SITE = "robot/imu"
TOE_SITES = ("robot/left_toe", "robot/right_toe")
HEEL_SITES = ("robot/left_heel", "robot/right_heel")

# -- sensors: Cassie's encoders and IMU (positions block, then velocities block) ----------------
SENSOR_MOTOR_POS = tuple(f"{PREFIX}{side}_{kind}_motor_pos" for side in LEG_SIDES
                         for kind in MOTOR_KINDS)
ENCODER_KINDS = ("shin", "tarsus", "foot")   # cassie_leg_out_t shinJoint, tarsusJoint, footJoint
SENSOR_JOINT_POS = tuple(f"{PREFIX}{side}_{kind}_joint_pos" for side in LEG_SIDES
                         for kind in ENCODER_KINDS)
SENSOR_MOTOR_VEL = tuple(n.replace("_pos", "_vel") for n in SENSOR_MOTOR_POS)
SENSOR_JOINT_VEL = tuple(n.replace("_pos", "_vel") for n in SENSOR_JOINT_POS)
SENSOR_IMU_QUAT = "robot/imu_quat"
SENSOR_IMU_GYRO = "robot/imu_gyro"
SENSOR_IMU_ACCEL = "robot/imu_accel"
SENSOR_IMU_MAG = "robot/imu_mag"
