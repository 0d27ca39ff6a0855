"""The robot_host daemon over Zenoh: commands from another process walk the robot."""

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import messages as m
from runtime.config import loopback_config, loopback_endpoints
from runtime.node import Node
from runtime.zenoh_runtime import run_node
from tests.robot_host.udp_helpers import watch_states, watch_topics

pytestmark = pytest.mark.serial


class Commander(Node):
    host = "planning_host"

    def setup(self, ctx):
        self.odom, self.health = [], []
        pub = ctx.publisher("control/cmd")
        ctx.subscribe("state/odom", lambda msg, h: self.odom.append((time.time(), msg.position_m.copy())))
        ctx.subscribe("health", lambda msg, h: self.health.append(msg) if msg.host == "robot_host" else None)
        ctx.periodic("cmd", 10.0, lambda now: pub.put(m.WalkCommand(0.4, 0.0, 0.95, 0.0)))


def _start_robot(port_base, *extra):
    listen, connect = loopback_endpoints("robot_host", port_base)
    return subprocess.Popen([sys.executable, "-m", "robot_host", "--listen", ",".join(listen), "--connect",
                             ",".join(connect), *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _run_in_thread(node, port_base):
    stop = threading.Event()
    thread = threading.Thread(target=run_node, args=(node, loopback_config("planning_host", port_base), stop))
    thread.start()
    return stop, thread


def test_daemon_walks_from_commands_of_another_process(port_base):
    robot = _start_robot(port_base, "--clock", "sim", "--rtf", "1.0")
    node = Commander()
    stop, thread = _run_in_thread(node, port_base)
    try:
        time.sleep(14.0)
    finally:
        stop.set()
        thread.join(5)
        robot.send_signal(signal.SIGTERM)
        out = robot.communicate(timeout=30)[0]  # a loaded machine closes the Zenoh session slowly
    assert robot.returncode == 0, out
    assert len(node.odom) > 30, out
    xs = np.array([p[0] for _, p in node.odom])
    assert xs[-1] - xs[0] > 1.0, f"walked only {xs[-1] - xs[0]:.2f} m"
    counters = node.health[-1].counters
    assert counters["cmd_rejected"] == 0
    assert 0 < counters["cmd_network_us_p50"] < 50_000
    assert 0 < counters["cmd_handoff_us_p50"] < 50_000
    print(json.dumps({"cmd_to_actuation_latency_us": {
        "network_p50": counters["cmd_network_us_p50"], "network_p99": counters["cmd_network_us_p99"],
        "handoff_p50": counters["cmd_handoff_us_p50"], "handoff_p99": counters["cmd_handoff_us_p99"]}}))


def test_daemon_with_the_udp_backend_reports_state_from_the_udp_simulator(port_base):
    sim_port = port_base + 3
    sim = subprocess.Popen([sys.executable, "-m", "robot_host.udp_sim", "--port", str(sim_port), "--lockstep"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    robot = _start_robot(port_base, "--robot", f"udp:127.0.0.1:{sim_port}")
    states, robot_out = watch_states(port_base, 8.0, robot, sim)
    assert robot.returncode == 0, robot_out
    assert len(states) > 100, robot_out  # ~100 Hz once the link is up
    # the first second stands at the start height; later a load spike on this shared machine may
    # (correctly) trip the bridge's 10 ms link timeout into damping, which the state then reports
    assert 0.9 < states[10].walking_height_m < 1.1
    assert all(s.mode in (m.ControllerMode.STOPPING, m.ControllerMode.WALKING, m.ControllerMode.DAMPING)
               for s in states)


def test_daemon_with_the_cassie_udp_backend_reports_state_from_the_cassie_simulator(port_base):
    # UDP ports: the simulator on port_base + 3, the daemon's end on port_base + 2 (a UDP port: the
    # hosts' Zenoh listeners are TCP)
    sim_port, ctl_port = port_base + 3, port_base + 2
    sim = subprocess.Popen([sys.executable, "-m", "robot_host.cassie_udp_sim", "--port", str(sim_port), "--lockstep",
                            "--peer", f"127.0.0.1:{ctl_port}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True)
    robot = _start_robot(port_base, "--robot", f"cassie-udp:127.0.0.1:{sim_port}", "--udp-port", str(ctl_port))
    states, robot_out = watch_states(port_base, 8.0, robot, sim)
    assert robot.returncode == 0, robot_out
    assert len(states) > 100, robot_out
    # Cassie steps in place at its start height (no planner: the gate's watchdog)
    assert 0.95 < states[10].walking_height_m < 1.05, states[10]
    assert all(s.mode in (m.ControllerMode.STOPPING, m.ControllerMode.WALKING, m.ControllerMode.DAMPING)
               for s in states)


def test_daemon_publishes_the_cameras_of_the_udp_simulators_camera_link(port_base):
    # Cassie's simulator with its simulated cameras on a TCP port of its choosing (read from its
    # output); the daemon on the wall clock forwards them to the bus
    sim_port, ctl_port = port_base + 3, port_base + 2
    sim = subprocess.Popen([sys.executable, "-m", "robot_host.cassie_udp_sim", "--port", str(sim_port), "--lockstep",
                            "--peer", f"127.0.0.1:{ctl_port}", "--world", "scenarios/test/corridor.toml",
                            "--start-offset", "0.5,0.2,0", "--cameras", "0"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = [sim.stdout.readline(), sim.stdout.readline()]
        assert "cameras on tcp" in lines[1], lines
    except BaseException:
        sim.kill()
        sim.communicate()
        raise
    camera_addr = lines[1].split()[-1]
    robot = _start_robot(port_base, "--robot", f"cassie-udp:127.0.0.1:{sim_port}", "--udp-port", str(ctl_port),
                         "--cameras", camera_addr, "--link-timeout-ms", "1000")   # lockstep on a loaded machine

    def enough(seen):   # the lockstep simulator's pace depends on the machine: count, do not time
        health = [msg for _, msg, _ in seen["health"] if msg.host == "robot_host" and "cameras/connects" in msg.counters]
        return len(seen["state/odom"]) >= 20 and len(seen["sensors/depth"]) >= 20 and health

    seen, robot_out = watch_topics(port_base, 60.0, robot, sim, ("state/odom", "sensors/depth", "health"), until=enough)
    assert robot.returncode == 0, robot_out
    odom, depth = seen["state/odom"], seen["sensors/depth"]
    assert enough(seen), (len(odom), len(depth), robot_out)
    for head, msg, received in odom + depth:   # on the wall clock: stamped when published
        assert head.source == "robot_host" and abs(head.stamp_s - received) < 1.0
    # the tracking camera measures the pelvis at the moved start (its first sample, before Cassie,
    # stepping in place under the gate's watchdog, has moved)
    np.testing.assert_allclose(odom[0][1].position_m[:2], (0.5, 0.2), atol=0.05)
    assert depth[-1][1].depth_m.shape == (120, 212)
    health = [msg for _, msg, _ in seen["health"] if msg.host == "robot_host" and "cameras/connects" in msg.counters]
    assert health[-1].counters["cameras/connects"] == 1, health[-1:]
    assert health[-1].counters["cameras/rejected"] == 0


def test_daemon_refuses_cameras_for_a_simulated_robot(port_base):
    robot = _start_robot(port_base, "--robot", "cassie", "--cameras", "127.0.0.1:9")
    out = robot.communicate(timeout=60)[0]
    assert robot.returncode == 2, out
    assert "--cameras needs --robot udp:HOST:PORT or cassie-udp:HOST:PORT" in out
