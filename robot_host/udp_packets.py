"""Low-level UDP packets between the robot and the controller (byte layout: docs/udp_packets.md).

Like Cassie's low-level API, the robot computer and the controller exchange one datagram each way
per 0.5 ms control period:

- sensor packet, robot -> controller: IMU orientation, gyro and accelerometer, the 8 joint
  encoders and their velocities, the 8 motor torques of the last step, a sequence number, the
  robot's clock and status flags;
- motor packet, controller -> robot: a sequence number, the sequence number of the sensor packet it
  answers, the motor mode (torque or damping) and 8 torques.

Both are fixed-size little-endian ``struct`` layouts of float64 values (so a reading crosses the
wire bit for bit), closed by a CRC32 (``zlib.crc32``, the IEEE 802.3 polynomial) of every byte
before it.  ``unpack_*`` raise ``PacketError`` with a ``reason`` for a wrong size, magic, version,
CRC, mode, reserved flag bits or a non-finite number; ``pack_*`` raise it for values that cannot be
sent.  Sequence numbers are uint32 and wrap; ``seq_delta`` compares them modulo 2^32.

| field | unit | meaning |
|---|---|---|
| seq | - | packet counter of the sender, +1 per packet, wraps at 2^32 |
| sensor_seq | - | motor packet: seq of the sensor packet answered (``NO_SENSOR_SEQ``: hello) |
| stamp_s | s | robot clock at the sensor sample |
| status | - | ``STATUS_*`` bit flags |
| motor_rejects | - | motor packets the robot has rejected so far (malformed, stale, foreign) |
| tau_nm | N m | 8 motor torques, left then right leg, (roll, yaw, pitch, knee) |
"""

from __future__ import annotations

import enum
import math
import struct
import zlib
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from robot_host import biped_constants as bc
from robot_host.backend import SensorReading

PROTOCOL_VERSION = 1
SENSOR_MAGIC = b"HCSN"
MOTOR_MAGIC = b"HCMT"
SEQ_MODULUS = 1 << 32
NO_SENSOR_SEQ = SEQ_MODULUS - 1     # motor packet that answers nothing yet: a hello

# status flags of the sensor packet
STATUS_DAMPING = 1 << 0         # the motors are in damping mode (commanded or by the robot itself)
STATUS_MOTOR_TIMEOUT = 1 << 1   # the robot damps on its own: no valid motor packet in time
STATUS_SIMULATED = 1 << 2       # the robot is a simulator
STATUS_FALLEN = 1 << 3          # simulator only: its ground-truth monitor saw a fall
STATUS_KNOWN_BITS = STATUS_DAMPING | STATUS_MOTOR_TIMEOUT | STATUS_SIMULATED | STATUS_FALLEN

_N = bc.N_JOINTS
_SENSOR_BODY = struct.Struct(f"<4sHHII d4d3d3d{_N}d{_N}d{_N}d")
_MOTOR_BODY = struct.Struct(f"<4sHHII{_N}d")
_CRC = struct.Struct("<I")
SENSOR_PACKET_SIZE = _SENSOR_BODY.size + _CRC.size    # 300 bytes
MOTOR_PACKET_SIZE = _MOTOR_BODY.size + _CRC.size      # 84 bytes


class MotorMode(enum.IntEnum):
    TORQUE = 0      # apply tau_nm
    DAMPING = 1     # ignore tau_nm; the robot applies joint damping -K_d qdot


