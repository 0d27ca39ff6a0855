"""The global cycle in two halves around its local solve (``global_prepare`` / ``global_commit``),
so a host can solve on another thread while its reactive cycle goes on."""

import numpy as np
import pytest

from messages import CellClass
from messages.grid import grid_from_classes
from planning_host.navigator import GlobalOutput, LocalSolve, NavInputs, Navigator, Outcome, Pose, RobotStatus
from planning_host.params import PlanningHostParams


@pytest.fixture(scope="module")
def nav():
    return Navigator(PlanningHostParams(slope_switching=False))


def _inputs(t, xy):
    grid = grid_from_classes(np.full((60, 100), CellClass.FREE, dtype=np.uint8), resolution_m=0.1, stamp_s=t)
    return NavInputs(t, Pose(np.asarray(xy, dtype=float), 0.0), RobotStatus(0.95, 0.0), grid)


def test_the_reactive_cycle_runs_on_the_last_local_plan_while_the_next_is_solved(nav):
    nav.cancel()
    nav.set_goal(np.array([8.0, 3.0]))
    first = nav.global_cycle(_inputs(0.0, [1.0, 3.0]))
    assert first.local_plan is not None and nav.local_plan is first.local_plan
    job = nav.global_prepare(_inputs(1.0, [1.2, 3.0]))
    assert isinstance(job, LocalSolve)
    during = nav.reactive_cycle(_inputs(1.05, [1.2, 3.0]))   # the solve is under way
    assert during.command is not None and during.command[0] > 0.05
    assert nav.local_plan is first.local_plan
    out = nav.global_commit(job, job.solve())
    assert out.local_plan is not None and nav.local_plan is out.local_plan is not first.local_plan
    assert out.path is not None and nav.outcome is Outcome.PLANNING


@pytest.mark.parametrize("meanwhile", ["new_goal", "cancel"])
def test_a_solve_whose_goal_changed_meanwhile_is_dropped(nav, meanwhile):
    nav.cancel()
    nav.set_goal(np.array([8.0, 3.0]))
    job = nav.global_prepare(_inputs(0.0, [1.0, 3.0]))
    assert isinstance(job, LocalSolve)
    if meanwhile == "new_goal":
        nav.set_goal(np.array([8.0, 1.0]))
    else:
        nav.cancel_goal()
    assert nav.global_commit(job, job.solve()) == GlobalOutput()
    assert nav.local_plan is None


def test_nothing_to_solve_is_a_finished_output(nav):
    nav.cancel()
    assert nav.global_prepare(_inputs(0.0, [1.0, 3.0])) == GlobalOutput()   # no goal
    nav.set_goal(np.array([1.1, 3.0]))
    done = nav.global_prepare(_inputs(0.0, [1.0, 3.0]))                   # already there
    assert isinstance(done, GlobalOutput) and nav.outcome is Outcome.GOAL_REACHED
