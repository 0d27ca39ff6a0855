"""The Zenoh runtime across processes on loopback (own ports per test, multicast scouting off)."""


import json
import os
import signal
import subprocess
import sys
import time

import msgpack
import pytest

import messages as m
from runtime.config import loopback_config, loopback_endpoints
from runtime.probe import ProbePublisher, ProbeRecorder, observed_rate_hz
from runtime.spawn import spawn_node, stop_process
from runtime.zenoh_runtime import declare_publisher, open_session, put

pytestmark = pytest.mark.serial


def _wait_file(path, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size:
            return json.loads(path.read_text())
        time.sleep(0.05)
    raise AssertionError(f"{path} not written")


def test_three_processes_exchange_messages_at_declared_rates(tmp_path, port_base):
    out = tmp_path / "rec.json"
    rates = {"state/odom": 30.0, "state/robot": 100.0, "sensors/depth": 30.0}
    procs = [
        spawn_node(ProbeRecorder("perception_host", [*rates, "control/cmd"], str(out)),
                   loopback_config("perception_host", port_base)),
        spawn_node(ProbePublisher("robot_host", rates), loopback_config("robot_host", port_base)),
        spawn_node(ProbePublisher("planning_host", {"control/cmd": 10.0}),
                   loopback_config("planning_host", port_base)),
    ]
    try:
        time.sleep(5.5)
    finally:
        codes = [stop_process(p) for p in reversed(procs)]
    assert codes == [0, 0, 0]
    report = _wait_file(out)
    for name, rate in {**rates, "control/cmd": 10.0}.items():
        arrivals = report["arrivals"][name]
        assert arrivals and arrivals[-1] - arrivals[0] >= 3.0, name
        observed = observed_rate_hz(arrivals)
        assert abs(observed - rate) <= 0.2 * rate, f"{name}: {observed:.1f} Hz, declared {rate}"
    assert not any(k.startswith("dropped_malformed") for k in report["counters"])
    assert report["latency_s"]["sensors/depth"], "depth frames carry send times"


def test_liveliness_reports_a_killed_host_within_two_seconds(tmp_path, port_base):
    out = tmp_path / "rec.json"
    watcher = spawn_node(ProbeRecorder("perception_host", [], str(out)),
                         loopback_config("perception_host", port_base))
    victim = spawn_node(ProbePublisher("planning_host", {"control/cmd": 10.0}),
                        loopback_config("planning_host", port_base))
    try:
        time.sleep(3.0)
        killed_at = time.time()
        os.kill(victim.pid, signal.SIGKILL)
        victim.join(2.0)
        time.sleep(2.5)
    finally:
        stop_process(victim)
        assert stop_process(watcher) == 0
    seen = _wait_file(out)["hosts_seen"]
    assert [h for _, h, alive in seen if alive] == ["planning_host"]
    gone = [t for t, h, alive in seen if h == "planning_host" and not alive]
    assert gone, f"kill not noticed: {seen}"
    assert gone[0] - killed_at <= 2.0


def test_malformed_bytes_on_the_wire_are_dropped_and_counted(tmp_path, port_base):
    out = tmp_path / "rec.json"
    rec = spawn_node(ProbeRecorder("robot_host", ["control/cmd"], str(out)),
                     loopback_config("robot_host", port_base))
    listen, connect = loopback_endpoints("operator", port_base)
    session = open_session(loopback_config("robot_host", port_base).with_endpoints([], connect).zenoh)
    topic = m.topic("control/cmd")
    pub = declare_publisher(session, topic, topic.key("cassie"))
    try:
        time.sleep(2.0)
        bad_nan = msgpack.packb({"h": ["hcnav.WalkCommand", 1, 1.0, 0, "x"],
                                 "b": {"vx_mps": float("nan"), "vy_mps": 0.0, "qz_m": 0.9,
                                       "yaw_rate_radps": 0.0}})
        for junk in (b"", b"\xff\x00junk", bad_nan):
            put(pub, junk)
            time.sleep(0.1)  # control/cmd is latest-only: back-to-back samples coalesce
        put(pub, m.encode(m.WalkCommand(0.1, 0.0, 0.9, 0.0), stamp_s=2.0, seq=1, source="operator"))
        time.sleep(0.5)
    finally:
        pub.undeclare()
        session.close()
        assert stop_process(rec) == 0
    report = _wait_file(out)
    assert report["counters"].get("dropped_malformed/control/cmd") == 3, report
    assert len(report["arrivals"]["control/cmd"]) == 1


@pytest.mark.parametrize("host", ["robot_host", "perception_host", "planning_host"])
def test_daemon_exits_zero_within_two_seconds_of_sigterm(host, port_base):
    listen, connect = loopback_endpoints(host, port_base)
    proc = subprocess.Popen([sys.executable, "-m", host, "--listen", ",".join(listen),
                             "--connect", ",".join(connect)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(2.0)
    assert proc.poll() is None, proc.stdout.read()
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(5.0)
    assert code == 0
    assert time.monotonic() - t0 <= 2.0
    out = proc.stdout.read()
    assert "stopped" in out or "starting" not in out  # stopped cleanly, or before it had started


def test_daemon_rejects_a_broken_config(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text('{hcnav: {host: "planning_host"}, zenoh: {}, surprise: 1}')
    proc = subprocess.run([sys.executable, "-m", "planning_host", "--config", str(bad)],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert "unknown key 'surprise'" in proc.stderr
