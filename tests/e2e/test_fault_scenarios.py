"""End to end with faults: the height-constrained scenario with a host killed or commands lost.

Each test runs ``hcnav run`` and judges the run from its ``result.json``, whose ``fault_response``
section measures, for every kill, how long the robot took to stop (see ``hcnav.run.metrics``):

- ``command_zero_after_s``: the command the robot's gate applies reaches zero speed and stays there;
- ``stopped_after_s``: the pelvis speed averaged over a gait cycle (two steps, 0.8 s, trailing)
  stays below 0.15 m/s.

A walking biped cannot stand still within 1 s of losing its planner: the gate's watchdog needs
0.3 s without a command, the controller then brakes at 1.5 m/s^2 per axis (0.3 s from the
scenario's speeds), and the legs need about two more steps to kill the sideways sway of a diagonal
walk. So the command is checked on the applied command (zero within 0.7 s), and the measured speed
gets a bound of 2.5 s (the command plus two gait cycles, the trailing window included).

The in-process runs are deterministic (lockstep, seed 0). The Zenoh variant is slow (three
processes at real-time factor 0.3, about 3 min wall): ``.venv/bin/pytest -m slow tests/e2e``.
"""

import json
import subprocess
import sys

import pytest

COMMAND_ZERO_MAX_S = 0.7
STOPPED_MAX_S = 2.5
KILL_AT_S = 9.0  # the robot walks at about 0.4 m/s past obstacle 1 towards the arch
RESTART_AFTER_S = 5.0


def _run(tmp_path, *args, timeout_s=1500):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "hcnav.run.main", "height_constrained", *args,
                           "--out", str(out), "--no-record"], capture_output=True, text=True, timeout=timeout_s)
    result_path = out / "result.json"
    assert result_path.exists(), proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc, json.loads(result_path.read_text())


def _summary(result) -> dict:
    return {k: result.get(k) for k in ("outcome", "falls", "collisions", "time_to_goal_s", "min_ground_clearance_m",
                                       "min_ceiling_clearance_m", "fault_response", "real_time_factor")}


def _assert_safe(result) -> None:
    summary = _summary(result)
    print(json.dumps(summary, default=str))  # the figures, in the test log (-s)
    assert result["falls"] == 0 and result["collisions"] == [], summary
    assert result["min_ground_clearance_m"] > 0.0, summary


def _assert_stopped(kill: dict, summary: dict) -> None:
    # precondition: the robot was walking when the host died (over Zenoh on a starved machine the
    # planner may have stopped it already)
    assert kill["speed_at_fault_mps"] > 0.25, summary
    assert kill["command_zero_after_s"] is not None and kill["command_zero_after_s"] <= COMMAND_ZERO_MAX_S, summary
    assert kill["stopped_after_s"] is not None and kill["stopped_after_s"] <= STOPPED_MAX_S, summary


def _kill_restart_planner(tmp_path, *args):
    proc, result = _run(tmp_path, "--fault", f"kill:planning_host@{KILL_AT_S}",
                        "--fault", f"restart:planning_host@{KILL_AT_S + RESTART_AFTER_S}", *args)
    summary = _summary(result)
    _assert_safe(result)
    kill, restart = result["fault_response"]
    assert (kill["action"], kill["host"], restart["action"]) == ("kill", "planning_host", "restart"), summary
    _assert_stopped(kill, summary)
    assert kill["watchdog_after_s"] is not None and kill["watchdog_after_s"] <= 0.45, summary
    assert kill["window_s"] == pytest.approx(RESTART_AFTER_S, abs=0.2), summary
    assert result["success"] and proc.returncode == 0, summary
    assert restart["goal_after_restart_s"] is not None, summary
    return result


def test_planner_killed_robot_stops_restarted_planner_reaches_goal(tmp_path):
    _kill_restart_planner(tmp_path, "--inproc")


def test_perception_killed_planner_stops_robot(tmp_path):
    # 14 s after the goal the run ends as a timeout; the robot must be standing by then. At 10.5 s
    # it walks at about 0.3 m/s past obstacle 1 (at 8 s it was still turning toward it, 0.13 m/s,
    # since it looks before stepping off its heading).
    proc, result = _run(tmp_path, "--inproc", "--fault", "kill:perception_host@10.5", "--time-limit", "14")
    summary = _summary(result)
    _assert_safe(result)
    assert result["outcome"] == "timeout" and not result["success"] and proc.returncode == 1, summary
    (kill,) = result["fault_response"]
    _assert_stopped(kill, summary)
    # the planner stops the robot itself (liveliness), well before the robot's watchdog would
    assert kill["stale_input_after_s"] is not None and kill["stale_input_after_s"] <= 0.15, summary
    assert kill["watchdog_after_s"] is None, summary
    stale = [e for e in result["events"] if e["kind"] == "stale_input" and e["t_s"] >= kill["t_s"]]
    assert stale and stale[0]["detail"] == "stale_input: perception host gone", summary  # outcome: reason


def test_commands_lost_20_percent_reach_goal(tmp_path):
    proc, result = _run(tmp_path, "--inproc", "--fault", "drop:control/cmd=0.2")
    summary = _summary(result)
    _assert_safe(result)
    assert result["success"] and proc.returncode == 0, summary
    dropped = result["host_counters"]["robot_host"].get("dropped_fault/control/cmd", 0)
    received = result["host_counters"]["robot_host"]["rx/control/cmd"]
    assert 0.15 < dropped / (dropped + received) < 0.25, summary


@pytest.mark.slow
@pytest.mark.serial
def test_planner_killed_over_zenoh(tmp_path, port_base):
    result = _kill_restart_planner(tmp_path, "--port-base", str(port_base), "--rtf", "0.3")
    assert result["mode"] == "zenoh"
