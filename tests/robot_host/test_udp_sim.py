"""udp_sim behind its socket, driven packet by packet by a scripted controller on loopback."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from robot_host.sim import ClosedLoopSim
from robot_host.udp_packets import (NO_SENSOR_SEQ, STATUS_DAMPING, STATUS_MOTOR_TIMEOUT,
                                    STATUS_SIMULATED, MotorMode, MotorPacket, pack_motor,
                                    unpack_sensor)
from robot_host.udp_sim import UdpRobotSim, UdpSimConfig

KD = np.array((20.0, 20.0, 30.0, 30.0) * 2)


class Controller:
    """A controller socket the test scripts packet by packet."""

    def __init__(self, sim_addr) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.sim_addr = sim_addr
        self.seq = 0

    def send(self, sensor_seq: int, tau=None, mode=MotorMode.TORQUE, seq: int | None = None,
             raw: bytes | None = None) -> None:
        if raw is None:
            seq = self.seq if seq is None else seq
            tau = np.zeros(8) if tau is None else tau
            raw = pack_motor(MotorPacket(seq, sensor_seq, mode, np.asarray(tau, dtype=float)))
            self.seq = seq + 1
        self.sock.sendto(raw, self.sim_addr)

    def recv(self):
        return unpack_sensor(self.sock.recv(2048))

    def nothing_within(self, wait_s: float) -> bool:
        self.sock.settimeout(wait_s)
        try:
            self.sock.recv(2048)
            return False
        except socket.timeout:
            return True
        finally:
            self.sock.settimeout(1.0)


@pytest.fixture
def lockstep():
    sim = UdpRobotSim(UdpSimConfig(mode="lockstep"))
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    ctl = Controller(sim.address)
    yield sim, ctl
    sim.stop()
    thread.join(timeout=2.0)
    sim.close()
    ctl.sock.close()


def test_hello_gets_the_start_state_of_the_in_process_simulator(lockstep):
    sim, ctl = lockstep
    ctl.send(NO_SENSOR_SEQ, mode=MotorMode.DAMPING)
    first = ctl.recv()
    ref = ClosedLoopSim().backend.read_sensors()
    assert first.seq == 0 and first.status & STATUS_SIMULATED
    for name in ("imu_quat_wxyz", "gyro_radps", "accel_mps2", "joint_pos_rad", "joint_vel_radps"):
        assert np.array_equal(getattr(first.reading, name), getattr(ref, name)), name
    assert sim.counters.steps == 0


def test_only_the_configured_peer_may_connect():
    sim = UdpRobotSim(UdpSimConfig(mode="lockstep", bind_host="0.0.0.0", peer_host="127.0.0.1"))
    thread = threading.Thread(target=sim.serve, daemon=True)
    thread.start()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.2", 0))  # another loopback address: not the configured controller
    stranger.settimeout(0.3)
    ctl = Controller(("127.0.0.1", sim.address[1]))
    try:
        hello = pack_motor(MotorPacket(0, NO_SENSOR_SEQ, MotorMode.DAMPING, np.zeros(8)))
        for _ in range(3):
            stranger.sendto(hello, ("127.0.0.1", sim.address[1]))
        with pytest.raises(socket.timeout):
            stranger.recv(2048)  # no answer to a stranger's hello
        assert sim.counters.foreign == 3 and sim.counters.hellos == 0 and sim.peer is None
        ctl.send(NO_SENSOR_SEQ, mode=MotorMode.DAMPING)
        assert ctl.recv().seq == 0  # the configured peer connects
        assert sim.peer == ctl.sock.getsockname()
        stranger.sendto(pack_motor(MotorPacket(1, 0, MotorMode.TORQUE, np.full(8, 50.0))), ("127.0.0.1", sim.address[1]))
        time.sleep(0.2)
        assert sim.counters.foreign == 4 and sim.counters.steps == 0  # nor may it drive the motors
    finally:
        sim.stop()
        thread.join(timeout=2.0)
        sim.close()
        stranger.close()
        ctl.sock.close()


def test_a_bad_peer_is_refused_at_start():
    with pytest.raises(ValueError, match="peer_port"):
        UdpSimConfig(peer_port=70000)


def test_each_answered_packet_advances_one_step_and_the_rest_are_rejected(lockstep):
    sim, ctl = lockstep
    ctl.send(NO_SENSOR_SEQ, mode=MotorMode.DAMPING)
    assert ctl.recv().seq == 0
    ctl.send(0, tau=np.full(8, 5.0))                       # motor seq 1 answers sensor 0
    one = ctl.recv()
    assert (one.seq, sim.counters.steps) == (1, 1)
    assert one.reading.stamp_s == pytest.approx(0.0)        # sensors at the step's start
    assert np.allclose(one.reading.motor_torque_nm, 5.0)
    good = pack_motor(MotorPacket(2, 1, MotorMode.TORQUE, np.zeros(8)))
    ctl.send(1, raw=good[:-1])                                  # size
    ctl.send(1, raw=good[:40] + bytes([good[40] ^ 0x10]) + good[41:])  # crc
    ctl.send(1, seq=1)                                          # duplicate motor seq
    ctl.send(1, seq=0)                                          # out of order
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.sendto(good, sim.address)                          # not the connected controller
    stranger.close()
    assert ctl.nothing_within(0.05)                             # none of them is answered
    c = sim.counters
    assert (c.malformed, c.duplicate, c.out_of_order, c.foreign, c.steps) == (2, 1, 1, 1, 1)
    assert c.malformed_by_reason == {"size": 1, "crc": 1}
    ctl.send(0, seq=5)                                          # answers an old sensor packet
    again = ctl.recv()                                          # -> the newest is sent again
    assert (again.seq, c.late, c.lost, c.steps) == (1, 1, 3, 1)
    ctl.send(1, seq=6)
    two = ctl.recv()
    assert (two.seq, two.motor_rejects, c.steps) == (2, 5, 2)


def test_a_hello_never_drives_the_motors(lockstep):
    sim, ctl = lockstep
    ctl.send(NO_SENSOR_SEQ, mode=MotorMode.TORQUE, tau=np.full(8, 50.0))
    first = ctl.recv()
    assert first.status & STATUS_DAMPING and sim.damping
    ctl.send(NO_SENSOR_SEQ, mode=MotorMode.TORQUE, tau=np.full(8, 50.0))   # hello again
    assert ctl.recv().seq == first.seq and sim.counters.steps == 0


def test_damping_mode_applies_minus_kd_qdot(lockstep):
    sim, ctl = lockstep
    ctl.send(NO_SENSOR_SEQ, mode=MotorMode.DAMPING)
    packet = ctl.recv()
    kick = np.array([30.0, -20.0, 40.0, -40.0, -30.0, 20.0, -40.0, 40.0])
    for _ in range(20):                                         # set the joints moving
        ctl.send(packet.seq, tau=kick)
        packet = ctl.recv()
        assert not packet.status & STATUS_DAMPING
    for _ in range(5):
        ctl.send(packet.seq, mode=MotorMode.DAMPING, tau=np.full(8, 99.0))
        packet = ctl.recv()
        r = packet.reading
        assert packet.status & STATUS_DAMPING
        assert np.abs(r.joint_vel_radps).max() > 0.05
        assert np.allclose(r.motor_torque_nm, -KD * r.joint_vel_radps, rtol=1e-9, atol=1e-9)


@pytest.mark.serial
def test_a_silent_controller_makes_the_lockstep_sim_damp_after_its_timeout(lockstep):
    sim, ctl = lockstep
    ctl.send(NO_SENSOR_SEQ, mode=MotorMode.DAMPING)
    packet = ctl.recv()
    ctl.send(packet.seq, tau=np.ones(8))
    packet = ctl.recv()
    assert not sim.timed_out
    time.sleep(0.06)
    assert sim.timed_out and sim.counters.motor_timeouts == 1
    lag_s = sim.timeout_since_s - sim.last_motor_rx_s
    assert 0.020 <= lag_s <= 0.040, lag_s
    ctl.send(packet.seq, tau=np.ones(8))                        # a valid packet ends it
    packet = ctl.recv()
    assert not sim.timed_out and not packet.status & STATUS_MOTOR_TIMEOUT


def test_bad_config_is_refused():
    for kwargs, match in (({"mode": "fast"}, "mode"), ({"motor_timeout_s": 0.0}, "motor_timeout"),
                          ({"damping_kd_nm_s_per_rad": (1.0, 2.0)}, "damping_kd"),
                          ({"monitor_every_steps": 0}, "monitor_every"), ({"port": 70000}, "port")):
        with pytest.raises(ValueError, match=match):
            UdpSimConfig(**kwargs)