class PacketError(ValueError):
    """A packet that cannot be packed or was received damaged; ``reason`` names the check."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class SensorPacket:
    seq: int
    status: int
    motor_rejects: int
    reading: SensorReading


@dataclass(frozen=True, slots=True)
class MotorPacket:
    seq: int
    sensor_seq: int
    mode: MotorMode
    tau_nm: np.ndarray


@dataclass
class LinkCounts:
    """What each end of the link counts of the packets it receives."""

    received: int = 0
    accepted: int = 0
    lost: int = 0
    late: int = 0
    duplicate: int = 0
    out_of_order: int = 0
    malformed: int = 0
    foreign: int = 0  # from an address that is not the configured peer
    malformed_by_reason: dict[str, int] = field(default_factory=dict)

    def count_malformed(self, exc: PacketError) -> None:
        self.malformed += 1
        self.malformed_by_reason[exc.reason] = self.malformed_by_reason.get(exc.reason, 0) + 1

    def unpack(self, unpack: Callable[[bytes], Any], buf: bytes):
        """A received datagram counted and decoded by ``unpack``; None (counted malformed, by
        reason) when it is not a valid packet."""
        self.received += 1
        try:
            return unpack(buf)
        except PacketError as exc:
            self.count_malformed(exc)
            return None

    def check_sequence(self, seq: int, last_seq: int, older_ok: bool = False,
                       delta: Callable[[int, int], int] | None = None) -> int | None:
        """``delta(seq, last_seq)`` (default ``seq_delta``, the 32-bit counters of hcnav's packets;
        a wire with other counters gives its own) for a packet to accept, None (counted) for one to
        reject: the same sequence again (duplicate) or, unless ``older_ok``, an older one (out of
        order). A gap of d > 1 counts d - 1 lost packets."""
        d = (delta or seq_delta)(seq, last_seq)
        if d == 0:
            self.duplicate += 1
            return None
        if d < 0:
            if not older_ok:
                self.out_of_order += 1
                return None
        else:
            self.lost += d - 1
        return d

    @property
    def rejected(self) -> int:
        return self.malformed + self.duplicate + self.out_of_order + self.foreign

    def as_dict(self) -> dict[str, int]:
        """Flat counts (``malformed_<reason>`` for each reason seen), e.g. for a health report."""
        out = {k: v for k, v in vars(self).items() if isinstance(v, int)}
        out.update({f"malformed_{k}": v for k, v in self.malformed_by_reason.items()})
        return out


def seq_delta(new: int, old: int) -> int:
    """new - old modulo 2^32, as a signed value in [-2^31, 2^31)."""
    d = (new - old) % SEQ_MODULUS
    return d - SEQ_MODULUS if d >= SEQ_MODULUS // 2 else d


def _check_u32(name: str, value: int) -> int:
    if not isinstance(value, (int, np.integer)) or not 0 <= value < SEQ_MODULUS:
        raise PacketError("range", f"{name} must be an integer in [0, 2^32), got {value!r}")
    return int(value)


def _floats(name: str, values, n: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise PacketError("shape", f"{name} must have shape ({n},), got {arr.shape}")
    return arr


def _finite_list(what: str, arr: np.ndarray) -> list[float]:
    out = arr.tolist()
    if not all(map(math.isfinite, out)):
        raise PacketError("nonfinite", f"{what} must be finite, got {out!r}")
    return out


def _seal(body: bytes) -> bytes:
    return body + _CRC.pack(zlib.crc32(body))


def _open(buf: bytes, size: int, magic: bytes, body: struct.Struct) -> tuple:
    if len(buf) != size:
        raise PacketError("size", f"{magic.decode()} packet must be {size} bytes, got {len(buf)}")
    fields = body.unpack_from(buf)
    if fields[0] != magic:
        raise PacketError("magic", f"bad magic {fields[0]!r}, expected {magic!r}")
    if fields[1] != PROTOCOL_VERSION:
        raise PacketError("version", f"protocol version {fields[1]}, expected {PROTOCOL_VERSION}")
    (crc,) = _CRC.unpack_from(buf, body.size)
    actual = zlib.crc32(memoryview(buf)[:body.size])
    if crc != actual:
        raise PacketError("crc", f"CRC32 {crc:#010x} does not match the payload's {actual:#010x}")
    return fields


def pack_sensor(packet: SensorPacket) -> bytes:
    r = packet.reading
    status = _check_u32("status", packet.status)
    if status & ~STATUS_KNOWN_BITS or status > 0xFFFF:
        raise PacketError("flags", f"status {status:#x} sets reserved bits")
    values = _finite_list("sensor reading", np.concatenate((
        _floats("stamp_s", (r.stamp_s,), 1), _floats("imu_quat_wxyz", r.imu_quat_wxyz, 4),
        _floats("gyro_radps", r.gyro_radps, 3), _floats("accel_mps2", r.accel_mps2, 3),
        _floats("joint_pos_rad", r.joint_pos_rad, _N),
        _floats("joint_vel_radps", r.joint_vel_radps, _N),
        _floats("motor_torque_nm", r.motor_torque_nm, _N))))
    return _seal(_SENSOR_BODY.pack(SENSOR_MAGIC, PROTOCOL_VERSION, status,
                                   _check_u32("seq", packet.seq),
                                   _check_u32("motor_rejects", packet.motor_rejects), *values))


def unpack_sensor(buf: bytes) -> SensorPacket:
    fields = _open(buf, SENSOR_PACKET_SIZE, SENSOR_MAGIC, _SENSOR_BODY)
    _, _, status, seq, rejects = fields[:5]
    values = fields[5:]
    if not all(map(math.isfinite, values)):
        raise PacketError("nonfinite", f"sensor packet {seq} carries a non-finite value")
    if status & ~STATUS_KNOWN_BITS:
        raise PacketError("flags", f"sensor packet {seq}: status {status:#x} sets reserved bits")
    arr = np.array(values)
    o = 11
    reading = SensorReading(
        stamp_s=values[0], imu_quat_wxyz=arr[1:5], gyro_radps=arr[5:8], accel_mps2=arr[8:11],
        joint_pos_rad=arr[o:o + _N], joint_vel_radps=arr[o + _N:o + 2 * _N],
        motor_torque_nm=arr[o + 2 * _N:o + 3 * _N])
    return SensorPacket(seq=seq, status=status, motor_rejects=rejects, reading=reading)


def pack_motor(packet: MotorPacket) -> bytes:
    try:
        mode = MotorMode(packet.mode)
    except ValueError:
        raise PacketError("mode", f"unknown motor mode {packet.mode!r}") from None
    tau = _finite_list("tau_nm", _floats("tau_nm", packet.tau_nm, _N))
    return _seal(_MOTOR_BODY.pack(MOTOR_MAGIC, PROTOCOL_VERSION, int(mode),
                                  _check_u32("seq", packet.seq),
                                  _check_u32("sensor_seq", packet.sensor_seq), *tau))


def unpack_motor(buf: bytes) -> MotorPacket:
    fields = _open(buf, MOTOR_PACKET_SIZE, MOTOR_MAGIC, _MOTOR_BODY)
    _, _, mode, seq, sensor_seq = fields[:5]
    tau = fields[5:]
    try:
        mode = MotorMode(mode)
    except ValueError:
        raise PacketError("mode", f"motor packet {seq}: unknown mode {mode}") from None
    if not all(map(math.isfinite, tau)):
        raise PacketError("nonfinite", f"motor packet {seq} carries a non-finite torque")
    return MotorPacket(seq=seq, sensor_seq=sensor_seq, mode=mode, tau_nm=np.array(tau))

