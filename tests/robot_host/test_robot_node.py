"""The robot host node in the in-process runtime: commands in, state/odom/depth/events out."""

import math

import msgpack
import numpy as np
import pytest

import messages as m
from runtime.inproc import InProcessRuntime
from runtime.node import Node
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.controller_config import ControllerConfig
from robot_host.robot_io import CommandPath
from robot_host.robot_node import RobotHostParams, RobotSimNode
from robot_host.udp_bridge import UdpBridgeConfig
from runtime.stats import RecentSamples


class Commander(Node):
    host = "planning_host"

    def __init__(self, vx: float, stop_at_s: float | None = None) -> None:
        self.vx, self.stop_at_s = vx, stop_at_s

    def setup(self, ctx):
        pub = ctx.publisher("control/cmd")
        self.states, self.events, self.depths, self.odoms = [], [], [], []
        ctx.subscribe("state/robot", lambda msg, h: self.states.append((h.stamp_s, msg)))
        ctx.subscribe("events", lambda msg, h: self.events.append(msg))
        ctx.subscribe("sensors/depth", lambda msg, h: self.depths.append(msg))
        ctx.subscribe("state/odom", lambda msg, h: self.odoms.append(msg))

        def tick(now):
            if self.stop_at_s is None or now < self.stop_at_s:
                pub.put(m.WalkCommand(self.vx, 0.0, 0.95, 0.0))

        ctx.periodic("cmd", 10.0, tick)


@pytest.fixture(scope="module")
def walked():
    robot = RobotSimNode(RobotHostParams(depth_rate_hz=5.0))
    cmd = Commander(0.4, stop_at_s=4.0)
    rt = InProcessRuntime([robot, cmd])
    rt.run(6.0)
    return rt, robot, cmd


def test_commands_walk_the_robot_and_outputs_flow(walked):
    rt, robot, cmd = walked
    assert not robot.sim.monitor.fallen
    x = robot.sim.data.qpos[0] - robot.scenario.start.x_m
    assert x > 0.8, f"walked only {x:.2f} m"
    assert len(cmd.states) == pytest.approx(601, abs=2)  # 100 Hz
    assert len(cmd.odoms) == pytest.approx(181, abs=2)  # 30 Hz
    assert len(cmd.depths) == pytest.approx(31, abs=2)  # configured 5 Hz
    assert cmd.depths[-1].depth_m.shape == (120, 212)
    walking = [s for t, s in cmd.states if 2.0 < t < 4.0]
    assert all(s.mode is m.ControllerMode.WALKING for s in walking)
    assert np.mean([s.vel_heading_mps[0] for s in walking]) == pytest.approx(0.4, abs=0.15)


def test_odometry_velocities_follow_the_motion(walked):
    """The odometry's world velocity matches its own position differences (and is not zero)."""
    _, _, cmd = walked
    odoms = cmd.odoms[60:120]  # 2-4 s at 30 Hz: walking at 0.4 m/s
    pos = np.array([o.position_m for o in odoms])
    vel = np.array([o.lin_vel_world_mps for o in odoms])
    mean_from_positions = (pos[-1, :2] - pos[0, :2]) / ((len(odoms) - 1) / 30.0)
    assert mean_from_positions[0] > 0.2
    np.testing.assert_allclose(vel[:-1, :2].mean(axis=0), mean_from_positions, atol=0.08)
    assert np.std(vel[:, 1]) > 0.02  # the pelvis sways from foot to foot


def test_watchdog_stops_at_current_height_and_reports(walked):
    rt, robot, cmd = walked
    assert [e.kind for e in cmd.events] == [m.EventKind.WATCHDOG]
    late = [s for t, s in cmd.states if t > 5.5]
    assert all(s.mode is m.ControllerMode.STOPPING for s in late)
    assert abs(late[-1].last_cmd[0]) < 1e-9 and late[-1].last_cmd[2] <= 0.95 + 1e-9
    assert abs(late[-1].vel_heading_mps[0]) < 0.25


def test_bad_commands_never_reach_the_controller():
    robot = RobotSimNode(RobotHostParams(depth_rate_hz=1.0))
    rt = InProcessRuntime([robot])
    rt.run(0.2)
    nan = msgpack.packb({"h": ["hcnav.WalkCommand", 1, 0.2, 0, "planning_host"],
                         "b": {"vx_mps": float("nan"), "vy_mps": 0.0, "qz_m": 0.9, "yaw_rate_radps": 0.0}})
    inf = nan.replace(msgpack.packb(float("nan")), msgpack.packb(float("inf")))
    big = m.encode(m.WalkCommand(2.9, 0.0, 0.9, 0.0), stamp_s=0.3, seq=1, source="planning_host")
    for data in (nan, inf):
        rt.inject("control/cmd", data)
    rt.inject("control/cmd", big)
    rt.run(0.6)
    counters = rt.contexts["robot_host"].stats.counters
    assert counters["dropped_malformed/control/cmd"] == 2
    assert robot.gate.clipped == 1
    assert robot.applied_cmd[0] <= robot.gate.config.vx_range_mps[1] + 1e-12
    assert np.all(np.isfinite(robot.applied_cmd))


def test_gate_refuses_non_finite_and_leaves_rate_limiting_to_the_controller():
    gate = CommandGate(GateConfig(feasible_set="none"), initial_height_m=1.0)
    assert not gate.offer(np.array([math.nan, 0, 1, 0]), 0.0)
    assert gate.rejected == 1
    assert gate.offer(np.array([1.0, 0.0, 0.7, 0.0]), 0.0)
    gate.output(0.0, 1.0)
    out, _ = gate.output(0.1, 1.0)
    # the controller's limiter ramps it (tests/safety/test_command_path.py)
    np.testing.assert_array_equal(out, [1.0, 0.0, 0.7, 0.0])
    with pytest.raises(ValueError, match="unknown key"):
        GateConfig.from_dict({"speed": 1})


def test_command_statistics_stay_bounded_and_keep_following_the_recent_past():
    path = CommandPath(CommandGate(GateConfig(feasible_set="none")), 1.0)
    head = m.Header("hcnav.WalkCommand", 1, 0.0, 0, "planning_host")
    for k in range(5000):
        path.offer(m.WalkCommand(0.1, 0.0, 0.9, 0.0), head)
        path.tick(k * 0.0005, k * 0.0005, None)
    assert len(path.latency_s) == 2000 and path.latency_s.count == 5000
    samples = RecentSamples(3)
    for v in (5.0, 1.0, 2.0, 3.0):
        samples.add(v)
    np.testing.assert_array_equal(samples.values(), [1.0, 2.0, 3.0])  # the oldest fell out
    assert samples.count == 4 and samples.percentile(50) == 2.0
    assert math.isnan(RecentSamples(2).percentile(50))
    with pytest.raises(ValueError, match="capacity"):
        RecentSamples(0)


@pytest.mark.parametrize("make, field", [
    (lambda: GateConfig(watchdog_s=0.0), "GateConfig.watchdog_s"),
    (lambda: GateConfig(height_weight=math.inf), "GateConfig.height_weight"),
    (lambda: ControllerConfig(accel_limit_mps2=math.nan), "ControllerConfig.accel_limit_mps2"),
    (lambda: ControllerConfig(height_rate_limit_mps=-0.1), "ControllerConfig.height_rate_limit_mps"),
    (lambda: UdpBridgeConfig(late_after_s=True), "UdpBridgeConfig.late_after_s"),
])
def test_parameters_that_must_be_finite_and_positive_are_refused_by_name(make, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.") + " must be"):
        make()
