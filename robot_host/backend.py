"""The seam between the robot's controller and whatever produces sensor data and takes torques.

The controller sees only a ``SensorReading`` (what Cassie's onboard computer gets from its IMU,
joint encoders and motor drivers) and answers with motor torques.  ``MujocoBackend`` produces the
readings from the simulator; the UDP bridge to a real robot (issue 4) implements the same
``Backend`` protocol.

SensorReading fields (pelvis frame = IMU frame: x forward, y left, z up):

| field | shape | unit | meaning |
|---|---|---|---|
| stamp_s | - | s | time of the reading |
| imu_quat_wxyz | (4,) | - | pelvis orientation in the world (unit quaternion w, x, y, z) |
| gyro_radps | (3,) | rad/s | pelvis angular velocity, pelvis frame |
| accel_mps2 | (3,) | m/s^2 | specific force, pelvis frame (reads +9.81 z at rest) |
| joint_pos_rad | (8,) | rad | left then right leg, (roll, yaw, pitch, knee) |
| joint_vel_radps | (8,) | rad/s | same order |
| motor_torque_nm | (8,) | N m | torque the motors applied in the last step |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from robot_host import biped_constants as bc
from robot_host.biped_model import DEFAULT_GEOMETRY, BipedGeometry
from robot_host.compiled import load_kernels


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One sample of the robot's proprioceptive sensors (see module docstring for units)."""

    stamp_s: float
    imu_quat_wxyz: np.ndarray
    gyro_radps: np.ndarray
    accel_mps2: np.ndarray
    joint_pos_rad: np.ndarray
    joint_vel_radps: np.ndarray
    motor_torque_nm: np.ndarray


class Backend(Protocol):
    """What the controller loop needs from a robot, simulated or real."""

    def read_sensors(self) -> SensorReading: ...

    def write_torques(self, tau_nm: np.ndarray) -> None: ...

    def step(self) -> None: ...


def _sensor_slice(model: mujoco.MjModel, name: str) -> slice:
    sensor = model.sensor(name)
    start = int(sensor.adr[0])
    return slice(start, start + int(sensor.dim[0]))


def _as_slice(indices: list[int]) -> slice | np.ndarray:
    """A slice if the indices are consecutive (cheaper to read), else an index array."""
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return np.array(indices)


class MujocoBackend:
    """Backend on a MuJoCo model/data pair containing the biped (and any world).

    The simulated motor drivers saturate each torque at the motor's peak and, while motoring
    (torque and joint velocity of the same sign), on the DC-motor line
    tau_max = stall (1 - |omega| / omega_0), with stall = ratio * peak (``BipedGeometry``).
    ``implementation`` (``robot_host.compiled``): the drivers' arithmetic compiled
    (``kernels.motor_drivers``, the default) or in Python.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 geometry: BipedGeometry = DEFAULT_GEOMETRY, implementation: str | None = None) -> None:
        self.model = model
        self.data = data
        limits = np.array(geometry.torque_limits_nm * 2)
        stall = limits * geometry.stall_to_peak_torque_ratio
        inv_no_load = 1.0 / np.array(geometry.no_load_speeds_radps * 2)
        # per joint: (peak torque, stall torque, 1 / no-load speed)
        self._motor = tuple(zip(limits.tolist(), stall.tolist(), inv_no_load.tolist()))
        self._qvel_idx = _as_slice([int(model.jnt_dofadr[model.joint(n).id])
                                    for n in bc.JOINT_NAMES])
        self._quat = _sensor_slice(model, bc.SENSOR_IMU_QUAT)
        self._gyro = _sensor_slice(model, bc.SENSOR_IMU_GYRO)
        self._accel = _sensor_slice(model, bc.SENSOR_IMU_ACCEL)
        pos_adr = [_sensor_slice(model, n).start for n in bc.SENSOR_JOINT_POS]
        vel_adr = [_sensor_slice(model, n).start for n in bc.SENSOR_JOINT_VEL]
        self._pos_idx = _as_slice(pos_adr)
        self._vel_idx = _as_slice(vel_adr)
        self._act_slice = _as_slice([int(model.actuator(n).id) for n in bc.ACTUATOR_NAMES])
        self._kernels = load_kernels(implementation)
        if self._kernels is not None:
            if not (isinstance(self._qvel_idx, slice) and isinstance(self._act_slice, slice)):
                self._kernels = None   # scattered indices: the Python drivers (never the case for the biped)
            else:   # views into MjData's fixed buffers, made once
                self._qvel_view, self._ctrl_view = data.qvel[self._qvel_idx], data.ctrl[self._act_slice]
                self._peak, self._stall, self._inv_no_load = (np.array(v) for v in zip(*self._motor))
        # mj_step evaluates the sensors before integrating, so after a step the sensor data
        # describe the state at the step's start time; the stamp says so.
        self._sensor_stamp_s = float(data.time)

    def read_sensors(self) -> SensorReading:
        sd = self.data.sensordata.copy()   # one copy; the fields are views of it
        sd.flags.writeable = False
        return SensorReading(
            stamp_s=self._sensor_stamp_s,
            imu_quat_wxyz=sd[self._quat],
            gyro_radps=sd[self._gyro],
            accel_mps2=sd[self._accel],
            joint_pos_rad=sd[self._pos_idx],
            joint_vel_radps=sd[self._vel_idx],
            motor_torque_nm=self.data.actuator_force[self._act_slice].copy(),
        )

    def write_torques(self, tau_nm: np.ndarray) -> None:
        k = self._kernels
        if k is not None:
            tau_arr = np.asarray(tau_nm, dtype=float)
            if tau_arr.shape != (bc.N_JOINTS,) or not k.motor_drivers(
                    tau_arr, self._qvel_view, self._peak, self._stall, self._inv_no_load, self._ctrl_view):
                raise ValueError(f"torques must be {bc.N_JOINTS} finite values, got {tau_nm!r}")
            return
        tau = np.asarray(tau_nm, dtype=float).tolist()
        if len(tau) != bc.N_JOINTS or not math.isfinite(sum(tau)):
            raise ValueError(f"torques must be {bc.N_JOINTS} finite values, got {tau_nm!r}")
        out = []
        for t, w, (peak, stall, inv_no_load) in zip(tau, self.data.qvel[self._qvel_idx].tolist(),
                                                    self._motor):
            lim = peak
            if t * w > 0.0:   # motoring: the DC-motor line caps the torque
                line = stall * (1.0 - (w if w > 0.0 else -w) * inv_no_load)
                if line < lim:
                    lim = line if line > 0.0 else 0.0
            out.append(lim if t > lim else (-lim if t < -lim else t))
        self.data.ctrl[self._act_slice] = out

    def step(self) -> None:
        self._sensor_stamp_s = float(self.data.time)
        mujoco.mj_step(self.model, self.data)
