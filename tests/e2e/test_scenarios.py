"""End to end: paper scenarios reach their goal with no fall and no collision.

The height-constrained space runs as three host processes over Zenoh (serial part of the suite:
it wants the machine to itself); two more scenarios run in one process. They use the committed
closed-loop data (closed_loop_data/data) measured by ``hcnav characterize``.
"""

import json
import subprocess
import sys

import pytest


def _run(tmp_path, *args, timeout_s=1500):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "hcnav.run.main", *args, "--out", str(out)],
                          capture_output=True, text=True, timeout=timeout_s)
    result_path = out / "result.json"
    assert result_path.exists(), proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc, json.loads(result_path.read_text()), out


def _assert_success(proc, result, out):
    summary = {k: result.get(k) for k in ("outcome", "falls", "collisions", "time_to_goal_s",
                                          "min_ground_clearance_m", "min_ceiling_clearance_m", "real_time_factor")}
    assert result["success"], summary
    assert result["falls"] == 0 and result["collisions"] == [], summary
    assert result["min_ground_clearance_m"] > 0.0, summary
    assert proc.returncode == 0
    assert result["share_commands_in_X_cfeas"] > 0.95, summary
    assert (out / "speeds_height.png").stat().st_size > 20_000
    assert (out / "topdown.png").stat().st_size > 20_000


@pytest.mark.serial
def test_height_constrained_over_zenoh(tmp_path, port_base):
    proc, result, out = _run(tmp_path, "height_constrained", "--port-base", str(port_base), "--rtf", "0.3")
    _assert_success(proc, result, out)
    assert result["mode"] == "zenoh"
    assert result["min_ceiling_clearance_m"] is not None and result["min_ceiling_clearance_m"] > 0.0
    assert (out / "messages.mcap").stat().st_size > 100_000


@pytest.mark.parametrize("scenario", ["maze_2d", "sim_validation"])
def test_scenario_in_process(tmp_path, scenario):
    proc, result, out = _run(tmp_path, scenario, "--inproc", "--no-record")
    _assert_success(proc, result, out)
    assert result["mode"] == "inproc"
    # latency-faithful by default: the planners cost their budgets, the robot saw old commands
    assert result["compute_delay"]["tasks_s"]["planning_host/reactive"] == 0.02
    age = result["command_age_s"]
    assert age["count"] > 100 and 0.02 <= age["p50"] <= age["p99"] <= age["max"] < 0.06, age
    loop = result["robot_loop"]
    assert loop["ticks"] == pytest.approx(result["sim_time_s"] * 2000, rel=0.01)
    assert loop["deadline_miss_share"] is None  # lockstep: no deadlines
