"""Cassie's low-level UDP link: ``cassie_out_t`` from the robot, ``cassie_user_in_t`` to it, each
behind the 2-byte sequence header (``cassie_packets``, docs/cassie.md), as a ``udp_wire`` wire
for the UDP bridge and the UDP simulator.

Robot side (``cassie_out_from_reading``): the simulator fills ``cassie_out_t`` from Cassie's
sensors (``CassieBackend``), in the units our backend reads them:

| ``cassie_out_t`` field (each leg) | from |
|---|---|
| ``<drive>.position``, ``.velocity`` | the motor encoder at the joint side (rad, rad/s) |
| ``<drive>.torque`` | the torque the motor applied in the last step, before the gear (N m) |
| ``<drive>.torqueLimit``, ``.gearRatio`` | the motor's torque limit (N m) and gear |
| ``shinJoint``, ``tarsusJoint``, ``footJoint`` | the joint encoders (rad, rad/s) |
| ``pelvis.vectorNav.orientation`` | IMU orientation, quaternion w, x, y, z (pelvis in the world) |
| ``pelvis.vectorNav.angularVelocity``, ``.linearAcceleration``, ``.magneticField`` | gyro (rad/s), accelerometer (m/s^2), magnetometer, pelvis axes |
| ``vectorNav.dataGood``, ``isCalibrated`` | true |

everything else zero. Controller side (``reading_from_cassie_out``): the estimator's
``SensorReading`` comes from the unpacked ``cassie_out_t`` only. The struct carries no clock: the
reading's stamp counts the robot's packets (0.5 ms each, the sequence steps included, so a lost
packet advances it too).

The header: byte 0 the sender's own 8-bit counter, byte 1 the last counter it received. Cassie's
packets carry no motor mode and no hello: the simulator sends to its configured controller port
(25001) from the start, and damping (after a link loss, until ``resume()``) is commanded as
torques tau = -K_d qdot / gear computed by the controller from the newest ``cassie_out_t``
(K_d ``DAMPING_KD`` per leg motor, joint side); while no packet arrives the controller sends
nothing and the robot's own motor timeout damps it the same way. No status flags either: the
bridge's ``robot_damping`` stays false on Cassie.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from robot_host import cassie_constants as cc
from robot_host import cassie_model as cm
from robot_host import cassie_packets as cp
from robot_host.backend import SensorReading
from robot_host.udp_packets import MotorMode, MotorPacket, PacketError, SensorPacket

CONTROL_PERIOD_S = 0.0005
_F32_MAX = 3.4028234663852886e38
DAMPING_KD = (20.0, 20.0, 30.0, 30.0, 5.0)   # N m s/rad, joint side: hip roll, yaw, pitch, knee, foot
GEAR = np.array([m.gear for _ in cc.LEG_SIDES for m in cm.MOTORS])
TORQUE_LIMIT_NM = np.array([m.torque_limit_nm for _ in cc.LEG_SIDES for m in cm.MOTORS])
_LEGS = ("leftLeg", "rightLeg")
_JOINTS = ("shinJoint", "tarsusJoint", "footJoint")


def _packet_error(exc: cp.CassiePacketError) -> PacketError:
    text = str(exc)
    reason = "size" if "bytes, expected" in text else ("nonfinite" if "finite" in text else "value")
    return PacketError(reason, text)


def _paths() -> tuple[list[str], list[str]]:
    """Dotted ``cassie_out_t`` paths of a SensorReading's joint_pos (16) and of the drives'
    torques (10), in the reading's order."""
    pos = [f"{leg}.{d}" for leg in _LEGS for d in cp.LEG_DRIVES] + [f"{leg}.{j}" for leg in _LEGS for j in _JOINTS]
    return pos, [f"{leg}.{d}.torque" for leg in _LEGS for d in cp.LEG_DRIVES]


_POS_PATHS, _TORQUE_PATHS = _paths()
_OUT = cp.CASSIE_OUT
_VN = "pelvis.vectorNav."
_IDX_QUAT = [_OUT.leaf_index(f"{_VN}orientation[{i}]") for i in range(4)]
_IDX_GYRO = [_OUT.leaf_index(f"{_VN}angularVelocity[{i}]") for i in range(3)]
_IDX_ACCEL = [_OUT.leaf_index(f"{_VN}linearAcceleration[{i}]") for i in range(3)]
_IDX_MAG = [_OUT.leaf_index(f"{_VN}magneticField[{i}]") for i in range(3)]
_IDX_POS = [_OUT.leaf_index(f"{p}.position") for p in _POS_PATHS]
_IDX_VEL = [_OUT.leaf_index(f"{p}.velocity") for p in _POS_PATHS]
_IDX_TAU = [_OUT.leaf_index(p) for p in _TORQUE_PATHS]
# the sensor fields in one index list, in the order of _sensor_values
_IDX_SENSORS = _IDX_QUAT + _IDX_GYRO + _IDX_ACCEL + _IDX_MAG + _IDX_POS + _IDX_VEL + _IDX_TAU


def _template() -> list:
    """The flat ``cassie_out_t`` with the constant fields set (data good, calibrated, limits, gears)."""
    out = _OUT.zero()
    out["pelvis"]["vectorNav"]["dataGood"] = True
    out["isCalibrated"] = True
    for side, leg in enumerate(_LEGS):
        for k, drive in enumerate(cp.LEG_DRIVES):
            out[leg][drive]["torqueLimit"] = float(TORQUE_LIMIT_NM[5 * side + k])
            out[leg][drive]["gearRatio"] = float(GEAR[5 * side + k])
    return _OUT.flatten(out)


_TEMPLATE = _template()


