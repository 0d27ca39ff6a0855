"""Cassie's state estimator from its own sensors only (docs/cassie.md).

Inputs are a Cassie ``SensorReading`` (``cassie_backend``): the VectorNav's orientation, gyro and
accelerometer, the 10 motor encoders and the shin, tarsus and foot joint encoders. The method is
the biped's (``estimator.py``) on Cassie's kinematics (``cassie_kinematics``):

- R (world <- pelvis) from the IMU orientation; roll, pitch, yaw are its Z-Y-X angles; the heading
  frame is the world turned by the yaw.
- With the stance foot's contact point p_s (pelvis frame, spring deflection included) fixed on the
  ground, the pelvis relative to it is r = -R p_s and its velocity v_kin = -R (omega x p_s + dp_s),
  dp_s the point's velocity from the measured joint rates. In double support (``stance_leg`` BOTH)
  the two feet are averaged.
- Walking height q_z = -(R p_s)_z + rho (rho: the foot capsule's radius), the pelvis origin above
  the ground under the stance foot.
- Ground gradient g (world axes) from the stance sole: a loaded stance foot (shin spring torque
  at least ``slope_load_n_m``) lies along the ground, so its heel-to-toe direction d (world)
  rises by the ground's slope along it, d_z / |d_xy| = g . u with u = d_xy / |d_xy|; each such
  tick takes one normalised-LMS step g += k (d_z / |d_xy| - g . u) u, k = dt /
  ``slope_time_constant_s``, |g| at most ``max_slope``. A capsule sole is a line and shows only
  the slope along the foot; across the feet, each support switch (both feet down) takes one such
  step on the rise between them, p_new - p_old in world axes, with the gain
  ``switch_slope_gain`` (without it g kept across the feet what turns of the heading had shown:
  a 5 deg phantom cross slope for as long as Cassie stood on the slopes scenario's plateau,
  docs/cassie.md).
- Velocity: complementary filter v <- v + (R a - g) dt, v <- v + (dt / tau_v)(v_kin - v) (the
  accelerometer at the IMU, 9 cm from the pelvis origin; the lever arm's terms are left out).
- The centre of mass relative to the pelvis comes from the model posed by the encoders.
- Leg load: each shin spring's torque 1500 N m/rad times its deflection, a contact signal.

| symbol | meaning | unit |
|---|---|---|
| R | pelvis orientation, world <- pelvis | - |
| omega | gyro, pelvis frame | rad/s |
| p_s | stance foot contact point relative to the pelvis origin, pelvis frame | m |
| v | pelvis velocity, world axes | m/s |
| q_z | walking height | m |
| tau_v | ``velocity_time_constant_s`` | s |

With ``implementation`` "compiled" (the default) the update is one numba call
(``robot_host/compiled/cassie_kernels.py`` ``estimate``); this module's arithmetic is its reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from robot_host import cassie_constants as cc
from robot_host.backend import SensorReading
from robot_host.cassie_kinematics import FOOT_RADIUS_M, CassieKinematics, LegState
from robot_host.estimator import GRAVITY_MPS2, quat_to_rot

BOTH = 2   # stance_leg value for double support
SHIN_SPRING_NM_PER_RAD = 1500.0


@dataclass(frozen=True)
class CassieEstimatorConfig:
    velocity_time_constant_s: float = 0.03
    slope_time_constant_s: float = 0.1
    # at a support switch both feet are down: the normalised-LMS gain of their height difference
    switch_slope_gain: float = 0.3
    slope_load_n_m: float = 100.0
    max_slope: float = 0.35

    def __post_init__(self) -> None:
        for name in ("velocity_time_constant_s", "slope_time_constant_s", "slope_load_n_m"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not 0.0 <= self.switch_slope_gain <= 1.0:
            raise ValueError(f"switch_slope_gain must be in [0, 1], got {self.switch_slope_gain!r}")
        if not 0.0 <= self.max_slope < 1.0:
            raise ValueError(f"max_slope must be in [0, 1), got {self.max_slope!r}")


class CassieState(NamedTuple):
    """What the Cassie controller knows at one tick (heading frame unless noted)."""

    stamp_s: float
    rot: np.ndarray                 # (3, 3) world <- pelvis
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gyro_radps: np.ndarray          # pelvis frame
    yaw_rate_radps: float           # world z
    stance_leg: int                 # LEFT, RIGHT or BOTH
    pelvis_rel_stance_m: np.ndarray  # (3,)
    com_rel_pelvis_m: np.ndarray    # (3,)
    vel_mps: np.ndarray             # (3,) pelvis velocity
    q_z_m: float
    q_z_rate_mps: float
    feet_rel_pelvis_m: tuple[np.ndarray, np.ndarray]   # contact points
    legs: tuple[LegState, LegState]  # pelvis-frame kinematics
    leg_load_n_m: tuple[float, float]   # shin spring torque, positive when loaded
    ground_slope: tuple[float, float]   # dz/dx, dz/dy of the ground, heading frame


def _unit_quat(reading: SensorReading) -> np.ndarray:
    """The reading's IMU orientation normalised; ValueError unless it is close to a unit quaternion."""
    q = reading.imu_quat_wxyz
    n = math.sqrt(float(q @ q))
    if not (n > 0.5 and math.isfinite(n)):
        raise ValueError(f"IMU orientation {q!r} is not a unit quaternion")
    return q / n


