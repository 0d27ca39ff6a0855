"""``hcnav goal --cancel`` on the planning host: the robot walking to its goal in the overhang world
(every host in one process) gets a cancel at 3.5 s; the planner stops it in place with one
``goal_cancelled`` event, sends only stop commands after it, and a new goal (the same one) starts
it walking again."""

from pathlib import Path

import numpy as np
import pytest

import messages as m
from runtime.inproc import InProcessRuntime

from hcnav.run.runner import RunOptions, host_params
from hcnav.run.supervisor import Supervisor
SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "test" / "overhang.toml"

CANCEL_AT_S, RESUME_AT_S, END_S = 3.5, 6.0, 8.0


def _goal(msg: m.Goal, t_s: float, seq: int) -> bytes:
    return m.encode(msg, stamp_s=t_s, seq=seq, source="operator-cli")


@pytest.fixture(scope="module")
def cancelled_run():
    from perception_host.perception_node import PerceptionHostParams, PerceptionNode
    from planning_host.planning_node import PlanningHostParams, PlanningNode
    from robot_host.robot_node import RobotHostParams, RobotSimNode, resolve_scenario

    scenario = resolve_scenario(str(SCENARIO))
    params = host_params(RunOptions(scenario=str(SCENARIO), out=None, inproc=True), scenario)
    robot = params["robot_host"]
    sup = Supervisor(scenario.goal_xy_m, time_limit_s=60.0, send_goal_at_s=0.5)
    planner = PlanningNode(PlanningHostParams.from_dict(params["planning_host"]))
    live = InProcessRuntime([
        RobotSimNode(RobotHostParams.from_dict({**robot, "start_offset": tuple(robot["start_offset"])})),
        PerceptionNode(PerceptionHostParams.from_dict(params["perception_host"])), planner, sup])
    live.run(CANCEL_AT_S)
    moving_before = max(abs(c[1]) for c in sup.log.commands)
    live.inject("nav/goal", _goal(m.Goal.cancel_current(), CANCEL_AT_S, 1))
    outcome_after_cancel = planner.outcome.value
    live.run(RESUME_AT_S)
    live.inject("nav/goal", _goal(m.Goal.cancel_current(), RESUME_AT_S, 2))  # nothing left to cancel
    live.inject("nav/goal", _goal(m.Goal(x_m=float(scenario.goal_xy_m[0]), y_m=float(scenario.goal_xy_m[1])),
                                  RESUME_AT_S, 3))
    live.run(END_S)
    live.close()
    return sup.log, moving_before, outcome_after_cancel


def test_the_cancel_stops_the_robot_in_place_with_one_event(cancelled_run):
    log, moving_before, outcome = cancelled_run
    assert moving_before > 0.1 and outcome == "cancelled"
    cancelled = [(t, e) for t, e in log.events if e.kind is m.EventKind.GOAL_CANCELLED]
    assert len(cancelled) == 1
    t, event = cancelled[0]
    assert t == pytest.approx(CANCEL_AT_S, abs=0.01) and event.detail.startswith("goal (4.00, 0.00) cancelled")
    cmds = np.array(log.commands)
    after = cmds[(cmds[:, 0] >= CANCEL_AT_S) & (cmds[:, 0] < RESUME_AT_S)]
    # the stop command at once, then one every reactive cycle (10 Hz): zero speeds and turn rate,
    # the walking height kept
    assert after[0, 0] == pytest.approx(CANCEL_AT_S, abs=1e-6) and len(after) >= 20
    assert np.all(after[:, [1, 2, 4]] == 0.0)
    assert np.ptp(after[:, 3]) < 1e-9
    # over two gait cycles (1.6 s, the sway cancels): walking before the cancel, in place after it
    odom = np.array(log.odom)

    def moved(t0, t1):
        xy = [odom[np.argmin(np.abs(odom[:, 0] - t)), 1:3] for t in (t0, t1)]
        return float(np.hypot(*(xy[1] - xy[0])))

    before, after_stop = moved(CANCEL_AT_S - 1.6, CANCEL_AT_S), moved(RESUME_AT_S - 1.6, RESUME_AT_S)
    assert before > 0.3 and after_stop < 0.1, (before, after_stop)


def test_a_cancel_without_a_goal_says_so_and_a_new_goal_walks_again(cancelled_run):
    log, _, _ = cancelled_run
    nothing = [e for t, e in log.events if e.kind is m.EventKind.INFO and e.detail == "cancel: no goal to cancel"]
    assert len(nothing) == 1
    cmds = np.array(log.commands)
    resumed = cmds[cmds[:, 0] > RESUME_AT_S + 1.0]
    assert len(resumed) and np.abs(resumed[:, 1]).max() > 0.1
