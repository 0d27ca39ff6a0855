"""MuJoCo names and index layout of the hcnav biped (one place, no bare qpos[7:] elsewhere).

The biped (``biped_model.build_biped_spec``) is a floating pelvis with two four-joint legs.
Joint order inside each leg, from the pelvis outwards (Cassie's motor order q1..q4):

| index in leg | joint | axis (child frame) | positive motion |
|---|---|---|---|
| 0 | hip roll  (q1) | x | leg swings toward the robot's left (+y) |
| 1 | hip yaw   (q2) | z | leg (toe) turns toward the left |
| 2 | hip pitch (q3) | y | leg swings backward (foot toward -x) |
| 3 | knee      (q4) | y | shin swings backward relative to the thigh (knee bends forward) |

qpos layout: [0:3] pelvis position (world), [3:7] pelvis quaternion (w, x, y, z), then the
left leg's 4 joints, then the right leg's 4 joints.  qvel layout: [0:3] pelvis linear velocity
(world), [3:6] pelvis angular velocity (pelvis frame), then the 8 leg joint rates.  Actuators and
joint sensors follow the same left-then-right, roll-yaw-pitch-knee order.

Geometry names: robot geometries are ``robot/...`` in geom group 2, the sensor head is
``robot/sensor_head``, the feet are ``robot/left_foot`` and ``robot/right_foot``.

Sites and their axes:
- ``robot/imu``: at the pelvis origin, pelvis axes (x forward, y left, z up).
- ``robot/depth_camera``: on the front face of the sensor head, optical frame: x right, y down,
  z forward (the viewing direction), pitched down by ``DEPTH_CAMERA_TILT_RAD`` from horizontal.
- ``robot/tracking_camera``: on the front face of the sensor head above the depth camera,
  pelvis axes (x forward, y left, z up); the odometry it produces is the pose of this site.
- ``robot/left_foot_site`` / ``robot/right_foot_site``: centres of the sphere feet.
"""

from __future__ import annotations

import math

# -- bodies -------------------------------------------------------------------------------------
PELVIS_BODY = "robot/pelvis"
SENSOR_HEAD_BODY = "robot/sensor_head"
LEG_SIDES = ("left", "right")
LEG_LINKS = ("hip_roll", "hip_yaw", "thigh", "shin")


def leg_body(side: str, link: str) -> str:
    """Body name of ``link`` (one of LEG_LINKS) on leg ``side`` ('left' or 'right')."""
    if side not in LEG_SIDES or link not in LEG_LINKS:
        raise ValueError(f"unknown leg body {side!r}/{link!r}")
    return f"robot/{side}_{link}"


# -- joints and actuators -----------------------------------------------------------------------
FREE_JOINT = "robot/root"
LEG_JOINT_KINDS = ("hip_roll", "hip_yaw", "hip_pitch", "knee")
LEG_JOINTS = {side: tuple(f"robot/{side}_{kind}" for kind in LEG_JOINT_KINDS) for side in LEG_SIDES}
JOINT_NAMES = LEG_JOINTS["left"] + LEG_JOINTS["right"]
ACTUATOR_NAMES = tuple(name.replace("robot/", "robot/motor_") for name in JOINT_NAMES)
N_LEG_JOINTS = 4
N_JOINTS = 2 * N_LEG_JOINTS

# Index of each joint kind inside one leg.
HIP_ROLL, HIP_YAW, HIP_PITCH, KNEE = range(4)
LEFT, RIGHT = 0, 1

# -- qpos / qvel slices -------------------------------------------------------------------------
QPOS_PELVIS_POS = slice(0, 3)
QPOS_PELVIS_QUAT = slice(3, 7)
QPOS_JOINTS = slice(7, 7 + N_JOINTS)
QVEL_PELVIS_LIN = slice(0, 3)
QVEL_PELVIS_ANG = slice(3, 6)
QVEL_JOINTS = slice(6, 6 + N_JOINTS)
LEG_SLICES = (slice(0, N_LEG_JOINTS), slice(N_LEG_JOINTS, N_JOINTS))  # into an 8-vector

# -- geometries and sites -----------------------------------------------------------------------
ROBOT_GEOM_PREFIX = "robot/"
GROUND_GEOM_PREFIX = "ground"
WORLD_GEOM_PREFIX = "world/"
ROBOT_GEOM_GROUP = 2
SENSOR_HEAD_GEOM = "robot/sensor_head"
PELVIS_GEOM = "robot/pelvis"
FOOT_GEOMS = ("robot/left_foot", "robot/right_foot")
IMU_SITE = "robot/imu"
DEPTH_CAMERA_SITE = "robot/depth_camera"
TRACKING_CAMERA_SITE = "robot/tracking_camera"
FOOT_SITES = ("robot/left_foot_site", "robot/right_foot_site")
DEPTH_CAMERA_TILT_RAD = math.radians(20.0)  # low enough to see ceilings ahead before walking under them

# -- sensors ------------------------------------------------------------------------------------
SENSOR_IMU_QUAT = "robot/imu_quat"
SENSOR_IMU_GYRO = "robot/imu_gyro"
SENSOR_IMU_ACCEL = "robot/imu_accel"
SENSOR_JOINT_POS = tuple(name.replace("robot/", "robot/pos_") for name in JOINT_NAMES)
SENSOR_JOINT_VEL = tuple(name.replace("robot/", "robot/vel_") for name in JOINT_NAMES)
