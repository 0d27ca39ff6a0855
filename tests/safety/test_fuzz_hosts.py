"""Fuzzed bytes and mutated messages on every subscribed topic crash no host (issue: safety)."""

import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import messages as m
from runtime.inproc import InProcessRuntime
from messages.samples import sample_messages
from perception_host.perception_node import PerceptionNode
from planning_host.planning_node import PlanningHostParams, PlanningNode
from robot_host.robot_node import RobotHostParams, RobotSimNode

FIXTURE = Path(__file__).parents[1] / "planning_host" / "fixtures" / "closed_loop_test_fixture.json"
SAMPLES = sample_messages()


@pytest.fixture(scope="module")
def runtime(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("data")
    shutil.copy(FIXTURE, data_dir / "closed_loop_+00.json")  # a labelled test fixture, not measured data
    nodes = [RobotSimNode(RobotHostParams(depth_rate_hz=2.0)), PerceptionNode(),
             PlanningNode(PlanningHostParams(data_dir=str(data_dir)))]
    rt = InProcessRuntime(nodes)
    rt.run(0.5)
    return rt


def _subscribed(rt):
    return sorted({name for ctx in rt.contexts.values() for name in ctx._subs})


def _handler_errors(rt):
    return {h: {k: v for k, v in c.stats.counters.items() if k.startswith(("handler_errors", "task_errors"))}
            for h, c in rt.contexts.items()}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_bytes_on_every_topic(runtime, data):
    topic = data.draw(st.sampled_from(_subscribed(runtime)))
    payload = data.draw(st.binary(max_size=300))
    runtime.inject(topic, payload)
    assert _handler_errors(runtime) == {h: {} for h in runtime.contexts}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_valid_messages_on_every_topic(runtime, data):
    topic = data.draw(st.sampled_from(_subscribed(runtime)))
    msg = SAMPLES[m.topic(topic).message.SCHEMA]
    wire = bytearray(m.encode(msg, stamp_s=1e6 + data.draw(st.floats(0, 1e3)), seq=data.draw(st.integers(0, 2**31)),
                              source="fuzzer"))
    for _ in range(data.draw(st.integers(1, 4))):
        wire[data.draw(st.integers(0, len(wire) - 1))] = data.draw(st.integers(0, 255))
    runtime.inject(topic, bytes(wire))
    assert _handler_errors(runtime) == {h: {} for h in runtime.contexts}


def _dropped(rt) -> int:
    return sum(v for c in rt.contexts.values() for k, v in c.stats.counters.items() if k.startswith("dropped_malformed"))


def test_hosts_still_run_after_the_fuzzing(runtime):
    # fuzzes on its own (seeded), so it holds whatever ran before it, in any order
    rng = np.random.default_rng(7)
    dropped_before = _dropped(runtime)
    for topic in _subscribed(runtime):
        runtime.inject(topic, rng.integers(0, 256, size=64, dtype=np.uint8).tobytes())
    before = {h: dict(c.stats.counters) for h, c in runtime.contexts.items()}
    runtime.run(runtime.clock.now() + 1.0)
    assert runtime.contexts["robot_host"].stats.counters["tx/state/robot"] > before["robot_host"].get("tx/state/robot", 0)
    assert not runtime.nodes[0].sim.monitor.fallen
    assert _dropped(runtime) >= dropped_before + len(_subscribed(runtime))
    assert _handler_errors(runtime) == {h: {} for h in runtime.contexts}
