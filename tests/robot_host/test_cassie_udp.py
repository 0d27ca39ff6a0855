"""Cassie over its low-level UDP packets: ``cassie_udp`` (the wire), ``python -m
robot_host.cassie_udp_sim`` in another process, our estimator and controller through
``UdpBridgeBackend`` on loopback: walking, lost packets, the link cut (damping), the robot's own
motor timeout."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest

from messages import WalkCommand
from robot_host import cassie_packets as cp
from robot_host.cassie_udp import DAMPING_KD, GEAR, TORQUE_LIMIT_NM, CassieWire, cassie_out_from_reading, reading_from_cassie_out
from robot_host.closed_loop import run_controller
from robot_host.sim import ClosedLoopSim, CommandSchedule, build_controller
from robot_host.udp_bridge import UdpBridgeBackend, UdpBridgeConfig
from robot_host.udp_packets import MotorMode, PacketError
from tests.robot_host.udp_helpers import sim_process

# In lockstep the simulator sets the pace: a round trip on a loaded machine may exceed 10 ms.
LOCKSTEP = UdpBridgeConfig(local_host="127.0.0.1", link_timeout_s=1.0)
LOOPBACK = UdpBridgeConfig(local_host="127.0.0.1")
# the cut test's link timeout: 10 ms (the default) is less than one tick of the Python Cassie
# controller takes now and then on a loaded machine, which damped the link before the cut
CUT = UdpBridgeConfig(local_host="127.0.0.1", link_timeout_s=0.05)
WALK = CommandSchedule(((0.0, WalkCommand(0.0, 0.0, 1.0, 0.0)), (1.0, WalkCommand(0.4, 0.0, 1.0, 0.0))))


def _f32(a):
    return np.asarray(a, dtype=np.float32).astype(float)


def test_cassie_out_carries_the_reading_and_the_bridge_reads_it_back():
    sim = ClosedLoopSim(robot="cassie")
    sim.set_command(WalkCommand(0.3, 0.0, 1.0, 0.0))
    sim.run(0.2)
    reading = sim.backend.read_sensors()
    mag = sim.backend.read_magnetometer()
    value = cassie_out_from_reading(reading, mag)
    assert value["leftLeg"]["kneeDrive"]["position"] == pytest.approx(reading.joint_pos_rad[3], abs=1e-6)
    assert value["rightLeg"]["tarsusJoint"]["velocity"] == pytest.approx(reading.joint_vel_radps[14], abs=1e-4)
    assert value["rightLeg"]["footDrive"]["gearRatio"] == 50.0 and value["isCalibrated"]
    assert value["pelvis"]["vectorNav"]["magneticField"] == pytest.approx(list(_f32(mag)))
    back = reading_from_cassie_out(value, 1.5)
    assert back.stamp_s == 1.5
    for name in ("imu_quat_wxyz", "gyro_radps", "accel_mps2", "joint_pos_rad", "joint_vel_radps", "motor_torque_nm"):
        np.testing.assert_array_equal(getattr(back, name), _f32(getattr(reading, name)), err_msg=name)

    # one datagram each way through the wire: header, packet clock, damping torques
    robot, controller = CassieWire(), CassieWire()
    buf = robot.encode_sensor(7, 3, 0, 0, sim.backend)
    assert len(buf) == cp.CASSIE_OUT_DATAGRAM_SIZE and buf[:2] == bytes((7, 3))
    packet = controller.decode_sensor(buf)
    assert packet.seq == 7
    assert controller.stamp(packet, None).stamp_s == 0.0
    assert controller.stamp(packet, 3).stamp_s == pytest.approx(0.0015)   # two packets lost: 3 periods
    r = controller.stamp(packet, 1)
    torque = controller.encode_motor(300, 7, MotorMode.TORQUE, np.arange(10) * 0.1, r)
    assert torque[:2] == bytes((300 % 256, 7))
    np.testing.assert_allclose(robot.decode_motor(torque).tau_nm, np.arange(10) * 0.1, atol=1e-7)
    damping = robot.decode_motor(controller.encode_motor(1, 7, MotorMode.DAMPING, np.zeros(10), r))
    expected = -np.array(DAMPING_KD * 2) * r.joint_vel_radps[:10] / GEAR
    assert np.abs(expected).max() > 1e-3
    np.testing.assert_allclose(damping.tau_nm, np.clip(expected, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM), atol=1e-6)
    assert controller.encode_motor(2, None, MotorMode.DAMPING, np.zeros(10), r) is None   # no hello on Cassie
    assert CassieWire.seq_delta(2, 255) == 3 and CassieWire.seq_delta(255, 2) == -3
    with pytest.raises(PacketError) as bad:
        controller.decode_sensor(buf[:-1])
    assert bad.value.reason == "size"
    nan = bytearray(buf)
    nan[2 + 259 + 1 + 2:2 + 259 + 1 + 2 + 4] = np.float32(np.nan).tobytes()   # vectorNav.pressure
    with pytest.raises(PacketError) as bad:
        controller.decode_sensor(bytes(nan))
    assert bad.value.reason == "nonfinite"


def cassie_udp_sim(controller_port: int, *args: str):
    """The simulator on a free loopback port, sending to ``controller_port``; yield (process, port)."""
    return sim_process("robot_host.cassie_udp_sim", "--peer", f"127.0.0.1:{controller_port}", *args)


def test_lockstep_cassie_walks_over_udp_and_recovers_lost_packets(tmp_path, port_base):
    truth_file, stats_file = tmp_path / "truth.npz", tmp_path / "stats.json"
    with cassie_udp_sim(port_base, "--lockstep", "--motor-timeout-ms", "1000", "--drop-sensor", "0.01",
                        "--truth-log", str(truth_file), "--stats-json", str(stats_file)) as (proc, port):
        with UdpBridgeBackend(("127.0.0.1", port), port_base, LOCKSTEP, wire=CassieWire()) as bridge:
            bridge.connect(timeout_s=10.0)
            controller = build_controller("cassie")
            result = run_controller(bridge, controller, WALK.command_at, 3.0)
            counters = bridge.counters
            assert not bridge.damping and counters.link_losses == 0
    stats = json.loads(stats_file.read_text())
    truth = np.load(truth_file)
    summary = {"bridge": counters.as_dict(), "sim": stats["counters"], "rtt_ms": stats["rtt"],
               "steps": result.steps_taken, "wall_s": result.wall_time_s,
               "x_m": float(truth["pelvis_m"][-1, 0] - truth["pelvis_m"][0, 0])}
    print(json.dumps(summary))   # the figures, in the test log (-s)
    assert not stats["fell"], summary
    assert stats["counters"]["steps"] == result.ticks == 6000, summary
    assert stats["counters"]["sensor_dropped"] >= 20, summary     # about 1 % of 6000 lost on the way...
    assert counters.lost == 0 and counters.malformed == 0, summary  # ...and sent again
    assert result.robot_time_s == pytest.approx(2.9995), summary    # the packet clock: 0.5 ms per packet
    assert result.steps_taken >= 8, summary
    pelvis = truth["pelvis_m"]
    assert abs(pelvis[1999, 0] - pelvis[0, 0]) < 0.15, summary      # in place for the first second
    assert pelvis[-1, 0] - pelvis[1999, 0] > 0.4, summary           # then forward at 0.4 m/s
    assert np.all(pelvis[:, 2] > 0.9), summary
    est = controller.last_state
    assert abs(est.q_z_m - 1.0) < 0.03 and est.vel_mps[0] > 0.2, summary


@pytest.mark.serial
def test_cutting_the_link_damps_cassie(port_base):
    with cassie_udp_sim(port_base, "--lockstep") as (proc, port):
        with UdpBridgeBackend(("127.0.0.1", port), port_base, CUT, wire=CassieWire()) as bridge:
            # the controller is built before the link comes up: building it takes longer than
            # the bridge's 10 ms link timeout, which then damped before the first tick
            controller = build_controller("cassie")
            bridge.connect(timeout_s=10.0)
            stand = WalkCommand(0.0, 0.0, 1.0, 0.0)
            run_controller(bridge, controller, lambda t: stand, 0.2)
            assert not bridge.damping
            os.kill(proc.pid, signal.SIGSTOP)              # the robot falls silent
            cut_s = time.monotonic()
            while not bridge.damping and time.monotonic() < cut_s + 1.0:
                bridge.write_torques(controller.tick(bridge.read_sensors()))
                bridge.step()
            assert bridge.damping and not bridge.link_up
            assert bridge.damping_since_s - cut_s <= CUT.link_timeout_s + 0.010
            sent = bridge.counters.motor_sent
            t_end = time.monotonic() + 0.03
            while time.monotonic() < t_end:                # nothing to answer: nothing sent
                bridge.write_torques(controller.tick(bridge.read_sensors()))
                bridge.step()
            assert bridge.counters.motor_sent == sent
            os.kill(proc.pid, signal.SIGCONT)              # the robot's packets come back...
            t_end = time.monotonic() + 2.0
            while not bridge.link_up and time.monotonic() < t_end:
                bridge.write_torques(controller.tick(bridge.read_sensors()))
                bridge.step()
            assert bridge.link_up and bridge.damping
            damping_before = bridge.counters.damping_sent
            for _ in range(20):                            # ...answered with damping torques
                bridge.write_torques(controller.tick(bridge.read_sensors()))
                bridge.step()
            assert bridge.damping and bridge.counters.damping_sent - damping_before >= 20
            bridge.resume()
            for _ in range(5):
                bridge.write_torques(controller.tick(bridge.read_sensors()))
                bridge.step()
            assert not bridge.damping


@pytest.mark.serial
def test_realtime_cassie_sim_damps_by_itself_when_the_controller_stops(tmp_path, port_base):
    stats_file = tmp_path / "stats.json"
    with cassie_udp_sim(port_base, "--realtime", "--stats-json", str(stats_file)) as (proc, port):
        with UdpBridgeBackend(("127.0.0.1", port), port_base, LOOPBACK, wire=CassieWire()) as bridge:
            controller = build_controller("cassie")           # before the link comes up (above)
            reading = bridge.connect(timeout_s=10.0)
            assert bridge.counters.motor_sent == 0            # Cassie's robot sends first, unasked
            stand = WalkCommand(0.0, 0.0, 1.0, 0.0)
            run_controller(bridge, controller, lambda t: stand, 0.05)
            silent_from_s = time.monotonic()                 # the controller stops answering
            while time.monotonic() < silent_from_s + 0.2:
                bridge.step()
            assert bridge.link_up and bridge.counters.accepted > 100   # its packets kept coming
            assert bridge.read_sensors().stamp_s > reading.stamp_s
    stats = json.loads(stats_file.read_text())
    c = stats["counters"]
    assert c["motor_timeouts"] >= 1 and c["accepted"] >= 50 and c["hellos"] == 0, c


@pytest.mark.slow
def test_realtime_cassie_walks_over_udp(tmp_path, port_base):
    """The realtime simulator (physics every 0.5 ms of wall clock, 2 % of the sensor packets lost)
    and the compiled controller in another process: 1 s in place, then 3 s at 0.4 m/s. Timing
    depends on the machine being otherwise idle, so it is kept out of the default suite
    (``pytest -m slow tests/robot_host/test_cassie_udp.py``)."""
    truth_file, stats_file = tmp_path / "truth.npz", tmp_path / "stats.json"
    controller = build_controller("cassie")           # compiles its kernels before the link is up
    with cassie_udp_sim(port_base, "--realtime", "--drop-sensor", "0.02", "--duration", "4.5",
                        "--truth-log", str(truth_file), "--stats-json", str(stats_file)) as (proc, port):
        with UdpBridgeBackend(("127.0.0.1", port), port_base, LOOPBACK, wire=CassieWire()) as bridge:
            bridge.connect(timeout_s=10.0)
            result = run_controller(bridge, controller, WALK.command_at, 4.0)
            counters = bridge.counters
            assert not bridge.damping and counters.link_losses == 0
    stats = json.loads(stats_file.read_text())
    pelvis = np.load(truth_file)["pelvis_m"][:8000]    # the 4 s the controller ran
    summary = {"bridge": counters.as_dict(), "sim": stats["counters"], "steps": result.steps_taken,
               "x_m": float(pelvis[-1, 0] - pelvis[0, 0]), "z_min_m": float(pelvis[:, 2].min())}
    print(json.dumps(summary))
    assert counters.accepted >= 7000, summary                  # the controller kept up with the robot
    assert pelvis[:, 2].min() > 0.9, summary                   # no fall, at its height
    assert abs(pelvis[1999, 0] - pelvis[0, 0]) < 0.15, summary  # in place for the first second
    assert pelvis[-1, 0] - pelvis[1999, 0] > 0.8, summary      # then about 0.4 m/s forward


def test_cassie_walks_a_scenario_over_its_udp_link(tmp_path, port_base):
    # hcnav run --over-udp lockstep: Cassie in cassie_udp_sim with the corridor's world and its
    # simulated cameras, the robot host bridging to it over cassie_out_t / cassie_user_in_t, the
    # perception and planning hosts on what the bridge publishes; cut 6 s after the goal is sent
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "hcnav.run.main", "scenarios/test/corridor.toml", "--robot", "cassie",
                           "--over-udp", "lockstep", "--time-limit", "6", "--no-record", "--port-base", str(port_base),
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert (out / "result.json").exists(), proc.stdout[-2000:] + proc.stderr[-3000:]
    result = json.loads((out / "result.json").read_text())
    summary = {k: result.get(k) for k in ("outcome", "falls", "collisions", "final_xy_m", "sim_time_s", "mode")}
    assert result["mode"] == "zenoh+udp-lockstep", summary
    assert result["outcome"] == "timeout" and proc.returncode == 1, summary   # the goal is 7 m away
    assert result["falls"] == 0 and result["collisions"] == [], summary
    x, y = result["final_xy_m"]
    # forward along the corridor, from the origin (crouched to 0.68 m from 2 s, where Cassie's
    # sagittal velocity bias builds up over some seconds: 0.90 m at the end, docs/cassie.md,
    # "Swing damping"; test_cassie_run.py's in-process run of the same cut: 0.98 m)
    assert x > 0.6 and abs(y) < 1.0, summary
    sim = result["udp_sim"]
    # every physics step answered by one motor packet of the bridge; no link loss
    assert sim["counters"]["steps"] == sim["counters"]["accepted"] > 12000, sim
    assert sim["cameras"]["clients"] == 1 and not sim["fell"], sim
    counters = result["host_counters"]["robot_host"]
    assert counters["udp/link_losses"] == 0 and counters["cameras/rejected"] == 0, counters
    rates = result["message_rates_hz"]   # on the simulator's clock, forwarded by the bridge
    assert rates["sensors/depth"] == pytest.approx(15.0, rel=0.05) and rates["state/odom"] == pytest.approx(30.0, rel=0.05)
    assert result["robot_loop"]["ticks"] > 12000
