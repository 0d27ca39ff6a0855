"""The robot host's parameters that shape its threaded 2 kHz loop."""

import logging
import os
import sys
import threading
import time

import pytest

from robot_host.robot_node import RobotHostParams, RobotSimNode
from runtime.clock import SimClock
from tests.waiting import wait_for


class _Ctx:
    """Just what RobotSimNode.setup asks of a runtime context, on a simulation clock."""

    tracer = None

    def __init__(self):
        self.clock = SimClock()
        self.log = logging.getLogger("hcnav.robot_host")
        self.host_handlers = []

    def on_hosts(self, handler):
        self.host_handlers.append(handler)

    def publisher(self, name):
        return type("Pub", (), {"put": lambda self, msg: None})()

    def subscribe(self, name, callback):
        pass

    def periodic(self, name, rate_hz, callback):
        pass


@pytest.mark.parametrize("bad", [-1e-4, 1e-6, 0.2, float("nan")])
def test_a_switch_interval_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match="gil_switch_interval_s"):
        RobotHostParams(gil_switch_interval_s=bad)


@pytest.mark.parametrize("interval_s, expected_s", [(0.0002, 0.0002), (0.0, None)])
def test_the_threaded_loop_sets_the_processs_switch_interval(interval_s, expected_s):
    before = sys.getswitchinterval()
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, gil_switch_interval_s=interval_s), threaded=True)
    try:
        sys.setswitchinterval(0.005)
        _setup_on_own_thread(node, _Ctx())
        time.sleep(0.05)  # the loop runs (paced at real time) meanwhile
        assert sys.getswitchinterval() == pytest.approx(0.005 if expected_s is None else expected_s)
        assert node.data.time > 0.0
    finally:
        node.close()
        sys.setswitchinterval(before)


@pytest.mark.parametrize("bad", [-1, 100, 2.5, True])
def test_a_control_priority_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match="control_priority"):
        RobotHostParams(control_priority=bad)
    with pytest.raises(ValueError, match="node_priority"):
        RobotHostParams(node_priority=bad)


@pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="SCHED_FIFO is Linux's")
def test_the_node_thread_stays_below_the_control_thread():
    if not _may_set_fifo():
        pytest.skip("this process may not use SCHED_FIFO (needs root or CAP_SYS_NICE)")
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, control_priority=7, node_priority=10), threaded=True)
    try:
        assert _setup_on_own_thread(node, _Ctx()) == (os.SCHED_FIFO, 6)
    finally:
        node.close()


def _setup_on_own_thread(node, ctx) -> tuple[int, int]:
    """``node.setup(ctx)`` on a thread of its own, as the runtime's node thread (setup may put
    its caller under SCHED_FIFO; the test runner's thread stays as it is): that thread's
    (scheduling policy, priority) after it."""
    out = []

    def run():
        node.setup(ctx)
        out.append((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))
    t = threading.Thread(target=run)
    t.start()
    t.join()
    return out[0]


def _may_set_fifo() -> bool:
    """Whether this process may put a thread under SCHED_FIFO (root, CAP_SYS_NICE, rtprio)."""
    result = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            result.append(True)
        except PermissionError:
            result.append(False)
    t = threading.Thread(target=probe)   # a thread of its own: the test runner's stays as it is
    t.start()
    t.join()
    return result[0]


@pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="SCHED_FIFO is Linux's")
@pytest.mark.parametrize("priority, expected", [(50, 50), (0, 0)])
def test_the_paced_control_thread_runs_under_sched_fifo_when_asked(priority, expected):
    if expected and not _may_set_fifo():
        pytest.skip("this process may not use SCHED_FIFO (needs root or CAP_SYS_NICE)")
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, control_priority=priority, node_priority=10),
                        threaded=True)
    try:
        node_sched = _setup_on_own_thread(node, _Ctx())
        time.sleep(0.05)
        tid = node._thread.native_id
        assert node.realtime_priority == expected
        assert os.sched_getscheduler(tid) == (os.SCHED_FIFO if expected else os.SCHED_OTHER)
        assert os.sched_getparam(tid).sched_priority == expected
        # the node thread below it (node_priority 10 asked), or normal with a normal control thread
        assert node_sched == ((os.SCHED_FIFO, 10) if expected else (os.SCHED_OTHER, 0))
        assert node.node_priority_granted == (10 if expected else 0)
        assert os.sched_getscheduler(0) == os.SCHED_OTHER   # the test runner's thread is untouched
        assert node.data.time > 0.0
    finally:
        node.close()


@pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="SCHED_FIFO is Linux's")
def test_a_refused_real_time_priority_is_said_and_the_loop_runs_on(monkeypatch, caplog):
    def refuse(pid, policy, param):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, control_priority=50), threaded=True)
    try:
        with caplog.at_level(logging.WARNING, logger="hcnav.realtime"):
            _setup_on_own_thread(node, _Ctx())
            time.sleep(0.05)
        assert node.realtime_priority == 0
        assert node.data.time > 0.0   # the loop runs at normal priority
        assert any("SCHED_FIFO 50 refused" in r.getMessage() for r in caplog.records)
    finally:
        node.close()


def test_an_unpaced_loop_never_asks_for_real_time(monkeypatch):
    asked = []
    monkeypatch.setattr("robot_host.robot_node.request_realtime", lambda p: asked.append(p) or p)
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, real_time_factor=0.0, control_priority=50), threaded=True)
    try:
        _setup_on_own_thread(node, _Ctx())
        time.sleep(0.05)
        assert node.data.time > 0.0 and asked == [] and node.realtime_priority == 0
    finally:
        node.close()


def test_the_udp_bridge_takes_its_control_priority_from_the_robot_hosts_params():
    import argparse

    from robot_host.daemon import make_node
    from runtime.config import HostConfig

    args = argparse.Namespace(robot="udp:127.0.0.1:25000", scenario=None, rtf=None, udp_port=None)
    bridge = make_node(HostConfig("robot_host", params={"control_priority": 7}), args)
    assert bridge.control_priority == 7 and bridge.realtime_priority == 0   # granted once the link is up
    assert make_node(HostConfig("robot_host", params={}), args).control_priority == RobotHostParams().control_priority
    with pytest.raises(ValueError, match="control_priority"):
        make_node(HostConfig("robot_host", params={"control_priority": 120}), args)


def _until(predicate, timeout_s: float = 5.0) -> bool:
    return wait_for(predicate, timeout_s, poll_s=0.01)


def test_the_simulation_holds_at_its_start_until_the_named_hosts_are_up():
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, real_time_factor=0.0, control_priority=0,
                                        start_after_hosts=["perception_host", "planning_host"]), threaded=True)
    ctx = _Ctx()
    try:
        node.setup(ctx)
        [on_host] = ctx.host_handlers
        time.sleep(0.3)
        assert node.data.time == 0.0 and ctx.clock.now() == 0.0
        on_host("planning_host", True)
        on_host("recorder", True)
        time.sleep(0.2)
        assert node.data.time == 0.0                      # one of the two is up: still held
        on_host("perception_host", True)
        assert _until(lambda: node.data.time > 0.0 and ctx.clock.now() > 0.0)
        assert node.start_hold_s >= 0.45
    finally:
        node.close()


def test_a_host_that_never_comes_up_holds_the_simulation_at_most_start_wait_s(caplog):
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, real_time_factor=0.0, control_priority=0,
                                        start_after_hosts=["planning_host"], start_wait_s=0.3), threaded=True)
    try:
        with caplog.at_level(logging.INFO, logger="hcnav.robot_host"):
            node.setup(_Ctx())
            assert _until(lambda: node.data.time > 0.0)
        assert 0.3 <= node.start_hold_s < 2.0
        assert any("planning_host not up" in r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    finally:
        node.close()


def test_with_no_hosts_named_the_simulation_starts_at_once():
    node = RobotSimNode(RobotHostParams(depth_rate_hz=1.0, real_time_factor=0.0, control_priority=0), threaded=True)
    ctx = _Ctx()
    try:
        node.setup(ctx)
        assert ctx.host_handlers == [] and _until(lambda: node.data.time > 0.0, 2.0)
        assert node.start_hold_s < 0.05
    finally:
        node.close()


@pytest.mark.parametrize("bad", [{"start_after_hosts": "planning_host"}, {"start_after_hosts": [""]},
                                 {"start_after_hosts": [3]}, {"start_wait_s": 0.0}, {"start_wait_s": float("nan")}])
def test_a_bad_start_hold_is_refused_by_name(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        RobotHostParams(**bad)
