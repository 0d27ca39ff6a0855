"""Every fault of docs/faults.md over Zenoh at real time: three host processes on loopback (own
ports), ``--rtf 1.0``, in the short corridor test world (scenarios/test/corridor.toml: about 20 s of
walking), judged from ``result.json`` (``fault_response``, ``hcnav.run.metrics.fault_figures``).

Five runs, each under a minute of wall time on an unloaded 2-core machine, in the serial phase:

- the planner killed and restarted: the robot's watchdog stops it, the new planner takes it to the goal;
- perception killed and restarted: the planner stops the robot (liveliness), resumes on the new map;
- the planner's network links cut for 3 s (``partition``: a relay turned black hole, Zenoh's 1 s lease
  notices): the robot stops on its watchdog and walks on to the goal once the links are back;
- the planner process paused for 2 s (SIGSTOP): the same;
- 20 % of the commands lost and the rest 100 ms late, with odometry drift: the goal is reached.

Every run: no fall, no collision, positive ground clearance.

The applied command (the controller's rate-limited target, ``state/robot`` ``last_cmd``) must be
zero within ``COMMAND_ZERO_MAX_S`` = 0.7 s of a kill, pause or partition: the gate's watchdog trips
0.3 s after the last command (the planner's own stop comes sooner when perception dies) and the
controller brakes vx and vy at 1.5 m/s^2 each (``ControllerConfig.brake_accel_limit_mps2``), 0.2-0.3 s
from the corridor's 0.3-0.45 m/s.

The robot must be walking when the fault comes (``speed_at_fault_mps`` > 0.2, checked as a
precondition): on a machine so loaded that the planner has not started it by then, the run says so
rather than passing for the wrong reason.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.serial

WORLD = Path(__file__).resolve().parents[2] / "scenarios" / "test" / "corridor.toml"
COMMAND_ZERO_MAX_S = 0.7
# walking when the fault comes: well above stepping in place (under 0.08 m/s settled, counted as
# stopped below 0.15 m/s); the robot walks at 0.30-0.46 m/s 11-20 s in the corridor at real time
WALKING_MPS = 0.2
WATCHDOG_MAX_S = 0.45
STOPPED_MAX_S = 2.5
# the robot starts walking about 1 s after the planning host's first global cycle, which comes
# about 2.3 s after the simulation's start (the simulation waits for the hosts to be up,
# docs/run.md; 5-9 s in before), and walks the corridor in about 16 s: at 14 s it walks with
# about 3 m to go, and a start as late as before would still find it walking
FAULT_AT_S = 14.0
RESTART_AFTER_S = 4.0
# After a restart a loaded machine's planner can take 35-70 s to walk the last 5 m (it flaps between
# planning and "odometry older than 0.2 s", docs/faults.md); 20 s on a quiet one.
RESTART_LIMIT_S = 120


def _run(tmp_path, port_base, *faults, time_limit_s=90):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "hcnav.run.main", str(WORLD), "--rtf", "1.0", "--port-base", str(port_base),
            "--out", str(out), "--no-record", "--time-limit", str(time_limit_s)]
    for spec in faults:
        args += ["--fault", spec]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300)
    result_path = out / "result.json"
    assert result_path.exists(), proc.stdout[-2000:] + proc.stderr[-3000:]
    result = json.loads(result_path.read_text())
    summary = {k: result.get(k) for k in ("outcome", "falls", "collisions", "time_to_goal_s", "min_ground_clearance_m",
                                          "fault_response", "real_time_factor", "robot_loop")}
    print(json.dumps(summary, indent=1, default=str))  # the figures, in the test log
    assert result["mode"] == "zenoh", summary
    assert result["falls"] == 0 and result["collisions"] == [], summary
    assert result["min_ground_clearance_m"] > 0.0, summary
    assert result["success"] and proc.returncode == 0, summary
    return result, summary


def _assert_stops(row: dict, summary: dict) -> None:
    assert row["speed_at_fault_mps"] is not None and row["speed_at_fault_mps"] > WALKING_MPS, (
        "precondition: the robot was not walking when the fault came", summary)
    assert row["command_zero_after_s"] is not None and row["command_zero_after_s"] <= COMMAND_ZERO_MAX_S, summary


def test_planner_killed_and_restarted_at_real_time(tmp_path, port_base):
    result, summary = _run(tmp_path, port_base, f"kill:planning_host@{FAULT_AT_S}",
                           f"restart:planning_host@{FAULT_AT_S + RESTART_AFTER_S}", time_limit_s=RESTART_LIMIT_S)
    kill, restart = result["fault_response"]
    assert (kill["action"], restart["action"]) == ("kill", "restart"), summary
    _assert_stops(kill, summary)
    assert kill["watchdog_after_s"] is not None and kill["watchdog_after_s"] <= WATCHDOG_MAX_S, summary
    assert kill["stopped_after_s"] is not None and kill["stopped_after_s"] <= STOPPED_MAX_S, summary
    assert restart["goal_after_restart_s"] is not None, summary


def test_perception_killed_and_restarted_at_real_time(tmp_path, port_base):
    result, summary = _run(tmp_path, port_base, f"kill:perception_host@{FAULT_AT_S}",
                           f"restart:perception_host@{FAULT_AT_S + RESTART_AFTER_S}", time_limit_s=RESTART_LIMIT_S)
    kill, restart = result["fault_response"]
    _assert_stops(kill, summary)
    # the planner stops the robot itself on the perception host's liveliness token going away
    assert kill["stale_input_after_s"] is not None and kill["stale_input_after_s"] <= 0.5, summary
    assert kill["stopped_after_s"] is not None and kill["stopped_after_s"] <= STOPPED_MAX_S, summary
    assert restart["goal_after_restart_s"] is not None, summary


def _stops_and_resumes(result: dict, summary: dict, action: str, duration_s: float) -> None:
    (row,) = result["fault_response"]
    assert row["action"] == action, summary
    _assert_stops(row, summary)
    assert row["watchdog_after_s"] is not None and row["watchdog_after_s"] <= WATCHDOG_MAX_S, summary
    assert row["window_s"] == pytest.approx(duration_s, abs=0.5), summary
    assert row["resumed_after_s"] is not None, summary  # walks again once the planner is back


def test_planner_partitioned_for_3_s_at_real_time(tmp_path, port_base):
    result, summary = _run(tmp_path, port_base, f"partition:planning_host@{FAULT_AT_S}+3")
    _stops_and_resumes(result, summary, "partition", 3.0)


def test_planner_paused_for_2_s_at_real_time(tmp_path, port_base):
    result, summary = _run(tmp_path, port_base, f"pause:planning_host@{FAULT_AT_S}+2")
    _stops_and_resumes(result, summary, "pause", 2.0)


def test_lossy_late_commands_and_odometry_drift_at_real_time(tmp_path, port_base):
    result, summary = _run(tmp_path, port_base, "drop:control/cmd=0.2", "delay:control/cmd=0.1", "drift:0.01")
    robot = result["host_counters"]["robot_host"]  # from its last health report, up to 1 s old
    dropped, received = robot.get("dropped_fault/control/cmd", 0), robot["rx/control/cmd"]
    assert 0.1 < dropped / (dropped + received) < 0.3, (robot, summary)
    age = result["command_age_s"]
    assert age is not None and age["p50"] >= 0.1, summary  # every applied command is at least 100 ms old
