"""The robot host's parameters that shape its threaded 2 kHz loop."""

import sys
import time

import pytest

from robot_host.robot_node import RobotHostParams, RobotSimNode
from runtime.clock import SimClock


class _Ctx:
    """Just what RobotSimNode.setup asks of a runtime context, on a simulation clock."""

    tracer = None

    def __init__(self):
        self.clock = SimClock()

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
        node.setup(_Ctx())
        time.sleep(0.05)  # the loop runs (paced at real time) meanwhile
        assert sys.getswitchinterval() == pytest.approx(0.005 if expected_s is None else expected_s)
        assert node.data.time > 0.0
    finally:
        node.close()
        sys.setswitchinterval(before)