def _sensor_values(reading: SensorReading, magnetic_field) -> np.ndarray:
    return np.concatenate((reading.imu_quat_wxyz, reading.gyro_radps, reading.accel_mps2, magnetic_field,
                           reading.joint_pos_rad, reading.joint_vel_radps, reading.motor_torque_nm))


def pack_reading(reading: SensorReading, magnetic_field) -> bytes:
    """The packed ``cassie_out_t`` carrying a Cassie ``SensorReading`` (table above)."""
    values = _sensor_values(reading, magnetic_field)
    if not (np.all(np.isfinite(values)) and np.all(np.abs(values) <= _F32_MAX)):
        raise PacketError("nonfinite", f"cassie_out_t: a sensor value cannot be sent as a finite float32: {values!r}")
    flat = list(_TEMPLATE)
    for i, v in zip(_IDX_SENSORS, values.tolist()):
        flat[i] = v
    return _OUT.pack_flat(flat)


def cassie_out_from_reading(reading: SensorReading, magnetic_field) -> dict:
    """The ``cassie_out_t`` value (nested dict) carrying a Cassie ``SensorReading``."""
    return _OUT.unpack(pack_reading(reading, magnetic_field))


def reading_from_flat(flat, stamp_s: float) -> SensorReading:
    """The estimator's ``SensorReading`` from a ``cassie_out_t`` in flat form (``unpack_flat``)."""
    f = np.array(flat, dtype=float)
    return SensorReading(stamp_s=stamp_s, imu_quat_wxyz=f[_IDX_QUAT], gyro_radps=f[_IDX_GYRO],
                         accel_mps2=f[_IDX_ACCEL], joint_pos_rad=f[_IDX_POS], joint_vel_radps=f[_IDX_VEL],
                         motor_torque_nm=f[_IDX_TAU])


def reading_from_cassie_out(value: dict, stamp_s: float) -> SensorReading:
    """The estimator's ``SensorReading`` from an unpacked ``cassie_out_t`` value (table above)."""
    return reading_from_flat(_OUT.flatten(value), stamp_s)


def damping_motor_torques(kd_joint: np.ndarray, motor_vel_joint_radps: np.ndarray) -> np.ndarray:
    """Motor torques (before the gear) of joint damping -K_d qdot, clipped at the motor limits."""
    return np.clip(-kd_joint * motor_vel_joint_radps / GEAR, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM)


def _int8(n: int) -> int:
    n &= 0xFF
    return n - 256 if n >= 128 else n


class CassieWire:
    """Cassie's packets for ``UdpBridgeBackend`` and ``UdpRobotSim`` (``udp_wire``); one per link end."""

    robot = "cassie"
    n_motors = cc.NU
    seq_modulus = cp.SEQ_MODULUS
    hello_seq = None
    fixed_peer = True
    default_kd = DAMPING_KD
    default_local_port = cp.CONTROLLER_PORT

    def __init__(self) -> None:
        self._kd = np.array(DAMPING_KD * 2)
        self._ticks: int | None = None

    @staticmethod
    def seq_delta(new: int, old: int) -> int:
        return _int8(new - old)

    # -- controller side ---------------------------------------------------------------------------
    def decode_sensor(self, buf: bytes) -> SensorPacket:
        if len(buf) != cp.CASSIE_OUT_DATAGRAM_SIZE:
            raise PacketError("size", f"cassie_out_t datagram: {len(buf)} bytes, expected "
                                      f"{cp.CASSIE_OUT_DATAGRAM_SIZE} ({cp.HEADER_SIZE}-byte header + {_OUT.size})")
        try:
            flat = _OUT.unpack_flat(bytes(buf[cp.HEADER_SIZE:]))
        except cp.CassiePacketError as exc:
            raise _packet_error(exc) from None
        return SensorPacket(seq=buf[0], status=0, motor_rejects=0, reading=reading_from_flat(flat, 0.0))

    def stamp(self, packet: SensorPacket, d: int | None) -> SensorReading:
        """The accepted packet's reading stamped with the robot's packet clock."""
        self._ticks = 0 if self._ticks is None else self._ticks + (d if d is not None and d > 0 else 1)
        return dataclasses.replace(packet.reading, stamp_s=self._ticks * CONTROL_PERIOD_S)

    def encode_motor(self, seq: int, sensor_seq: int | None, mode: MotorMode, tau: np.ndarray,
                     reading: SensorReading | None) -> bytes | None:
        if sensor_seq is None or reading is None:
            return None   # no hello on Cassie's link
        if mode == MotorMode.DAMPING:
            tau = damping_motor_torques(self._kd, reading.joint_vel_radps[:cc.NU])
        value = {"torque": [float(t) for t in tau], "telemetry": [0] * cp.N_TELEMETRY}
        try:
            return cp.frame(bytes((seq % 256, sensor_seq % 256)), cp.pack_cassie_user_in(value))
        except cp.CassiePacketError as exc:
            raise _packet_error(exc) from None

    # -- robot side --------------------------------------------------------------------------------
    def decode_motor(self, buf: bytes) -> MotorPacket:
        try:
            header, value = cp.split_datagram(buf, cp.CASSIE_USER_IN)
        except cp.CassiePacketError as exc:
            raise _packet_error(exc) from None
        return MotorPacket(seq=header[0], sensor_seq=header[1], mode=MotorMode.TORQUE,
                           tau_nm=np.array(value["torque"]))

    def encode_sensor(self, seq: int, ack: int | None, status: int, rejects: int, backend) -> bytes:
        payload = pack_reading(backend.read_sensors(), backend.read_magnetometer())
        return cp.frame(bytes((seq % 256, (ack or 0) % 256)), payload)

    def damping_torques(self, kd: np.ndarray, backend) -> np.ndarray:
        return damping_motor_torques(kd, backend.data.qvel[backend.qvel_motor_idx])
