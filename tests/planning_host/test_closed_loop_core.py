"""The navigator core as shipped, in an idealised loop (tests/planning_host/core_loop.py): A* ->
local goal -> local map -> local -> reactive -> command, the robot doing exactly what it is told."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from messages import CellClass
from messages.grid import grid_from_classes
from planning_host.navigator import Navigator, Outcome
from planning_host.params import PlanningHostParams

from tests.planning_host.core_loop import drive

FREE, OBS, HC = CellClass.FREE, CellClass.OBSTACLE, CellClass.HEIGHT_CONSTRAINED


@pytest.fixture(scope="module")
def nav_factory():
    navs = {}

    def make(**kw):
        key = tuple(sorted(kw.items()))
        if key not in navs:
            navs[key] = Navigator(PlanningHostParams(slope_switching=False, **kw))
        navs[key].cancel(forget_walls=True)
        return navs[key]
    return make


def _arch_world(res: float):
    """A box ahead, then a wall across with a 2 m wide arch (admissible 0.8 m), on ``res`` cells."""
    n = int(round(1.0 / res))
    cls = np.full((8 * 2 * n, 15 * 2 * n), FREE, dtype=np.uint8)
    h = np.full(cls.shape, np.inf, dtype=np.float32)
    # box: x in [2.0, 2.5], y in [-1, 1]; wall: x in [7, 8.5]; arch: y in [-1, 1]
    xs = -1.0 + (np.arange(cls.shape[1]) + 0.5) * res
    ys = -4.0 + (np.arange(cls.shape[0]) + 0.5) * res
    X, Y = np.meshgrid(xs, ys)
    cls[(X > 2.0) & (X < 2.5) & (np.abs(Y) < 1.0)] = OBS
    wall = (X > 7.0) & (X < 8.5)
    cls[wall] = OBS
    cls[wall & (np.abs(Y) < 1.0)] = HC
    h[cls == HC] = 0.8
    h[cls == OBS] = 0.0
    return grid_from_classes(cls, admissible_height_m=h, origin_xy_m=(-1.0, -4.0), resolution_m=res), X, Y


@pytest.mark.parametrize("res, solver", [(0.5, "ipopt"), (0.1, "ipopt"), (0.5, "sqp_piqp")])
def test_walks_around_a_box_and_crouches_under_an_arch_to_the_goal(nav_factory, monkeypatch, res, solver):
    grid, X, Y = _arch_world(res)
    nav = nav_factory() if solver == PlanningHostParams().solver else nav_factory(solver=solver)
    solved_by = []
    planner = nav.reactive
    plan = planner.plan
    monkeypatch.setattr(planner, "plan", lambda *a, **k: solved_by.append((p := plan(*a, **k)).solver) or p)
    goal = np.array([12.0, 0.0])
    out = drive(nav, grid, [0.0, 0.0], goal, duration_s=60.0)
    assert np.hypot(*(out.xy - goal)) < 0.5, f"stopped at {out.xy} after {out.t_s:.1f} s"
    assert nav.outcome in (Outcome.PLANNING, Outcome.GOAL_REACHED)
    trail = np.array(out.trail)
    obstacle_xy = np.stack([X[grid.cell_class == OBS], Y[grid.cell_class == OBS]], axis=1)
    # clearance from every obstacle cell's square: the planners' l4 square of radius
    # r = r_obs + r_robot + s_obs reaches 2^(-1/4) r along a diagonal, so past a cell's corner the
    # l-inf clearance is 2^(-1/4) r - r_obs (0.29 m on 0.1 m cells, 0.25 m on 0.5 m ones; r_robot
    # on a cell's side), less 1 cm of tracking slack
    p = nav.params
    bound = 2 ** -0.25 * (res / 2 + p.r_robot_m + p.s_obs_m) - res / 2 - 0.01
    d = np.abs(trail[:, None, 1:3] - obstacle_xy[None]) - res / 2
    l_inf = np.max(np.maximum(d, 0.0), axis=2).min(axis=1)
    assert l_inf.min() >= bound, f"came {l_inf.min():.2f} m from an obstacle cell (bound {bound:.3f} m)"
    under = (trail[:, 1] > 7.0) & (trail[:, 1] < 8.5)
    assert under.any() and trail[under, 3].max() <= 0.8 - 0.05 + 1e-6  # below the arch less s_h
    assert all(valid for _, _, valid in out.commands[5:])
    assert len(nav.solve_times_s["reactive"]) <= 1000  # bounded statistics
    if solver == "sqp_piqp":  # warm starts by the SQP, the rare one it cannot finish by IPOPT
        assert solved_by.count("sqp") >= 0.95 * len(solved_by), {s: solved_by.count(s) for s in set(solved_by)}


def test_each_robot_plans_for_its_own_body():
    """Cassie's legs stay under its hips when it crouches: no knee point ahead. ``hcnav run
    --robot`` and the planning daemon's ``--robot`` (which ``hcnav up --robot`` passes) apply it;
    a run's own ``--planner`` overrides still win."""
    from hcnav.run.runner import RunOptions, host_params
    from planning_host.params import for_robot
    from robot_host.robot_node import resolve_scenario
    from robot_host.robots import robot_of

    base = PlanningHostParams()
    assert base.knee_radius_m > 0.0  # the biped's crouched knees
    assert for_robot(base, "cassie").knee_radius_m == 0.0
    # hcnav up passes the robot behind a backend (robot_of); "sim" leaves it to the config
    assert for_robot(base, robot_of("cassie-udp:127.0.0.1:25000")).knee_radius_m == 0.0
    assert for_robot(base, robot_of("udp:127.0.0.1:9000")) == for_robot(base, "biped") == base
    # Cassie keeps IPOPT (ROBOT_SOLVERS) unless another solver than the default was chosen
    assert base.solver == "sqp_piqp" and for_robot(base, "cassie").solver == "ipopt"
    assert for_robot(dataclasses.replace(base, solver="sqp"), "cassie").solver == "sqp"
    assert robot_of("sim") is None
    with pytest.raises(ValueError, match="no body for robot"):
        for_robot(base, "atlas")
    scenario_file = "sim_validation"
    scenario = resolve_scenario(scenario_file)
    cassie = host_params(RunOptions(scenario=str(scenario_file), out=Path("."), robot="cassie"), scenario)
    assert cassie["planning_host"]["knee_radius_m"] == 0.0
    biped = host_params(RunOptions(scenario=str(scenario_file), out=Path(".")), scenario)
    assert "knee_radius_m" not in biped["planning_host"]
    chosen = host_params(RunOptions(scenario=str(scenario_file), out=Path("."), robot="cassie",
                                    planning_overrides=(("knee_radius_m", 0.05),)), scenario)
    assert chosen["planning_host"]["knee_radius_m"] == 0.05
    assert cassie["planning_host"]["solver"] == "ipopt" and "solver" not in biped["planning_host"]
    picked = host_params(RunOptions(scenario=str(scenario_file), out=Path("."), robot="cassie",
                                    planning_overrides=(("solver", "sqp_piqp"),)), scenario)
    assert picked["planning_host"]["solver"] == "sqp_piqp"


