"""The navigator plans on the closed-loop data closed_loop_data.choose_slope picks for the robot's ground slope."""

import json
import shutil

import numpy as np
import pytest

import messages as m
from closed_loop_data import DATA_DIR
from planning_host.navigator import NavInputs, Navigator, Pose, RobotStatus
from planning_host.params import PlanningHostParams


@pytest.fixture(scope="module")
def two_slopes(tmp_path_factory):
    """A data folder with the flat file and the same data relabelled as a +10 deg set (the
    switching logic only needs distinct, valid files)."""
    folder = tmp_path_factory.mktemp("data")
    shutil.copy(DATA_DIR / "closed_loop_+00.json", folder / "closed_loop_+00.json")
    doc = json.loads((DATA_DIR / "closed_loop_+00.json").read_text())
    doc["slope_deg"] = 10.0
    doc["X_cfeas"]["p_cfeas"] = (np.array(doc["X_cfeas"]["p_cfeas"]) * [0.8, 0.8, 1.0]).tolist()
    (folder / "closed_loop_+10.json").write_text(json.dumps(doc))
    return folder


def test_switches_to_the_steeper_slope_past_the_estimates_error_with_hysteresis(two_slopes):
    nav = Navigator(PlanningHostParams(data_dir=str(two_slopes)))
    assert nav.data_error is None and sorted(nav.planner_sets) == [0.0, 10.0]
    nav.set_goal(np.array([5.0, 0.0]))
    flat_local = nav.local
    infos = []
    for measured, expected in ((0.0, 0.0), (4.5, 0.0), (7.5, 10.0), (6.0, 10.0), (2.5, 10.0), (0.5, 0.0)):
        out = nav._follow_slope(NavInputs(0.0, Pose(np.zeros(2), 0.0), RobotStatus(0.95, measured)))
        infos += [e.detail for e in out if e.kind is m.EventKind.INFO]
        assert nav.active_slope_deg == expected, f"at {measured} deg"
        assert nav.data is nav.planner_sets[expected][0]
    assert nav.local is flat_local
    assert [d.split(":")[1].strip()[:25] for d in infos] == ["planning on the +10 deg c", "planning on the +0 deg cl"]


def test_without_switching_only_the_configured_slope_is_loaded(two_slopes):
    nav = Navigator(PlanningHostParams(data_dir=str(two_slopes), slope_switching=False))
    assert list(nav.planner_sets) == [0.0]


def test_a_broken_file_for_another_slope_refuses_goals(two_slopes, tmp_path):
    for name in ("closed_loop_+00.json", "closed_loop_+10.json"):
        shutil.copy(two_slopes / name, tmp_path / name)
    (tmp_path / "closed_loop_-10.json").write_text("{not json")
    nav = Navigator(PlanningHostParams(data_dir=str(tmp_path)))
    assert nav.data is None and "closed_loop_-10.json" in nav.data_error
    events = nav.set_goal(np.array([3.0, 0.0]))
    assert [e.kind for e in events] == [m.EventKind.GOAL_REJECTED] and "closed_loop_-10.json" in events[0].detail
    assert nav.goal is None


def test_a_live_parameter_change_reaches_the_core(two_slopes):
    import dataclasses

    from planning_host.planning_node import PlanningNode

    node = PlanningNode(PlanningHostParams(data_dir=str(two_slopes), slope_switching=False))
    node.apply_params(dataclasses.replace(node.params, goal_tolerance_m=0.8))
    assert node.nav.params.goal_tolerance_m == 0.8 and node.params.goal_tolerance_m == 0.8
    node.nav.set_goal(np.array([0.7, 0.0]))
    grid_cls = np.ones((20, 20), dtype=np.uint8)
    from messages.grid import grid_from_classes
    out = node.nav.global_cycle(NavInputs(0.0, Pose(np.zeros(2), 0.0), RobotStatus(0.95), grid_from_classes(grid_cls)))
    assert [e.kind for e in out.events] == [m.EventKind.GOAL_REACHED]  # 0.7 m away, within the new 0.8 m


def test_the_walked_slope_reads_a_slope_within_a_step_and_drives_the_choice(two_slopes):
    """Stance-foot height (pelvis z less q_z) against distance walked: an 8.3 deg climb with 4 cm
    of pelvis bob reads 8.3 +- 1.5 deg once 0.4 m was walked, and the navigator then plans on the
    10 deg data although the estimator's slope still says 2 deg."""
    import math

    from planning_host.navigator import WalkedSlope

    track = WalkedSlope()
    rng = np.random.default_rng(7)
    tan = math.tan(math.radians(8.3))
    for k in range(40):  # 0.25 m/s at 10 Hz, heading +x
        x = 0.025 * k
        track.add(np.array([x, 0.0]), 0.0, 0.9 + tan * x + 0.02 * math.sin(k * 1.3) + 0.002 * rng.standard_normal(), 0.9)
        if x < 0.39:
            assert track.slope_deg() is None  # not walked far enough yet
    assert track.slope_deg() == pytest.approx(8.3, abs=1.5)
    flat = WalkedSlope()
    for k in range(40):  # crouching from 1.0 to 0.65 m on flat ground: q_z takes the change out
        q_z = 1.0 - 0.35 * min(1.0, k / 20)
        flat.add(np.array([0.025 * k, 0.0]), 0.0, q_z + 0.01 * math.sin(k * 1.3), q_z)
    assert abs(flat.slope_deg()) < 2.0
    nav = Navigator(PlanningHostParams(data_dir=str(two_slopes)))
    nav.walked_slope = track
    nav._follow_slope(NavInputs(0.0, Pose(np.zeros(2), 0.0), RobotStatus(0.9, 2.0)))
    assert nav.active_slope_deg == 10.0
