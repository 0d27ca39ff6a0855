"""``Context.offload``: long work off the node's thread, its result back on it."""

import threading
import time

from runtime.clock import ManualClock, WallClock
from runtime.node import Context
from runtime.zenoh_runtime import ZenohContext


def _drain(ctx, until, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not until() and time.monotonic() < deadline:
        ctx.process_inbox(0.05)
    assert until(), "the offloaded work's result never came back"


def test_offloaded_work_runs_on_a_worker_and_its_result_comes_back_on_the_node_thread():
    ctx = ZenohContext(None, "planning_host", "biped", WallClock(), health_rate_hz=None)
    release, seen = threading.Event(), {}

    def work():
        seen["work"] = threading.current_thread().name
        assert release.wait(5.0)
        return 42

    def done(result):
        seen["done"] = (threading.current_thread().name, result)

    assert ctx.offload("local_solve", work, done)
    assert ctx.offloading("local_solve")
    assert not ctx.offload("local_solve", work, done), "a second run while the first is under way"
    ctx.process_inbox(0.1)          # the node thread goes on meanwhile
    assert "done" not in seen
    release.set()
    time.sleep(0.2)                 # the work is over, its result not yet taken in
    assert ctx.offloading("local_solve"), "under way until the node thread has taken the result in"
    _drain(ctx, lambda: "done" in seen)
    assert seen["work"] == "offload-local_solve"
    assert seen["done"] == (threading.current_thread().name, 42)
    assert not ctx.offloading("local_solve")
    assert ctx.offload("local_solve", lambda: 7, lambda r: seen.__setitem__("again", r))
    _drain(ctx, lambda: "again" in seen)
    assert seen["again"] == 7


def test_offloaded_work_that_fails_is_counted_and_the_next_runs():
    ctx = ZenohContext(None, "planning_host", "biped", WallClock(), health_rate_hz=None)
    calls = []

    def boom():
        raise RuntimeError("solver exploded")

    assert ctx.offload("local_solve", boom, calls.append)
    _drain(ctx, lambda: ctx.stats.counters.get("task_errors/local_solve") == 1)
    assert calls == [] and not ctx.offloading("local_solve")
    assert ctx.offload("local_solve", lambda: 1, lambda r: 1 / 0)   # a result handler that fails
    _drain(ctx, lambda: ctx.stats.counters.get("task_errors/local_solve") == 2)
    assert ctx.offload("local_solve", lambda: 2, calls.append)
    _drain(ctx, lambda: calls == [2])


def test_in_process_offload_runs_in_the_call():
    ctx = Context("planning_host", "biped", ManualClock(), health_rate_hz=None)
    got = []
    assert ctx.offload("local_solve", lambda: threading.current_thread().name, got.append)
    assert got == [threading.current_thread().name] and not ctx.offloading("local_solve")
    assert ctx.offload("local_solve", lambda: 1 / 0, got.append)
    assert ctx.stats.counters["task_errors/local_solve"] == 1 and len(got) == 1
    assert ctx.offload("local_solve", lambda: 1, lambda r: 1 / 0)   # a result handler that fails
    assert ctx.stats.counters["task_errors/local_solve"] == 2