def test_each_robot_plans_and_gates_on_its_own_closed_loop_data():
    import dataclasses

    from closed_loop_data import CASSIE_DATA_DIR, DATA_DIR, measured_slopes, robot_data_dir
    from hcnav.run.runner import RunOptions, host_params
    from planning_host.params import for_robot
    from robot_host.robot_node import resolve_scenario

    base = PlanningHostParams()
    assert for_robot(base, "cassie").data_dir == str(CASSIE_DATA_DIR)
    assert for_robot(base, "biped").data_dir == str(DATA_DIR) == base.data_dir
    mine = dataclasses.replace(base, data_dir="/data/mine")
    assert for_robot(mine, "cassie").data_dir == "/data/mine"  # a folder the config names is kept
    scenario = resolve_scenario("sim_validation")
    # each robot's flat and +-10 deg sets, Cassie's +-5 deg too (closed_loop_data/cassie/README.md)
    for robot, folder, slopes in (("biped", DATA_DIR, [-10.0, 0.0, 10.0]),
                                  ("cassie", CASSIE_DATA_DIR, [-10.0, -5.0, 0.0, 5.0, 10.0])):
        params = host_params(RunOptions(scenario="sim_validation", out=Path("."), robot=robot), scenario)
        assert params["planning_host"]["data_dir"] == str(folder) == params["robot_host"]["gate"]["feasible_set"]
        assert robot_data_dir(robot) == folder
        assert measured_slopes(folder) == slopes
    told = host_params(RunOptions(scenario="sim_validation", out=Path("."), robot="cassie", data_dir="/data/mine"),
                       scenario)
    assert told["planning_host"]["data_dir"] == "/data/mine" == told["robot_host"]["gate"]["feasible_set"]
    ablation = host_params(RunOptions(scenario="sim_validation", out=Path("."), robot="cassie",
                                      use_feasible_set=False), scenario)
    assert ablation["robot_host"]["gate"]["feasible_set"] == "none"
    with pytest.raises(ValueError, match="no closed-loop data for robot"):
        robot_data_dir("atlas")
