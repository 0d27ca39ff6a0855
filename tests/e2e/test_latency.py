"""End to end, in one process: a traced, latency-faithful run of the real hosts.

The overhang test world (scenarios/test/overhang.toml), 4 s after the goal: the trace and its
waterfall, the command ages the robot host measured, each against the compute budgets of the run.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hcnav.run.waterfall import STAGES

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "test" / "overhang.toml"


@pytest.fixture(scope="module")
def traced_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("traced") / "run"
    proc = subprocess.run([sys.executable, "-m", "hcnav.run.main", str(SCENARIO), "--inproc", "--trace",
                           "--no-record", "--time-limit", "4", "--out", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert (out / "result.json").exists(), proc.stdout[-2000:] + proc.stderr[-3000:]
    return json.loads((out / "result.json").read_text()), out


def test_commands_carry_their_state_stamp_and_the_robot_reports_their_age(traced_run):
    result, _ = traced_run
    age = result["command_age_s"]
    # odometry at 30 Hz is at most 1/30 s old at the tick, + the 20 ms reactive budget + <= 0.5 ms hand-off
    assert age["count"] >= 20 and 0.02 <= age["p50"] <= age["max"] <= 0.02 + 1 / 30 + 0.0006, age


def test_trace_file_is_chrome_trace_json_with_every_host_and_hop_kind(traced_run):
    _, out = traced_run
    doc = json.loads((out / "trace.json").read_text())
    events = doc["traceEvents"]
    assert doc["otherData"]["clock"] == "sim"
    hosts = {e["args"]["name"] for e in events if e["ph"] == "M" and e["name"] == "process_name"}
    assert hosts == {"robot_host", "perception_host", "planning_host", "operator"}
    assert {"publish", "receive", "task", "handler", "mark"} <= {e.get("cat") for e in events}
    local = [e["dur"] for e in events if e["ph"] == "X" and e["name"] == "global"]
    # the budget (us) when it planned; free while it had no goal yet
    assert local.count(160_000) >= 3 and set(local) <= {0.0, 160_000}


def test_waterfall_has_every_stage_and_the_budgets_show_in_them(traced_run):
    result, out = traced_run
    summary = json.loads((out / "waterfall.json").read_text())
    assert summary["count"] >= 10 and list(summary["stages"]) == list(STAGES)
    st = summary["stages"]
    assert st["depth -> voxels"]["p50"] >= 12.0 - 1e-6  # integration budget, ms
    assert st["grid -> local plan"]["p50"] >= 160.0 - 1e-6  # the local plan's budget
    assert st["reactive plan -> command"]["p99"] == pytest.approx(0.0, abs=1e-6)  # same tick
    assert st["command -> robot"]["p99"] == pytest.approx(0.0, abs=1e-6)  # in-process: no transport
    assert st["robot -> applied"]["p99"] <= 0.5 + 1e-6  # the next 2 kHz tick
    assert sum(s["share"] for s in st.values()) == pytest.approx(1.0)
    assert (out / "waterfall.png").stat().st_size > 10_000
    assert result["trace"]["chains"] == summary["count"]
