"""The in-process runtime: lockstep timing, delivery rules, determinism."""

import random
from dataclasses import dataclass

import numpy as np
import pytest

import messages as m
from runtime.inproc import InProcessRuntime
from runtime.node import Context, Node
from runtime.probe import ProbePublisher


@dataclass
class NoisyTalker(Node):
    """Publishes seeded random commands at 10 Hz."""

    host: str = "planning_host"
    seed: int = 0

    def setup(self, ctx: Context) -> None:
        rng = random.Random(self.seed)
        pub = ctx.publisher("control/cmd")
        ctx.periodic("cmd", 10.0, lambda now: pub.put(m.WalkCommand(rng.uniform(-1, 1), 0.0, 0.9, 0.0)))


class Echoer(Node):
    """Republishes each command's vx as odometry, and counts arrivals."""

    host = "robot_host"

    def setup(self, ctx: Context) -> None:
        self.received = []
        pub = ctx.publisher("state/odom")

        def on_cmd(msg, head):
            self.received.append((ctx.clock.now(), msg.vx_mps, head.seq))
            pub.put(m.Odometry(np.array([msg.vx_mps, 0.0, 1.0]), np.array([1.0, 0, 0, 0]),
                               np.zeros(3), np.zeros(3)))

        ctx.subscribe("control/cmd", on_cmd)


def _run(seed: int):
    echo = Echoer()
    rt = InProcessRuntime([NoisyTalker(seed=seed), echo, ProbePublisher("perception_host", {"map/grid": 1.0})])
    rt.run(5.0)
    return rt, echo


def test_two_runs_give_identical_logs_and_seed_matters():
    rt_a, _ = _run(1)
    rt_b, _ = _run(1)
    rt_c, _ = _run(2)
    assert len(rt_a.log) > 50
    assert rt_a.log == rt_b.log
    assert rt_a.log != rt_c.log


def test_the_message_log_keeps_the_newest_entries_and_can_be_off():
    full, _ = _run(4)
    ring = InProcessRuntime([NoisyTalker(seed=4), Echoer(), ProbePublisher("perception_host", {"map/grid": 1.0})],
                            log_max_entries=20)
    ring.run(5.0)
    assert len(full.log) > 100 and list(ring.log) == list(full.log)[-20:]
    off = InProcessRuntime([NoisyTalker(seed=4), Echoer()], keep_log=False)
    off.run(5.0)
    assert len(off.log) == 0
    with pytest.raises(ValueError, match="log_max_entries"):
        InProcessRuntime([Echoer()], log_max_entries=0)


def test_rates_are_exact_in_simulated_time():
    rt, echo = _run(3)
    times = [t for t, _, _ in echo.received]
    assert len(times) == 51  # t = 0.0, 0.1, ..., 5.0
    assert np.allclose(np.diff(times), 0.1)
    grids = [e for e in rt.log if e.topic == "map/grid"]
    assert len(grids) == 6
    health = [e for e in rt.log if e.topic == "health"]
    assert {e.source for e in health} == {"planning_host", "robot_host", "perception_host"}


def test_malformed_and_stale_messages_are_dropped_and_counted():
    rt, echo = _run(4)
    before = len(echo.received)
    ctx = rt.contexts["robot_host"]
    rt.inject("control/cmd", b"\x93garbage")
    good = m.encode(m.WalkCommand(0.2, 0.0, 0.9, 0.0), stamp_s=100.0, seq=1, source="operator")
    rt.inject("control/cmd", good)
    rt.inject("control/cmd", good)  # duplicate
    older = m.encode(m.WalkCommand(0.3, 0.0, 0.9, 0.0), stamp_s=99.0, seq=2, source="operator")
    rt.inject("control/cmd", older)  # out of order
    nan = bytearray(good)
    rt.inject("control/cmd", m.encode(m.Goal(1.0, 2.0), stamp_s=101.0, seq=3, source="operator"))
    assert ctx.stats.counters["dropped_malformed/control/cmd"] == 2  # garbage + wrong schema
    assert ctx.stats.counters["dropped_stale/control/cmd"] == 2
    assert len(echo.received) == before + 1
    del nan


def test_handler_exception_is_counted_and_host_keeps_running():
    class Fragile(Node):
        host = "perception_host"

        def setup(self, ctx):
            self.calls = 0

            def on_cmd(msg, head):
                self.calls += 1
                raise RuntimeError("boom")

            ctx.subscribe("control/cmd", on_cmd)

    fragile = Fragile()
    rt = InProcessRuntime([NoisyTalker(seed=0), fragile])
    rt.run(1.0)
    assert fragile.calls == 11
    assert rt.contexts["perception_host"].stats.counters["handler_errors/control/cmd"] == 11


def test_killed_host_is_reported_gone():
    seen = []

    class Watcher(Node):
        host = "perception_host"

        def setup(self, ctx):
            ctx.on_hosts(lambda host, alive: seen.append((ctx.clock.now(), host, alive)))

    rt = InProcessRuntime([NoisyTalker(), Watcher()])
    rt.run(1.0)
    rt.kill("planning_host")
    rt.run(2.0)
    assert seen == [(0.0, "planning_host", True), (1.0, "planning_host", False)]
    assert not [e for e in rt.log if e.source == "planning_host" and e.t_s > 1.0]
