"""UDP packet layout: round trips, the byte layout of docs/udp_packets.md, rejection of damage."""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_host.backend import SensorReading
from robot_host.udp_packets import (MOTOR_PACKET_SIZE, NO_SENSOR_SEQ, SENSOR_PACKET_SIZE,
                                    STATUS_DAMPING, STATUS_SIMULATED, MotorMode, MotorPacket,
                                    PacketError, SensorPacket, pack_motor, pack_sensor,
                                    seq_delta, unpack_motor, unpack_sensor)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
u32 = st.integers(0, 2**32 - 1)


def _reading(rng: np.random.Generator) -> SensorReading:
    q = rng.normal(size=4)
    return SensorReading(stamp_s=float(rng.uniform(0, 1e4)), imu_quat_wxyz=q / np.linalg.norm(q),
                         gyro_radps=rng.normal(size=3), accel_mps2=rng.normal(size=3),
                         joint_pos_rad=rng.normal(size=8), joint_vel_radps=rng.normal(size=8),
                         motor_torque_nm=rng.normal(size=8) * 50)


def _sensor_bytes(seed: int = 0, seq: int = 7) -> bytes:
    return pack_sensor(SensorPacket(seq, STATUS_SIMULATED, 3, _reading(np.random.default_rng(seed))))


def _motor_bytes(seq: int = 5, sensor_seq: int = 4) -> bytes:
    return pack_motor(MotorPacket(seq, sensor_seq, MotorMode.TORQUE, np.linspace(-100, 100, 8)))


def _reseal(buf: bytes) -> bytes:
    body = buf[:-4]
    return body + struct.pack("<I", zlib.crc32(body))


def test_sizes_match_the_documented_layout():
    assert SENSOR_PACKET_SIZE == 300
    assert MOTOR_PACKET_SIZE == 84


def test_sensor_packet_round_trips_bit_for_bit():
    rng = np.random.default_rng(1)
    reading = _reading(rng)
    out = unpack_sensor(pack_sensor(SensorPacket(2**32 - 2, STATUS_DAMPING, 12, reading)))
    assert (out.seq, out.status, out.motor_rejects) == (2**32 - 2, STATUS_DAMPING, 12)
    assert out.reading.stamp_s == reading.stamp_s
    for name in ("imu_quat_wxyz", "gyro_radps", "accel_mps2", "joint_pos_rad", "joint_vel_radps",
                 "motor_torque_nm"):
        assert np.array_equal(getattr(out.reading, name), getattr(reading, name)), name


@settings(max_examples=60, deadline=None)
@given(seq=u32, sensor_seq=u32, mode=st.sampled_from(list(MotorMode)),
       tau=st.lists(finite, min_size=8, max_size=8))
def test_motor_packet_round_trips(seq, sensor_seq, mode, tau):
    out = unpack_motor(pack_motor(MotorPacket(seq, sensor_seq, mode, np.array(tau))))
    assert (out.seq, out.sensor_seq, out.mode) == (seq, sensor_seq, mode)
    assert out.tau_nm.tolist() == tau


def test_sensor_fields_sit_at_the_documented_offsets():
    rng = np.random.default_rng(2)
    reading = _reading(rng)
    buf = pack_sensor(SensorPacket(0x01020304, STATUS_SIMULATED | STATUS_DAMPING, 9, reading))
    assert buf[0:4] == b"HCSN"
    assert struct.unpack_from("<HHII", buf, 4) == (1, 0b101, 0x01020304, 9)
    assert struct.unpack_from("<d", buf, 16)[0] == reading.stamp_s
    assert struct.unpack_from("<4d", buf, 24) == tuple(reading.imu_quat_wxyz)
    assert struct.unpack_from("<3d", buf, 56) == tuple(reading.gyro_radps)
    assert struct.unpack_from("<3d", buf, 80) == tuple(reading.accel_mps2)
    assert struct.unpack_from("<8d", buf, 104) == tuple(reading.joint_pos_rad)
    assert struct.unpack_from("<8d", buf, 168) == tuple(reading.joint_vel_radps)
    assert struct.unpack_from("<8d", buf, 232) == tuple(reading.motor_torque_nm)
    assert struct.unpack_from("<I", buf, 296)[0] == zlib.crc32(buf[:296])