def heading_axes(yaw: float, v: np.ndarray) -> np.ndarray:
    """A world-axes vector in the heading frame's axes (the world turned by ``yaw``)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array((c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]))


class CassieEstimator:
    """Call ``update(reading, stance_leg)`` once per tick."""

    def __init__(self, config: CassieEstimatorConfig = CassieEstimatorConfig(),
                 implementation: str | None = None) -> None:
        self.config = config
        # the leg kinematics: compiled (the default) or MuJoCo's (the reference), cassie_kinematics.py
        self.kinematics = CassieKinematics(implementation)
        self._shin = [cc.NU + 3 * side for side in (cc.LEFT, cc.RIGHT)]
        self._kernel = None
        if self.kinematics.implementation == "compiled":
            # the whole update in one numba call (robot_host/compiled/cassie_kernels.py ``estimate``)
            self._kernel = ck = self.kinematics._kernel
            self._ep = np.zeros(ck.EP_SIZE)
            self._ep[ck.EP_TAU_V] = config.velocity_time_constant_s
            self._ep[ck.EP_TAU_S] = config.slope_time_constant_s
            self._ep[ck.EP_SLOPE_LOAD] = config.slope_load_n_m
            self._ep[ck.EP_MAX_SLOPE] = config.max_slope
            self._ep[ck.EP_FOOT_RADIUS] = FOOT_RADIUS_M
            self._ep[ck.EP_SHIN_K] = SHIN_SPRING_NM_PER_RAD
            self._ep[ck.EP_GRAVITY] = GRAVITY_MPS2
            self._ep[ck.EP_K_SWITCH] = config.switch_slope_gain
            self._es = np.zeros(ck.ES_SIZE)
            self._warm_up()
        self.reset()

    def _warm_up(self) -> None:
        """One compiled update on a standing reading, so numba compiles (or loads) ``estimate`` now
        and not in the first control tick; the state it leaves is reset. Its arrays stay in
        ``warm_up_arrays``, for the controller to compile its own kernel on."""
        z = np.zeros(cc.NU + 6)
        self.warm_up_arrays = self.run_kernel(SensorReading(0.0, np.array((1.0, 0.0, 0.0, 0.0)), np.zeros(3),
                                                            np.array((0.0, 0.0, GRAVITY_MPS2)), z, z,
                                                            np.zeros(cc.NU)), BOTH)

    def reset(self) -> None:
        self._vel_world: np.ndarray | None = None
        self._last_stamp_s: float | None = None
        self._slope = (0.0, 0.0)
        self._prev_stance: int | None = None
        if self._kernel is not None:
            self._es[:] = 0.0
            self._es[self._kernel.ES_LAST_STAMP] = math.nan

    def _sole_slope_step(self, sole_world: np.ndarray, dt: float) -> None:
        """One normalised-LMS step of the ground gradient on a loaded stance sole (module docstring)."""
        cfg = self.config
        if math.hypot(float(sole_world[0]), float(sole_world[1])) < 0.5:
            return
        self._slope_step(sole_world, min(1.0, dt / cfg.slope_time_constant_s))

    def _slope_step(self, rise_world: np.ndarray, k: float) -> None:
        """g += k (d_z / |d_xy| - g . u) u for a rise d (world) along the ground, u = d_xy / |d_xy|,
        |g| at most ``max_slope``."""
        cfg = self.config
        run = math.hypot(float(rise_world[0]), float(rise_world[1]))
        ux, uy = float(rise_world[0]) / run, float(rise_world[1]) / run
        gx, gy = self._slope
        err = float(rise_world[2]) / run - (gx * ux + gy * uy)
        gx, gy = gx + k * err * ux, gy + k * err * uy
        norm = math.hypot(gx, gy)
        if norm > cfg.max_slope:
            gx, gy = gx * cfg.max_slope / norm, gy * cfg.max_slope / norm
        self._slope = (gx, gy)

    def update(self, reading: SensorReading, stance_leg: int) -> CassieState:
        if stance_leg not in (cc.LEFT, cc.RIGHT, BOTH):
            raise ValueError(f"stance_leg must be 0 (left), 1 (right) or 2 (both), got {stance_leg!r}")
        if self._kernel is not None:
            return self.state_of(self.run_kernel(reading, stance_leg))
        rot = np.array(quat_to_rot(*_unit_quat(reading).tolist())).reshape(3, 3)
        roll = math.atan2(rot[2, 1], rot[2, 2])
        pitch = -math.asin(min(1.0, max(-1.0, rot[2, 0])))
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        gyro = np.asarray(reading.gyro_radps, dtype=float)
        legs = self.kinematics.update(reading.joint_pos_rad, reading.joint_vel_radps,
                                      rot[2] * -GRAVITY_MPS2)
        stance = (cc.LEFT, cc.RIGHT) if stance_leg == BOTH else (stance_leg,)
        p_s = sum(legs[i].foot_m for i in stance) / len(stance)
        dp_s = sum(legs[i].foot_vel_mps for i in stance) / len(stance)
        r_world = -(rot @ p_s)
        v_kin = -(rot @ (np.cross(gyro, p_s) + dp_s))
        dt = 0.0 if self._last_stamp_s is None else reading.stamp_s - self._last_stamp_s
        self._last_stamp_s = reading.stamp_s
        if self._vel_world is None or dt <= 0.0:
            self._vel_world = v_kin
        else:
            acc = rot @ np.asarray(reading.accel_mps2, dtype=float)
            acc[2] -= GRAVITY_MPS2
            pred = self._vel_world + acc * dt
            k = min(1.0, dt / self.config.velocity_time_constant_s)
            self._vel_world = pred + k * (v_kin - pred)
        jp = reading.joint_pos_rad
        loads = tuple(-SHIN_SPRING_NM_PER_RAD * float(jp[i]) for i in self._shin)
        if stance_leg != BOTH and loads[stance_leg] >= self.config.slope_load_n_m and dt > 0.0:
            self._sole_slope_step(rot @ legs[stance_leg].sole_dir, dt)
        prev, self._prev_stance = self._prev_stance, stance_leg
        if stance_leg != BOTH and prev is not None and prev not in (stance_leg, BOTH):
            rise = rot @ (legs[stance_leg].foot_m - legs[prev].foot_m)
            if math.hypot(float(rise[0]), float(rise[1])) >= 0.1:
                self._slope_step(rise, self.config.switch_slope_gain)
        feet = tuple(heading_axes(yaw, rot @ leg.foot_m) for leg in legs)
        v = heading_axes(yaw, self._vel_world)
        return CassieState(
            stamp_s=reading.stamp_s, rot=rot, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw,
            gyro_radps=gyro, yaw_rate_radps=float(rot[2] @ gyro), stance_leg=stance_leg,
            pelvis_rel_stance_m=heading_axes(yaw, r_world),
            com_rel_pelvis_m=heading_axes(yaw, rot @ legs[0].com_m), vel_mps=v,
            q_z_m=float(r_world[2]) + FOOT_RADIUS_M, q_z_rate_mps=float(v[2]),
            feet_rel_pelvis_m=feet, legs=legs, leg_load_n_m=loads,
            ground_slope=tuple(float(g) for g in heading_axes(yaw, np.array((*self._slope, 0.0)))[:2]))

    def run_kernel(self, reading: SensorReading, stance_leg: int) -> tuple:
        """The compiled update without building a ``CassieState``: the tick's arrays (stamp, stance
        leg, gyro, estimate ``e``, legs ``out``, CoM), fresh per tick (``state_of`` builds the state
        from them when someone asks; the 2 kHz path reads ``e`` and ``out`` directly)."""
        ck, kin = self._kernel, self.kinematics
        quat = _unit_quat(reading)
        # contiguous float64 inputs: one compiled signature whatever the reading's arrays are views of
        gyro = np.ascontiguousarray(reading.gyro_radps, dtype=float)
        out, com, e = np.empty((2, ck.O_SIZE)), np.empty(3), np.empty(ck.E_SIZE)
        ck.estimate(float(reading.stamp_s), np.ascontiguousarray(quat, dtype=float), gyro,
                    np.ascontiguousarray(reading.accel_mps2, dtype=float),
                    np.ascontiguousarray(reading.joint_pos_rad, dtype=float),
                    np.ascontiguousarray(reading.joint_vel_radps, dtype=float), int(stance_leg), self._es, self._ep,
                    kin._qpos, kin._qadr_flat, kin._reading_chain, *kin._tree, *kin._scratch, out, com, e)
        return (float(reading.stamp_s), stance_leg, gyro, e, out, com)

    def state_of(self, arrays: tuple) -> CassieState:
        """The ``CassieState`` of one compiled tick's arrays (``run_kernel``)."""
        stamp, stance_leg, gyro, e, out, com = arrays
        ck = self._kernel
        return CassieState(
            stamp_s=stamp, rot=e[ck.E_ROT:ck.E_ROT + 9].reshape(3, 3), roll_rad=float(e[ck.E_ROLL]),
            pitch_rad=float(e[ck.E_PITCH]), yaw_rad=float(e[ck.E_YAW]), gyro_radps=gyro,
            yaw_rate_radps=float(e[ck.E_YAW_RATE]), stance_leg=stance_leg,
            pelvis_rel_stance_m=e[ck.E_PELVIS:ck.E_PELVIS + 3], com_rel_pelvis_m=e[ck.E_COM:ck.E_COM + 3],
            vel_mps=e[ck.E_VEL:ck.E_VEL + 3], q_z_m=float(e[ck.E_QZ]), q_z_rate_mps=float(e[ck.E_QZ_RATE]),
            feet_rel_pelvis_m=(e[ck.E_FEET:ck.E_FEET + 3], e[ck.E_FEET + 3:ck.E_FEET + 6]),
            legs=self.kinematics.leg_states(out, com),
            leg_load_n_m=(float(e[ck.E_LOADS]), float(e[ck.E_LOADS + 1])),
            ground_slope=(float(e[ck.E_SLOPE]), float(e[ck.E_SLOPE + 1])))
