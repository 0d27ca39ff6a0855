"""Cassie in MuJoCo behind the ``Backend`` seam: its sensors as a ``SensorReading``, its motor
drivers, and a standing start pose at a chosen pelvis height (docs/cassie.md).

SensorReading on Cassie (the fields of ``backend.SensorReading``, Cassie's sizes):

| field | shape | unit | meaning |
|---|---|---|---|
| imu_quat_wxyz, gyro_radps, accel_mps2 | (4,), (3,), (3,) | -, rad/s, m/s^2 | the VectorNav at ``robot/imu`` (pelvis axes) |
| joint_pos_rad | (16,) | rad | the 10 motors at the joint side (motor encoder / gear), ``cassie_user_in_t`` order, then shin, tarsus, foot joint encoders, left then right |
| joint_vel_radps | (16,) | rad/s | same order |
| motor_torque_nm | (10,) | N m | the torque each motor applied in the last step, before the gear |

``write_torques`` takes the 10 motor torques before the gear (``cassie_user_in_t.torque``). The
drivers saturate each at the motor's limit and, while motoring, on the DC-motor line
tau_max = 2 tau_peak (1 - |omega_motor| / omega_0) (the biped's driver model, with Cassie's
published peak torques and no-load speeds).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from robot_host import cassie_constants as cc
from robot_host import cassie_model as cm
from robot_host.backend import SensorReading, _sensor_slice
from robot_host.cassie_kinematics import FOOT_RADIUS_M
from robot_host.compiled import load_kernels

STALL_TO_PEAK_TORQUE_RATIO = 2.0
MIN_STANDING_HEIGHT_M, MAX_STANDING_HEIGHT_M = 0.6, 1.03


class CassieBackend:
    """Backend on a MuJoCo model/data pair containing Cassie (and any world).

    ``implementation`` (``robot_host.compiled``): the simulated motor drivers' arithmetic compiled
    (the biped's ``kernels.motor_drivers`` on Cassie's motors, the default) or in Python."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, implementation: str | None = None) -> None:
        self.model, self.data = model, data
        self.n_motors = cc.NU
        act = [model.actuator(n).id for n in cc.ACTUATOR_NAMES]
        if act != list(range(cc.NU)):
            raise ValueError("Cassie's actuators must be the model's first ten, in cassie_user_in_t order")
        self.gear = np.array(model.actuator_gear[:cc.NU, 0])
        self.peak_nm = np.array(model.actuator_ctrlrange[:cc.NU, 1])
        self.no_load_radps = np.array([mp.no_load_rpm * 2 * math.pi / 60.0
                                       for _ in cc.LEG_SIDES for mp in cm.MOTORS])
        self._qvel_idx = np.array([model.jnt_dofadr[model.joint(j).id] for j in cc.MOTOR_JOINTS])
        self.qvel_motor_idx = self._qvel_idx   # qvel index of each motor's joint
        adr = lambda names: np.concatenate([np.arange(_sensor_slice(model, n).start,
                                                      _sensor_slice(model, n).stop) for n in names])
        # joint positions then rates, one gather per tick (motors at the joint side: / gear)
        self._joint_idx = np.concatenate([adr(cc.SENSOR_MOTOR_POS + cc.SENSOR_JOINT_POS),
                                          adr(cc.SENSOR_MOTOR_VEL + cc.SENSOR_JOINT_VEL)])
        self._joint_scale = np.tile(np.concatenate([1.0 / self.gear, np.ones(6)]), 2)
        self._n_joint = cc.NU + 6
        self._kernels = load_kernels(implementation)
        if self._kernels is not None:   # the drivers' constants as the kernel takes them
            self._stall = STALL_TO_PEAK_TORQUE_RATIO * self.peak_nm
            self._inv_no_load = 1.0 / self.no_load_radps
        # the IMU's orientation, rates and acceleration, one gather per tick
        self._imu_idx = adr((cc.SENSOR_IMU_QUAT, cc.SENSOR_IMU_GYRO, cc.SENSOR_IMU_ACCEL))
        self._mag = _sensor_slice(model, cc.SENSOR_IMU_MAG)
        self._sensor_stamp_s = float(data.time)

    def read_sensors(self) -> SensorReading:
        sd = self.data.sensordata
        imu = sd[self._imu_idx]
        joints = sd[self._joint_idx] * self._joint_scale
        n = self._n_joint
        return SensorReading(
            stamp_s=self._sensor_stamp_s, imu_quat_wxyz=imu[0:4], gyro_radps=imu[4:7], accel_mps2=imu[7:10],
            joint_pos_rad=joints[:n], joint_vel_radps=joints[n:], motor_torque_nm=self.data.ctrl[:cc.NU].copy())

    def read_magnetometer(self) -> np.ndarray:
        """The IMU's magnetic field, pelvis axes (MuJoCo's field, in its units)."""
        return self.data.sensordata[self._mag].copy()

    def write_torques(self, tau_nm: np.ndarray) -> None:
        tau = np.asarray(tau_nm, dtype=float)
        # tau . tau is NaN or inf when any torque is (one cheap reduction at 2 kHz)
        if tau.shape != (cc.NU,) or not math.isfinite(float(tau @ tau)):
            raise ValueError(f"torques must be {cc.NU} finite values, got {tau_nm!r}")
        w = self.data.qvel[self._qvel_idx] * self.gear          # motor speed
        if self._kernels is not None:
            self._kernels.motor_drivers(tau, w, self.peak_nm, self._stall, self._inv_no_load, self.data.ctrl[:cc.NU])
            return
        line = STALL_TO_PEAK_TORQUE_RATIO * self.peak_nm * (1.0 - np.abs(w) / self.no_load_radps)
        lim = np.where(tau * w > 0.0, np.clip(line, 0.0, self.peak_nm), self.peak_nm)
        self.data.ctrl[:cc.NU] = np.clip(tau, -lim, lim)

    def step(self) -> None:
        self._sensor_stamp_s = float(self.data.time)
        mujoco.mj_step(self.model, self.data)