def test_motor_fields_sit_at_the_documented_offsets():
    buf = pack_motor(MotorPacket(11, NO_SENSOR_SEQ, MotorMode.DAMPING, np.arange(8.0)))
    assert buf[0:4] == b"HCMT"
    assert struct.unpack_from("<HHII", buf, 4) == (1, 1, 11, 0xFFFFFFFF)
    assert struct.unpack_from("<8d", buf, 16) == tuple(range(8))
    assert struct.unpack_from("<I", buf, 80)[0] == zlib.crc32(buf[:80])


@pytest.mark.parametrize("unpack, make", [(unpack_sensor, _sensor_bytes), (unpack_motor, _motor_bytes)])
def test_damaged_packets_are_rejected_with_a_reason(unpack, make):
    good = make()
    cases = {
        "size": [good[:-1], good + b"\0", b""],
        "magic": [_reseal(b"XXXX" + good[4:])],
        "version": [_reseal(good[:4] + struct.pack("<H", 2) + good[6:])],
        "crc": [good[:20] + bytes([good[20] ^ 0x01]) + good[21:], good[:-4] + b"\0\0\0\0"],
    }
    for reason, bufs in cases.items():
        for buf in bufs:
            with pytest.raises(PacketError) as info:
                unpack(buf)
            assert info.value.reason == reason


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_rejected_on_receive(bad):
    sensor = bytearray(_sensor_bytes())
    struct.pack_into("<d", sensor, 104 + 8 * 3, bad)       # joint_pos_rad[3]
    motor = bytearray(_motor_bytes())
    struct.pack_into("<d", motor, 16 + 8 * 7, bad)         # tau_nm[7]
    for unpack, buf in ((unpack_sensor, sensor), (unpack_motor, motor)):
        with pytest.raises(PacketError) as info:
            unpack(_reseal(bytes(buf)))
        assert info.value.reason == "nonfinite"


def test_unknown_mode_and_reserved_status_bits_are_rejected():
    motor = bytearray(_motor_bytes())
    struct.pack_into("<H", motor, 6, 2)
    with pytest.raises(PacketError) as info:
        unpack_motor(_reseal(bytes(motor)))
    assert info.value.reason == "mode"
    sensor = bytearray(_sensor_bytes())
    struct.pack_into("<H", sensor, 6, 0x0100)
    with pytest.raises(PacketError) as info:
        unpack_sensor(_reseal(bytes(sensor)))
    assert info.value.reason == "flags"


def test_packing_refuses_values_that_cannot_be_sent():
    reading = _reading(np.random.default_rng(3))
    nan_vel = SensorReading(**{**{f: getattr(reading, f) for f in reading.__slots__},
                               "joint_vel_radps": np.array([0.0] * 7 + [math.nan])})
    with pytest.raises(PacketError, match="finite"):
        pack_sensor(SensorPacket(0, 0, 0, nan_vel))
    with pytest.raises(PacketError, match="shape"):
        pack_motor(MotorPacket(0, 0, MotorMode.TORQUE, np.zeros(7)))
    with pytest.raises(PacketError, match="seq"):
        pack_motor(MotorPacket(2**32, 0, MotorMode.TORQUE, np.zeros(8)))
    with pytest.raises(PacketError, match="mode"):
        pack_motor(MotorPacket(0, 0, 3, np.zeros(8)))
    with pytest.raises(PacketError, match="reserved"):
        pack_sensor(SensorPacket(0, 1 << 9, 0, reading))
    assert issubclass(PacketError, ValueError)


def test_sequence_numbers_compare_across_the_wrap():
    assert seq_delta(5, 4) == 1
    assert seq_delta(4, 5) == -1
    assert seq_delta(0, 2**32 - 1) == 1
    assert seq_delta(2**32 - 1, 0) == -1
    assert seq_delta(3, 2**32 - 2) == 5
    assert seq_delta(7, 7) == 0
