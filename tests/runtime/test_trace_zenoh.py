"""Hop tracing over Zenoh: two host processes on loopback write their hops; one trace joins them."""

import time

import pytest

from runtime.config import loopback_config
from runtime.probe import ProbePublisher, ProbeRecorder
from runtime.spawn import spawn_node, stop_process
from runtime.trace import TRACE_ENV, chrome_trace, load_hops

pytestmark = pytest.mark.serial


def test_each_host_writes_its_hops_on_the_wall_clock_and_flows_join_them(tmp_path, port_base, monkeypatch):
    trace_dir = tmp_path / "trace"
    monkeypatch.setenv(TRACE_ENV, str(trace_dir))  # inherited by the spawned host processes
    started = time.time()
    procs = [spawn_node(ProbeRecorder("perception_host", ["control/cmd"], str(tmp_path / "rec.json")),
                        loopback_config("perception_host", port_base)),
             spawn_node(ProbePublisher("planning_host", {"control/cmd": 20.0}),
                        loopback_config("planning_host", port_base))]
    time.sleep(6.0)  # start-up (imports, discovery) takes seconds on a loaded machine
    assert [stop_process(p) for p in procs] == [0, 0]
    hops = load_hops(sorted(trace_dir.glob("*.hops.json")))
    assert set(hops) == {"perception_host", "planning_host"}
    pubs = [e for e in hops["planning_host"] if e[0] == "pub" and e[4] == "control/cmd"]
    recvs = [e for e in hops["perception_host"] if e[0] == "recv" and e[4] == "control/cmd"]
    assert len(pubs) >= 20 and len(recvs) >= 10
    assert all(started - 1.0 < e[1] < time.time() for e in pubs + recvs)  # UNIX seconds
    sent = {e[5]["seq"]: e[1] for e in pubs}
    lat = [r[1] - sent[r[5]["seq"]] for r in recvs if r[5]["seq"] in sent]
    assert len(lat) == len(recvs) and all(-0.002 < x < 0.5 for x in lat)  # one machine, one clock
    spans = [e for e in hops["planning_host"] if e[0] == "task" and e[4] == "probe/control/cmd"]
    assert all(s[1] <= s[2] for s in spans) and len(spans) >= len(pubs) - 1
    events = chrome_trace(hops, "wall")["traceEvents"]
    flows_out = {e["id"] for e in events if e["ph"] == "s"}
    flows_in = [e["id"] for e in events if e["ph"] == "f"]
    assert len(flows_in) == len(recvs) and set(flows_in) <= flows_out