def _leg_solve(model: mujoco.MjModel, data: mujoco.MjData, height_m: float) -> None:
    """Set both legs' hip pitch, knee, tarsus (= c - knee) and foot so that the feet are flat
    under the hips' x at ``height_m`` below the pelvis + the foot radius; pelvis at the origin."""
    toe = [model.site(n).id for n in cc.TOE_SITES]
    heel = [model.site(n).id for n in cc.HEEL_SITES]
    home = np.array(cm.HOME_QPOS)
    c = home[cc.qpos_index("left", "tarsus")] + home[cc.qpos_index("left", "knee")]
    for side_i, side in enumerate(cc.LEG_SIDES):
        ip, ik = cc.qpos_index(side, "hip_pitch"), cc.qpos_index(side, "knee")
        it, ifoot = cc.qpos_index(side, "tarsus"), cc.qpos_index(side, "foot")
        target = np.array((0.0, -(height_m - FOOT_RADIUS_M)))   # x, z of the foot point
        for _ in range(30):
            mujoco.mj_kinematics(model, data)
            p = 0.5 * (data.site_xpos[toe[side_i]] + data.site_xpos[heel[side_i]])
            err = target - p[[0, 2]]
            sole = data.site_xpos[toe[side_i]] - data.site_xpos[heel[side_i]]
            # numeric Jacobian of (x, z) over (hip pitch, knee with tarsus coupled)
            jac = np.zeros((2, 2))
            for k, idx in enumerate((ip, ik)):
                saved = data.qpos.copy()
                data.qpos[idx] += 1e-6
                if idx == ik:
                    data.qpos[it] -= 1e-6
                mujoco.mj_kinematics(model, data)
                p2 = 0.5 * (data.site_xpos[toe[side_i]] + data.site_xpos[heel[side_i]])
                jac[:, k] = (p2 - p)[[0, 2]] / 1e-6
                data.qpos[:] = saved
            dq = np.linalg.solve(jac, err)
            data.qpos[ip] += dq[0]
            data.qpos[ik] += dq[1]
            data.qpos[it] = c - data.qpos[ik]
            # flatten the sole: turning the foot by dq moves the sole's z by dq (axis x sole)_z
            axis = data.xaxis[model.joint(f"{cc.PREFIX}{side}_foot").id]
            data.qpos[ifoot] -= sole[2] / float(np.cross(axis, sole)[2])
            if np.abs(err).max() < 1e-7 and abs(sole[2]) < 1e-7:
                break
        else:
            raise ValueError(f"no standing pose at pelvis height {height_m!r} m")


def standing_qpos(height_m: float, yaw_rad: float = 0.0, xy_m: tuple[float, float] = (0.0, 0.0),
                  ground_z_m: float = 0.0) -> np.ndarray:
    """Cassie's qpos standing upright with the pelvis ``height_m`` above ``ground_z_m``, both feet
    flat under the hips, the four-bars closed (settled with the pelvis held, no gravity)."""
    if not (math.isfinite(height_m) and MIN_STANDING_HEIGHT_M <= height_m <= MAX_STANDING_HEIGHT_M):
        raise ValueError(f"standing height {height_m!r} m is outside Cassie's "
                         f"{MIN_STANDING_HEIGHT_M}..{MAX_STANDING_HEIGHT_M} m")
    model = cm.build_cassie_spec().compile()
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[cc.QPOS_PELVIS_POS] = 0.0
    _leg_solve(model, data, height_m)
    motor_q = np.array([data.qpos[model.jnt_qposadr[model.joint(j).id]] for j in cc.MOTOR_JOINTS])
    qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in cc.MOTOR_JOINTS])
    vadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in cc.MOTOR_JOINTS])
    gear = model.actuator_gear[:cc.NU, 0]
    model.actuator_ctrlrange[:, :] *= 100.0
    pelvis = data.qpos[:7].copy()
    for _ in range(600):   # close the rods with the motors held at the solved angles
        data.ctrl[:cc.NU] = (3000.0 * (motor_q - data.qpos[qadr]) - 30.0 * data.qvel[vadr]) / gear
        data.qpos[:7] = pelvis
        data.qvel[:6] = 0.0
        mujoco.mj_step(model, data)
    data.qvel[:] = 0.0
    _leg_solve(model, data, height_m)   # the settle moved the springs a little: re-aim the feet
    qpos = data.qpos.copy()
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    qpos[cc.QPOS_PELVIS_POS] = (xy_m[0], xy_m[1], ground_z_m + height_m)
    qpos[cc.QPOS_PELVIS_QUAT] = (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))
    return qpos
