"""UdpBridgeBackend against a scripted robot socket on loopback: packet accounting, link loss,
damping and resume."""

from __future__ import annotations

import socket
import struct
import threading
import time
import zlib

import numpy as np
import pytest

from robot_host.backend import SensorReading
from robot_host.udp_bridge import (LinkEvent, LinkTimeout, UdpBridgeBackend, UdpBridgeConfig,
                                   parse_udp_target)
from robot_host.udp_packets import (NO_SENSOR_SEQ, STATUS_DAMPING, MotorMode, PacketError,
                                    SensorPacket, pack_sensor, unpack_motor)

LOOPBACK = UdpBridgeConfig(local_host="127.0.0.1")


def _reading(stamp_s: float) -> SensorReading:
    return SensorReading(stamp_s, np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([0, 0, 9.81]),
                         np.full(8, stamp_s), np.zeros(8), np.zeros(8))


class FakeRobot:
    """A robot socket the test scripts packet by packet."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.addr = self.sock.getsockname()
        self.bridge_addr = None

    def hello(self):
        buf, self.bridge_addr = self.sock.recvfrom(2048)
        return unpack_motor(buf)

    def send(self, seq: int, status: int = 0, raw: bytes | None = None) -> None:
        buf = raw if raw is not None else pack_sensor(SensorPacket(seq, status, 0, _reading(seq * 5e-4)))
        self.sock.sendto(buf, self.bridge_addr)

    def motor(self):
        return unpack_motor(self.sock.recv(2048))

    def motors_until_quiet(self, quiet_s: float = 0.05) -> list:
        out = []
        self.sock.settimeout(quiet_s)
        try:
            while True:
                out.append(unpack_motor(self.sock.recv(2048)))
        except socket.timeout:
            pass
        self.sock.settimeout(1.0)
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def link():
    robot = FakeRobot()
    events: list[LinkEvent] = []
    bridge = UdpBridgeBackend(robot.addr, 0, LOOPBACK, on_event=events.append)
    yield robot, bridge, events
    bridge.close()
    robot.close()


def _connect(robot: FakeRobot, bridge: UdpBridgeBackend) -> None:
    """connect() says hello; the robot answers with sensor packet 0."""
    t = threading.Thread(target=lambda: (robot.hello(), robot.send(0)))
    t.start()
    bridge.connect(timeout_s=1.0)
    t.join()


def test_connect_says_hello_in_damping_mode_then_answers_with_torques(link):
    robot, bridge, _ = link
    _connect(robot, bridge)
    assert bridge.read_sensors().stamp_s == 0.0
    bridge.write_torques(np.arange(8.0))
    motor = robot.motor()
    assert (motor.sensor_seq, motor.mode) == (0, MotorMode.TORQUE)
    assert motor.tau_nm.tolist() == list(range(8))
    robot.send(1)
    bridge.step()
    assert bridge.read_sensors().stamp_s == pytest.approx(5e-4)
    assert bridge.counters.accepted == 2 and bridge.link_up and not bridge.damping


def test_malformed_duplicate_out_of_order_and_foreign_packets_are_rejected_and_counted(link):
    robot, bridge, _ = link
    _connect(robot, bridge)
    good = pack_sensor(SensorPacket(1, 0, 0, _reading(1.0)))
    nan = bytearray(good)
    struct.pack_into("<d", nan, 56, float("nan"))
    nan = bytes(nan[:-4]) + struct.pack("<I", zlib.crc32(bytes(nan[:-4])))
    robot.send(0, raw=good[:-3])                               # size
    robot.send(0, raw=b"ABCD" + good[4:])                     # magic (CRC no longer matches either)
    robot.send(0, raw=good[:30] + bytes([good[30] ^ 0x10]) + good[31:])  # crc
    robot.send(0, raw=nan)                                    # NaN gyro
    robot.send(0)                                             # duplicate of the connect packet
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.sendto(good, ("127.0.0.1", bridge.local_port))   # right packet, wrong sender
    stranger.close()
    robot.send(4)                                             # 1..3 lost
    robot.send(2)                                             # older than 4: out of order
    robot.send(5)
    time.sleep(0.02)
    bridge.step()
    c = bridge.counters
    assert (c.malformed, c.duplicate, c.out_of_order, c.foreign, c.lost) == (4, 1, 1, 1, 3)
    assert c.malformed_by_reason == {"size": 1, "magic": 1, "crc": 1, "nonfinite": 1}
    flat = c.as_dict()
    assert flat["malformed_crc"] == 1 and flat["foreign"] == 1 and flat["lost"] == 3
    assert c.accepted == 3 and bridge.last_seq == 5           # 0, 4, 5
    assert bridge.read_sensors().stamp_s == pytest.approx(5 * 5e-4)


@pytest.mark.serial
def test_silent_robot_puts_the_bridge_in_damping_within_20_ms_until_resume(link):
    robot, bridge, events = link
    _connect(robot, bridge)
    for seq in range(1, 40):              # a healthy 2 kHz link for 20 ms
        bridge.write_torques(np.ones(8))
        robot.motor()
        robot.send(seq)
        bridge.step()
        time.sleep(4e-4)
    assert not bridge.damping and bridge.counters.link_losses == 0
    last_rx_s = bridge.last_rx_s
    while not bridge.damping:             # the robot has gone quiet; the loop keeps ticking
        bridge.write_torques(np.ones(8))
        bridge.step()
    detect_s = bridge.damping_since_s - last_rx_s
    assert 0.010 <= detect_s <= 0.020, detect_s
    assert [e.kind for e in events] == ["link_lost"]
    t_end = time.monotonic() + 0.05       # link down for 50 ms: damping goes out every period
    while time.monotonic() < t_end:
        bridge.write_torques(np.ones(8))  # the controller's torques are not sent
        bridge.step()
    sent = robot.motors_until_quiet()
    torque = [m for m in sent if m.mode == MotorMode.TORQUE]
    damping = [m for m in sent if m.mode == MotorMode.DAMPING]
    assert len(sent) - len(damping) == len(torque) == 1       # the last answer before the silence
    assert 20 <= len(damping) <= 110, len(damping)            # up to 2 kHz for ~50 ms
    # while the link is down the damping packets are hellos (a restarted robot learns our address)
    assert all(np.all(m.tau_nm == 0) and m.sensor_seq == NO_SENSOR_SEQ for m in damping)
    robot.send(40)                        # the link comes back: still damping
    bridge.step()
    assert bridge.link_up and bridge.damping
    bridge.write_torques(np.ones(8))
    assert robot.motor().mode == MotorMode.DAMPING
    bridge.resume()
    bridge.write_torques(np.ones(8))
    assert robot.motor().mode == MotorMode.TORQUE
    assert [e.kind for e in events] == ["link_lost", "link_restored", "resumed"]


@pytest.mark.serial
def test_resume_is_refused_while_the_link_is_down_and_robot_damping_is_reported(link):
    robot, bridge, events = link
    _connect(robot, bridge)
    robot.send(1, status=STATUS_DAMPING)
    bridge.step()
    assert bridge.robot_damping and events[-1].kind == "robot_damping"
    t0 = time.monotonic()
    while bridge.link_up:
        bridge.step()
    assert time.monotonic() - t0 < 0.03
    with pytest.raises(LinkTimeout):
        bridge.resume()
    assert bridge.damping


def test_a_robot_that_restarts_after_an_outage_is_accepted_again(link):
    robot, bridge, events = link
    _connect(robot, bridge)
    for seq in range(1, 300):
        robot.send(seq)
        bridge.step()
    while bridge.link_up:
        bridge.step()
    robot.send(2)                         # the robot rebooted: its sequence starts over
    robot.send(2)
    bridge.step()
    c = bridge.counters
    assert bridge.link_up and bridge.last_seq == 2 and bridge.damping
    assert (c.robot_restarts, c.duplicate, c.out_of_order) == (1, 1, 0)
    robot.send(1)                         # with the link up, older is out of order again
    robot.send(3)
    bridge.step()
    assert (c.out_of_order, c.lost, bridge.last_seq) == (1, 0, 3)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="link_timeout_s"):
        UdpBridgeConfig(link_timeout_s=0.0)
    with pytest.raises(ValueError, match="shorter than one control period"):
        UdpBridgeConfig(link_timeout_s=1e-4)
    with pytest.raises(ValueError, match="port"):
        UdpBridgeBackend(("127.0.0.1", 0), 0, LOOPBACK)
    robot = FakeRobot()
    with UdpBridgeBackend(robot.addr, 0, LOOPBACK) as bridge:
        with pytest.raises(LinkTimeout):
            bridge.read_sensors()
        with pytest.raises(LinkTimeout):
            bridge.connect(timeout_s=0.05)
        with pytest.raises(ValueError, match="finite"):
            bridge.write_torques(np.array([0.0] * 7 + [np.nan]))
        with pytest.raises(LinkTimeout, match="connect"):
            bridge.write_torques(np.zeros(8))      # nothing to answer yet
        assert not issubclass(LinkTimeout, PacketError)
    hello = robot.hello()
    assert (hello.sensor_seq, hello.mode) == (NO_SENSOR_SEQ, MotorMode.DAMPING)
    robot.close()


def test_robot_targets_parse_from_the_command_line_form():
    assert parse_udp_target("udp:10.10.10.3:25000") == ("10.10.10.3", 25000)
    assert parse_udp_target("udp:robot.local:7") == ("robot.local", 7)
    for bad in ("sim", "udp:host", "udp::25000", "tcp:host:1", "udp:host:0", "udp:host:x"):
        with pytest.raises(ValueError, match="udp:HOST:PORT|port"):
            parse_udp_target(bad)
