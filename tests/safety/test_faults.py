"""Fault specs, and receiver-side drop and delay in the shared delivery path."""

import pytest

import messages as m
from runtime.faults import FaultError, ReceiverFaults, parse_faults
from runtime.inproc import InProcessRuntime
from runtime.node import Node


def test_fault_specs_parse_and_bad_ones_say_why():
    plan = parse_faults(["kill:planning_host@20", "restart:planning_host@25", "drop:control/cmd=0.2",
                         "delay:state/odom=0.1", "drift:0.01", "pause:perception_host@3+2"])
    assert [(f.action, f.host, f.at_s) for f in plan.host_faults] == [
        ("pause", "perception_host", 3.0), ("kill", "planning_host", 20.0), ("restart", "planning_host", 25.0)]
    assert plan.drop == {"control/cmd": 0.2} and plan.delay == {"state/odom": 0.1} and plan.odom_drift == 0.01
    for bad, words in (("kill:toaster@1", "HOST"), ("drop:nope=0.1", "TOPIC"), ("drop:control/cmd=2", "outside"),
                       ("pause:robot_host@3", r"T\+D"), ("bogus", "KIND")):
        with pytest.raises(FaultError, match=words):
            parse_faults([bad])


class Talker(Node):
    host = "planning_host"

    def setup(self, ctx):
        pub = ctx.publisher("control/cmd")
        ctx.periodic("cmd", 100.0, lambda now: pub.put(m.WalkCommand(0.1, 0.0, 0.9, 0.0)))


class Listener(Node):
    host = "robot_host"

    def setup(self, ctx):
        self.arrivals = []
        ctx.subscribe("control/cmd", lambda msg, head: self.arrivals.append((ctx.clock.now(), head.stamp_s)))


def test_drop_share_is_close_to_the_spec_and_seeded():
    counts = []
    for _ in range(2):
        listener = Listener()
        rt = InProcessRuntime([Talker(), listener], health_rate_hz=None)
        rt.contexts["robot_host"].install_faults(ReceiverFaults({"control/cmd": 0.2}, {}, seed=4))
        rt.run(20.0)
        counts.append(len(listener.arrivals))
    assert counts[0] == counts[1]
    assert 0.75 * 2001 < counts[0] < 0.85 * 2001


def test_delay_delivers_late_and_in_order():
    listener = Listener()
    rt = InProcessRuntime([Talker(), listener], health_rate_hz=None)
    rt.contexts["robot_host"].install_faults(ReceiverFaults({}, {"control/cmd": 0.25}, seed=0))
    rt.run(2.0)
    lags = [arrived - stamp for arrived, stamp in listener.arrivals]
    assert len(lags) > 150
    assert min(lags) >= 0.25 - 1e-9 and max(lags) <= 0.25 + 0.005 + 1e-9
    stamps = [s for _, s in listener.arrivals]
    assert stamps == sorted(stamps)
