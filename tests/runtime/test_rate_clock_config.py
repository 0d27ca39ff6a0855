"""Rate loops, clocks and host configuration files."""

import threading
import time

import pytest

from runtime.clock import ManualClock, SimClock, WallClock
from runtime.config import DEPLOY_DIR, ConfigError, load_host_config, loopback_endpoints, parse_host_config
from runtime.rate import Periodic


def test_overruns_are_counted_and_deadlines_skip_ahead():
    task = Periodic("t", 10.0, lambda now: None)
    task.start(0.0)
    task.finish(0.05)  # on time
    assert (task.next_s, task.overruns) == (pytest.approx(0.1), 0)
    task.finish(0.35)  # ran long: deadlines 0.2 and 0.3 missed
    assert task.overruns == 2
    assert task.next_s == pytest.approx(0.4)


def test_periodic_rejects_bad_rate():
    with pytest.raises(ValueError, match="rate_hz"):
        Periodic("t", 0.0, lambda now: None)


def test_sim_clock_wait_follows_advance():
    clock = SimClock()
    stop = threading.Event()
    threading.Timer(0.05, lambda: clock.advance(2.0, 0.5)).start()
    assert clock.wait_until(1.5, stop)
    assert clock.now() == 2.0 and clock.real_time_factor == 0.5
    clock.advance(1.0)  # never goes back
    assert clock.now() == 2.0


def test_wall_clock_wait_and_stop():
    clock = WallClock()
    stop = threading.Event()
    t0 = time.time()
    assert clock.wait_until(t0 + 0.02, stop)
    assert time.time() >= t0 + 0.02
    stop.set()
    assert not clock.wait_until(t0 + 10.0, stop)


def test_manual_clock_refuses_going_back():
    clock = ManualClock(1.0)
    with pytest.raises(ValueError):
        clock.set(0.5)


def test_shipped_configs_load():
    for host in ("robot_host", "perception_host", "planning_host", "operator"):
        cfg = load_host_config(DEPLOY_DIR / "loopback" / f"{host}.json5")
        assert cfg.host == host
        assert cfg.zenoh["scouting"]["multicast"]["enabled"] is False
        lab = load_host_config(DEPLOY_DIR / "lab" / f"{host}.json5")
        assert lab.host == host


@pytest.mark.parametrize("raw, match", [
    ({"hcnav": {"host": "robot_host"}, "extra": {}}, "unknown key 'extra'"),
    ({"hcnav": {"host": "toaster"}}, "toaster"),
    ({"hcnav": {"host": "robot_host", "clock": "sundial"}}, "sundial"),
    ({"hcnav": {"host": "robot_host", "colour": 1}}, "hcnav.colour"),
    ({"zenoh": {}}, "missing object 'hcnav'"),
    ([], "top level"),
])
def test_bad_configs_name_the_problem(raw, match):
    with pytest.raises(ConfigError, match=match):
        parse_host_config(raw, source="t.json5")


def test_unreadable_config(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{hcnav: {host: ")
    with pytest.raises(ConfigError, match="not valid JSON5"):
        load_host_config(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_host_config(tmp_path / "missing.json5")


def test_loopback_layout():
    listen, connect = loopback_endpoints("perception_host", 30000)
    assert listen == ["tcp/127.0.0.1:30001"]
    assert connect == ["tcp/127.0.0.1:30000", "tcp/127.0.0.1:30002"]
    assert loopback_endpoints("operator", 30000)[0] == []


def test_each_due_task_runs_after_the_messages_that_arrived_while_the_one_before_ran():
    # a 1 Hz task that takes 0.3 s and a 10 Hz task due right after it: odometry that arrived
    # during the slow task reaches the fast one (the node thread delivers it in between)
    from runtime.rate import Periodic
    from runtime.zenoh_runtime import run_due_tasks

    class Clock:
        t = 1.0

        def now(self):
            return self.t

    class Ctx:
        def __init__(self):
            self.inbox, self.delivered, self.seen_by_fast = [], [], None
            self.periodics = [Periodic("slow", 1.0, self.slow, next_s=1.0),
                              Periodic("fast", 10.0, self.fast, next_s=1.0)]

        def slow(self, now_s):
            clock.t += 0.3
            self.inbox.append(("odom", clock.t - 0.01))  # arrives while the slow task runs

        def fast(self, now_s):
            self.seen_by_fast = list(self.delivered)

        def process_inbox(self, timeout_s):
            assert timeout_s == 0.0  # never blocks between tasks
            self.delivered += self.inbox
            self.inbox.clear()

        def _run_periodic(self, task):
            task.callback(clock.now())
            task.finish(clock.now())

    clock, ctx = Clock(), Ctx()
    run_due_tasks(ctx, clock)
    assert ctx.seen_by_fast == [("odom", pytest.approx(1.29))]
