"""The controller over the UDP bridge against ``python -m robot_host.udp_sim`` in another process:
the same walking as in-process, damping when the link is cut, the simulator's own motor timeout."""

from __future__ import annotations

import json
import math
import os
import signal
import time

import numpy as np
import pytest

from robot_host import biped_constants as bc
from robot_host.biped_model import DEFAULT_GEOMETRY
from robot_host.closed_loop import run_controller
from robot_host.controller import WalkingController
from messages import WalkCommand
from robot_host.sim import ClosedLoopSim, CommandSchedule
from robot_host.udp_bridge import UdpBridgeBackend, UdpBridgeConfig
from robot_host.udp_packets import STATUS_DAMPING, STATUS_FALLEN, STATUS_MOTOR_TIMEOUT
from tests.robot_host.udp_helpers import sim_process

LOOPBACK = UdpBridgeConfig(local_host="127.0.0.1")
# In lockstep the simulator, not a wall clock, sets the pace: on a loaded test machine a round trip
# may take longer than the 10 ms link timeout, which would (correctly) stop the walk in damping.
LOCKSTEP = UdpBridgeConfig(local_host="127.0.0.1", link_timeout_s=1.0)
SCHEDULE = CommandSchedule((
    (0.0, WalkCommand(0.3, 0.0, 1.0, 0.0)),
    (2.0, WalkCommand(0.6, 0.0, 1.0, math.radians(10.0))),
    (4.0, WalkCommand(0.2, 0.15, 0.95, 0.0)),
))
DURATION_S = 5.0


def udp_sim(*args: str):
    """Run the simulator on a free loopback port; yield (process, port)."""
    return sim_process("robot_host.udp_sim", *args)


def _footholds(truth_by_tick, result) -> np.ndarray:
    return np.array([truth_by_tick(tick)[1][rec.stance_leg]
                     for tick, rec in zip(result.touchdown_ticks, result.touchdowns)])


def test_udp_lockstep_walks_like_the_in_process_simulator(tmp_path):
    # in process: the same loop on MujocoBackend, ground truth read from the model as it runs
    ref = ClosedLoopSim()
    feet = [ref.model.site(name).id for name in bc.FOOT_SITES]
    pelvis = ref.model.body(bc.PELVIS_BODY).id
    truth: dict[int, tuple] = {}
    fell = []

    def watch(tick, reading, tau):
        truth[tick] = (ref.data.xpos[pelvis].copy(), ref.data.site_xpos[feet].copy())
        if tick % 4 == 0:
            ref.monitor.check(ref.data)
            fell.append(ref.monitor.fallen)

    local = run_controller(ref.backend, WalkingController(), SCHEDULE.command_at, DURATION_S, watch)
    assert not any(fell)

    # over UDP, the simulator in its own process
    truth_file, stats_file = tmp_path / "truth.npz", tmp_path / "stats.json"
    statuses = []
    with udp_sim("--lockstep", "--motor-timeout-ms", "1000", "--truth-log", str(truth_file),
                 "--stats-json", str(stats_file)) as (proc, port):
        with UdpBridgeBackend(("127.0.0.1", port), 0, LOCKSTEP) as bridge:
            bridge.connect(timeout_s=10.0)
            remote = run_controller(bridge, WalkingController(), SCHEDULE.command_at, DURATION_S,
                                    lambda tick, r, tau: statuses.append(bridge.robot_status))
            counters = bridge.counters
            assert not bridge.damping and counters.link_losses == 0
    log = np.load(truth_file)
    stats = json.loads(stats_file.read_text())
    rows = {int(step): i for i, step in enumerate(log["step"])}

    def remote_truth(tick):
        i = rows[tick]
        return log["pelvis_m"][i], log["feet_m"][i]

    assert not any(s & STATUS_FALLEN for s in statuses) and not stats["fell"]
    assert (counters.lost, counters.duplicate, counters.out_of_order, counters.malformed) == (0,) * 4
    assert stats["counters"]["steps"] == local.ticks
    assert remote.steps_taken == local.steps_taken == len(local.touchdowns) >= 10   # 0.4 s steps
    assert remote.touchdown_ticks == local.touchdown_ticks
    gap_m = np.abs(_footholds(remote_truth, remote) - _footholds(truth.__getitem__, local)).max()
    assert gap_m <= 1e-3, gap_m
    last = local.ticks - 1
    assert np.abs(remote_truth(last)[0] - truth[last][0]).max() <= 1e-3
    assert truth[last][0][0] > 1.5                             # it did walk forward

    # ClosedLoopSim, which runs the same controller with its own loop, takes as many steps
    sim = ClosedLoopSim()
    sim.set_schedule(SCHEDULE)
    summary = sim.run(DURATION_S)
    assert not summary.fell and summary.steps == local.steps_taken


