"""``fault_response`` figures of a run (hcnav.run.metrics.fault_figures) on synthetic logs."""

import numpy as np
import pytest

from hcnav.run.metrics import cycle_averaged_speed, fault_figures

ODOM_HZ, STATE_HZ = 30.0, 100.0
SWAY_M = 0.04  # sideways pelvis sway, one side per 0.4 s step


def _odom(speed_of_t, t_end_s: float) -> np.ndarray:
    t = np.arange(0.0, t_end_s, 1.0 / ODOM_HZ)
    v = np.array([speed_of_t(ti) for ti in t])
    x = np.concatenate([[0.0], np.cumsum(v[1:] * np.diff(t))])
    y = SWAY_M * np.sin(np.pi * t / 0.4)
    return np.column_stack([t, x, y, np.zeros((len(t), 4))])


def _state(cmd_of_t, t_end_s: float) -> np.ndarray:
    t = np.arange(0.0, t_end_s, 1.0 / STATE_HZ)
    return np.column_stack([t, [cmd_of_t(ti) for ti in t], np.zeros(len(t))])


def test_stepping_in_place_counts_as_stopped_despite_the_sway():
    speed = cycle_averaged_speed(_odom(lambda t: 0.0, 10.0))
    single_step = cycle_averaged_speed(_odom(lambda t: 0.0, 10.0), window_s=0.4)
    assert speed[:, 1].max() < 0.02
    assert single_step[:, 1].max() > 0.15  # one step's displacement includes the sway


def test_kill_then_restart_figures():
    # walks at 0.4 m/s, slows down over [9.5, 10] s, steps in place, walks again 5 s after the restart
    move = lambda t: 0.4 if (t < 9.5 or t >= 20.0) else max(0.0, 0.8 * (10.0 - t))
    cmd = lambda t: 0.4 if t < 9.3 else (max(0.0, 0.4 - (t - 9.3)) if t < 20.0 else 0.4)
    events = [(9.3, "watchdog")]
    applied = [{"action": "kill", "host": "planning_host", "t_s": 9.0},
               {"action": "restart", "host": "planning_host", "t_s": 15.0}]
    kill, restart = fault_figures(_odom(move, 30.0), _state(cmd, 30.0), events, applied, 28.0, True)
    assert kill["speed_at_fault_mps"] == pytest.approx(0.4, abs=0.02)
    assert kill["window_s"] == pytest.approx(6.0)
    assert kill["command_zero_after_s"] == pytest.approx(0.7, abs=0.02)
    # speed zero from 10 s; the 0.8 s trailing window sees it below 0.15 m/s shortly after
    assert 1.0 < kill["stopped_after_s"] < 1.8
    assert kill["watchdog_after_s"] == pytest.approx(0.3)
    assert kill["stale_input_after_s"] is None
    assert restart["goal_after_restart_s"] == pytest.approx(13.0)


def test_a_robot_that_keeps_walking_never_counts_as_stopped():
    applied = [{"action": "kill", "host": "perception_host", "t_s": 5.0}]
    (kill,) = fault_figures(_odom(lambda t: 0.4, 12.0), _state(lambda t: 0.4, 12.0), [], applied, 11.0, False)
    assert kill["stopped_after_s"] is None and kill["command_zero_after_s"] is None
    assert kill["watchdog_after_s"] is None


def test_a_robot_that_stops_then_walks_off_is_not_stopped():
    move = lambda t: 0.0 if 6.0 <= t < 9.0 else 0.4
    applied = [{"action": "kill", "host": "perception_host", "t_s": 5.0}]
    (kill,) = fault_figures(_odom(move, 12.0), _state(lambda t: 0.0, 12.0), [], applied, 11.0, False)
    assert kill["stopped_after_s"] is None
    assert kill["command_zero_after_s"] == 0.0


def test_partition_figures_stop_and_resume():
    # links cut at 9 s for 3 s: watchdog at 9.3 s, command ramps to zero by 9.7 s, walks again 1.5 s
    # after the restore at 12 s
    cmd = lambda t: 0.4 if t < 9.3 else (max(0.0, 0.4 - (t - 9.3)) if t < 13.5 else 0.4)
    move = lambda t: 0.4 if (t < 9.5 or t >= 13.5) else max(0.0, 0.8 * (10.0 - t))
    applied = [{"action": "partition", "host": "planning_host", "t_s": 9.0, "duration_s": 3.0, "end_t_s": 12.0}]
    (cut,) = fault_figures(_odom(move, 20.0), _state(cmd, 20.0), [(9.3, "watchdog")], applied, 19.0, True)
    assert cut["window_s"] == pytest.approx(3.0)
    assert cut["command_zero_after_s"] == pytest.approx(0.7, abs=0.02)
    assert cut["watchdog_after_s"] == pytest.approx(0.3)
    assert cut["resumed_after_s"] == pytest.approx(1.5, abs=0.02)


def test_a_pause_the_robot_never_walked_out_of_has_no_resume():
    applied = [{"action": "pause", "host": "planning_host", "t_s": 5.0, "duration_s": 2.0, "end_t_s": 7.0}]
    (pause,) = fault_figures(_odom(lambda t: 0.0, 12.0), _state(lambda t: 0.0, 12.0), [], applied, 11.0, False)
    assert pause["resumed_after_s"] is None and pause["command_zero_after_s"] == 0.0


def test_hog_figures_say_how_the_robot_answered():
    loop = np.array([[t, 2000 * t, (10 * t if t < 5 else 50 + 200 * (t - 5))] for t in range(0, 21)], dtype=float)
    applied = [{"action": "hog", "host": "", "core": 1, "t_s": 5.0, "duration_s": 10.0, "end_t_s": 15.0}]
    walking = _odom(lambda t: 0.4, 20.0)
    (kept,) = fault_figures(walking, _state(lambda t: 0.4, 20.0), [], applied, 19.0, True, loop)
    assert kept["answer"] == "kept_going" and kept["stopped_by"] is None
    assert kept["walked_m"] == pytest.approx(4.0, abs=0.1)
    assert (kept["control_ticks"], kept["deadline_misses"]) == (20000, 2000)
    assert kept["deadline_miss_share"] == pytest.approx(0.1)
    (stop_go,) = fault_figures(walking, _state(lambda t: 0.4, 20.0), [(7.0, "watchdog"), (8.0, "stale_input")],
                               applied, 19.0, True, loop)
    assert (stop_go["answer"], stop_go["stopped_by"], stop_go["watchdog_events"]) == ("stop_and_go", "watchdog", 1)
    (stopped,) = fault_figures(_odom(lambda t: 0.0, 20.0), _state(lambda t: 0.0, 20.0), [(8.0, "stale_input")],
                               applied, 19.0, False, loop)
    assert (stopped["answer"], stopped["stopped_by"]) == ("stopped", "planner")
    (no_loop,) = fault_figures(walking, _state(lambda t: 0.4, 20.0), [], applied, 19.0, True)
    assert no_loop["deadline_misses"] is None
