"""The planning host plans on the closed-loop data of the slope nearest the robot's ground slope."""

import json
import shutil
from types import SimpleNamespace

import numpy as np
import pytest

import messages as m
from planning_host.planning_node import DATA_DIR, PlanningHostParams, PlanningNode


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


class _Latest:
    def __init__(self) -> None:
        self.value = None

    def get(self):
        return self.value


def _state(slope_deg: float) -> m.RobotState:
    return m.RobotState(walking_height_m=0.95, vel_heading_mps=np.zeros(2), yaw_rad=0.0, yaw_rate_radps=0.0,
                        gait_phase=0.0, stance_leg=m.StanceLeg.LEFT, mode=m.ControllerMode.WALKING, fallen=False,
                        last_cmd=np.zeros(4), ground_slope_deg=slope_deg)


def test_switches_to_the_nearest_slope_with_hysteresis(two_slopes):
    node = PlanningNode(PlanningHostParams(data_dir=str(two_slopes)))
    assert node.data_error is None and sorted(node.planner_sets) == [0.0, 10.0]
    events = []
    node.ctx = SimpleNamespace(event=lambda kind, severity, detail: events.append((kind, detail)))
    node.state_in = _Latest()
    flat_local = node.local
    for measured, expected in ((0.0, 0.0), (4.5, 0.0), (7.5, 10.0), (6.0, 10.0), (4.0, 10.0), (2.5, 0.0)):
        node.state_in.value = _state(measured)
        node._follow_slope()
        assert node.active_slope_deg == expected, f"at {measured} deg"
        assert node.data is node.planner_sets[expected][0]
    assert node.local is flat_local
    assert [d.split(":")[1].strip()[:25] for _, d in events] == ["planning on the +10 deg c", "planning on the +0 deg cl"]


def test_without_switching_only_the_configured_slope_is_loaded(two_slopes):
    node = PlanningNode(PlanningHostParams(data_dir=str(two_slopes), slope_switching=False))
    assert list(node.planner_sets) == [0.0]


def test_a_broken_file_for_another_slope_refuses_goals(two_slopes, tmp_path):
    for name in ("closed_loop_+00.json", "closed_loop_+10.json"):
        shutil.copy(two_slopes / name, tmp_path / name)
    (tmp_path / "closed_loop_-10.json").write_text("{not json")
    node = PlanningNode(PlanningHostParams(data_dir=str(tmp_path)))
    assert node.data is None and "closed_loop_-10.json" in node.data_error