def _tick(bridge, controller) -> None:
    bridge.write_torques(controller.tick(bridge.read_sensors()))
    bridge.step()


@pytest.mark.serial
def test_cutting_the_link_damps_the_motors_within_20_ms():
    with udp_sim("--lockstep") as (proc, port):
        with UdpBridgeBackend(("127.0.0.1", port), 0, LOOPBACK) as bridge:
            bridge.connect(timeout_s=10.0)
            controller = WalkingController()
            cmd = WalkCommand(0.3, 0.0, 1.0, 0.0)
            run_controller(bridge, controller, lambda t: cmd, 0.5)
            os.kill(proc.pid, signal.SIGSTOP)              # the robot falls silent
            cut_s = time.monotonic()
            while not bridge.damping and time.monotonic() < cut_s + 1.0:
                _tick(bridge, controller)
            assert bridge.damping and not bridge.link_up
            delay_s = bridge.damping_since_s - cut_s
            assert delay_s <= 0.020, delay_s
            sent_before = bridge.counters.damping_sent
            t_end = time.monotonic() + 0.03
            while time.monotonic() < t_end:
                _tick(bridge, controller)
            assert bridge.counters.damping_sent - sent_before >= 10
            os.kill(proc.pid, signal.SIGCONT)              # the link comes back...
            t_end = time.monotonic() + 2.0
            while not (bridge.link_up and bridge.robot_damping) and time.monotonic() < t_end:
                _tick(bridge, controller)
            assert bridge.link_up and bridge.damping and bridge.robot_damping
            for _ in range(20):                            # ...and stays in damping
                _tick(bridge, controller)
            assert bridge.damping and bridge.robot_status & STATUS_DAMPING
            bridge.resume()
            for _ in range(5):
                _tick(bridge, controller)
            assert not bridge.robot_damping and not bridge.damping


@pytest.mark.serial
def test_realtime_sim_damps_by_itself_when_the_controller_stops():
    kd = np.array((20.0, 20.0, 30.0, 30.0) * 2)
    limits = np.array(DEFAULT_GEOMETRY.torque_limits_nm * 2)
    with udp_sim("--realtime") as (proc, port):
        with UdpBridgeBackend(("127.0.0.1", port), 0, LOOPBACK) as bridge:
            bridge.connect(timeout_s=10.0)
            cmd = WalkCommand(0.0, 0.0, 1.0, 0.0)
            result = run_controller(bridge, WalkingController(), lambda t: cmd, 0.3)
            assert result.robot_time_s > 0.25
            assert not bridge.robot_status & STATUS_MOTOR_TIMEOUT
            silent_from_s = time.monotonic()               # the controller stops answering
            seen = []
            while time.monotonic() < silent_from_s + 0.2:
                bridge.step()
                seen.append((time.monotonic(), bridge.robot_status, bridge.read_sensors()))
            assert bridge.link_up                          # sensor packets kept coming
    timed_out = [(t, r) for t, s, r in seen if s & STATUS_MOTOR_TIMEOUT]
    assert timed_out and all(s & STATUS_MOTOR_TIMEOUT for t, s, r in seen if t > timed_out[0][0])
    lag_s = timed_out[0][0] - silent_from_s
    assert 0.018 <= lag_s <= 0.035, lag_s
    for _, r in timed_out[1:]:
        expected = np.clip(-kd * r.joint_vel_radps, -limits, limits)
        assert np.allclose(r.motor_torque_nm, expected, atol=1e-9)
