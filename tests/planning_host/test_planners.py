"""Local and reactive planners: the solutions satisfy every constraint of docs/design.md §5 (paper §V)."""

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from closed_loop_data import load_closed_loop_data
from messages import CellClass
from messages.grid import grid_from_classes
from planning_host.convex_sqp import ConvexSqp
from planning_host.local_map import extract_local_map
from planning_host.ocp import OcpProblem, local_ocp_config, reactive_ocp_config
from planning_host.planners import (LocalPlanner, Plan, ReactivePlanner, SolverFailed, command_from_plan,
                                    fallback_plan, initial_condition, reactive_target)
from planning_host.trajopt import Guess, SolverOptions, TrajectoryOptimizer
from planning_host.vslip import VslipModel, rk4_rollout

FIXTURE = Path(__file__).parent / "fixtures" / "closed_loop_test_fixture.json"
TOL = 1e-6


@pytest.fixture(scope="module")
def data():
    return load_closed_loop_data(FIXTURE)


@pytest.fixture(scope="module")
def model(data):
    return VslipModel.from_data(data)


@pytest.fixture(scope="module")
def local_planner(data):
    return LocalPlanner(data)


@pytest.fixture(scope="module")
def reactive_planner(data):
    return ReactivePlanner(data)


def _scene(rotation_rad=0.0):
    """Robot at the origin heading +x, an obstacle cell across the straight line (its inflated
    square reaches y = +0.2), a 0.82 m ceiling over the goal."""
    cls = np.full((16, 16), CellClass.FREE, dtype=np.uint8)
    h = np.full(cls.shape, np.inf, dtype=np.float32)
    cls[7, 10] = CellClass.OBSTACLE  # centre (1.0, -0.6)
    h[7, 10] = 0.0
    cls[8:10, 11:14] = CellClass.HEIGHT_CONSTRAINED  # centres x 1.5..2.5, y -0.1..0.4
    h[8:10, 11:14] = 0.82
    grid = grid_from_classes(cls, admissible_height_m=h, origin_xy_m=(-4.25, -4.35))
    goal = np.array([1.8, 0.0])
    lm = extract_local_map(grid, [0.0, 0.0], goal)
    if rotation_rad:
        rot = np.array([[math.cos(rotation_rad), -math.sin(rotation_rad)],
                        [math.sin(rotation_rad), math.cos(rotation_rad)]])
        lm = type(lm)(lm.obstacles_xy_m @ rot.T, lm.r_obs_m, lm.h_min_m, lm.height_constrained,
                      lm.box_corners_xy_m @ rot.T, lm.stamp_s)
        goal = rot @ goal
    x0 = np.array([0.0, 0.0, 0.95, rotation_rad, 0.25 * math.cos(rotation_rad), 0.25 * math.sin(rotation_rad),
                   0.0, 0.0])
    return x0, goal, lm


@pytest.fixture(scope="module")
def local_plan(local_planner):
    x0, goal, lm = _scene()
    return local_planner.plan(x0, goal, lm, stamp_s=10.0, warm=False), lm


def _defects(model, plan, dt):
    d = []
    for i in range(plan.states.shape[0] - 1):
        f = plan.footholds_xy_m[i]
        xi, xn = plan.states[i], plan.states[i + 1]
        d.append(xn - xi - 0.5 * dt * (model.rhs(xi, plan.inputs[i], f) + model.rhs(xn, plan.inputs[i + 1], f)))
    return np.array(d)


def _check_constraints(data, model, plan, lm, n_obs_max, nodes_per_step, ceiling=None):
    dt = plan.t_s[1] - plan.t_s[0]
    n = plan.states.shape[0] - 1
    # trapezoidal collocation defects (independent numpy dynamics)
    assert np.abs(_defects(model, plan, dt)).max() < 1e-6
    # footholds follow the heuristics at every step start
    for k in range(nodes_per_step, n, nodes_per_step):
        np.testing.assert_allclose(plan.footholds_xy_m[k], model.next_foothold(plan.states[k]), atol=1e-6)
    # leg length at both ends of every interval
    for i in range(n):
        for x in (plan.states[i], plan.states[i + 1]):
            if i == 0 and x is plan.states[0]:
                continue  # node 0 is the given initial state
            assert model.leg_length(x, plan.footholds_xy_m[i]) <= data.l0_m + TOL
    # obstacles (l4, inflated by r_robot + s_obs), nodes 1..N
    cfg = local_ocp_config()
    obs = lm.obstacles_xy_m[np.argsort(np.linalg.norm(lm.obstacles_xy_m - plan.states[0, :2], axis=1))][:n_obs_max]
    r = lm.r_obs_m + cfg.r_robot_m + cfg.s_obs_m
    for o in obs:
        margin = ((plan.states[1:, 0] - o[0]) / r) ** 4 + ((plan.states[1:, 1] - o[1]) / r) ** 4
        assert margin.min() >= 1.0 - TOL
    # every planned gait parameter in X_cfeas: an LP finds convex weights
    p = model.gait_parameter(plan.states[1:])
    k = data.p_cfeas.shape[0]
    for pi in p:
        res = linprog(np.zeros(k), A_eq=np.vstack([data.p_cfeas.T, np.ones((1, k))]), b_eq=np.append(pi, 1.0),
                      bounds=[(0, None)] * k, method="highs")
        assert res.status == 0, f"p = {pi} outside X_cfeas"
    assert np.all(data.contains(p, tol=1e-6))
    yaw_lo, yaw_hi = data.yaw_rate_range_radps
    assert np.all(plan.states[1:, 7] >= yaw_lo - TOL) and np.all(plan.states[1:, 7] <= yaw_hi + TOL)
    if ceiling is not None:
        assert np.all(plan.states[n // 2:, 2] <= ceiling + TOL)
    # one RK4 interval from every node lands near the next node (transcription matches the model)
    for i in range(n):
        xs, _ = rk4_rollout(model, plan.states[i], plan.inputs[i:i + 2], dt, 10 ** 6, plan.footholds_xy_m[i])
        assert np.abs(xs[1, :3] - plan.states[i + 1, :3]).max() < 5e-3


def test_local_plan_satisfies_every_constraint(data, model, local_plan):
    plan, lm = local_plan
    assert lm.obstacles_xy_m.shape[0] == 1 and lm.height_constrained
    ceiling = lm.h_min_m - local_ocp_config().s_h_m
    _check_constraints(data, model, plan, lm, 8, 6, ceiling)
    assert plan.max_slack_obs < 1e-6 and plan.max_slack_cfeas < 1e-6
    assert plan.states.shape == (37, 8) and plan.t_s[0] == 10.0 and plan.t_s[-1] == pytest.approx(13.0)
    # reaches the local goal, under the ceiling, at rest
    np.testing.assert_allclose(plan.states[-1, :2], [1.8, 0.0], atol=0.02)
    # the obstacle's inflated square is active: the path bends around it
    assert plan.states[:, 1].max() > 0.15
    assert plan.states[-1, 2] == pytest.approx(ceiling, abs=0.02)
    assert np.abs(plan.states[-1, 4:]).max() < 0.05


def test_reactive_plan_tracks_the_local_plan(data, model, local_plan, reactive_planner):
    plan, lm = local_plan
    x0 = initial_condition(plan.states[0, :2], plan.states[0, 3], None, 10.0, walking_height_m=0.95)
    x0[4] = 0.25
    reactive = reactive_planner.plan(x0, plan, lm, stamp_s=10.0, warm=False)
    _check_constraints(data, model, reactive, lm, 6, 6)
    target = reactive_target(plan, x0[:2], 0.3)
    np.testing.assert_allclose(reactive.target, target)
    assert np.hypot(*(target[:2] - x0[:2])) == pytest.approx(0.3, abs=0.02)
    np.testing.assert_allclose(reactive.states[-1, :2], target[:2], atol=0.05)
    cmd = command_from_plan(reactive)
    assert data.contains(np.array([[cmd.vx_mps, cmd.vy_mps, cmd.qz_m]]), tol=1e-6)[0]


def test_command_is_expressed_in_the_heading_frame():
    states = np.zeros((7, 8))
    states[1] = [0.0, 0.0, 0.9, math.pi / 2, -0.1, 0.5, 0.0, 0.2]  # walking along +y world, heading +y
    plan = Plan(0.0, np.linspace(0, 0.5, 7), states, np.zeros((7, 4)), np.zeros((7, 2)), np.zeros(8), 1.0,
                0.0, 0, "test")
    cmd = command_from_plan(plan)
    assert cmd.vx_mps == pytest.approx(0.5) and cmd.vy_mps == pytest.approx(0.1)
    assert cmd.qz_m == pytest.approx(0.9) and cmd.yaw_rate_radps == pytest.approx(0.2)


def test_plans_are_invariant_to_rotating_the_world(local_planner, local_plan):
    # a quarter turn keeps the axis-aligned l4 obstacle squares the same shape
    plan, _ = local_plan
    x0, goal, lm = _scene(rotation_rad=math.pi / 2)
    rotated = local_planner.plan(x0, goal, lm, stamp_s=10.0, warm=False)
    assert abs(rotated.states[1, 4]) < abs(rotated.states[1, 5])  # walks along world +y ...
    a, b = command_from_plan(plan).as_array(), command_from_plan(rotated).as_array()
    np.testing.assert_allclose(a, b, atol=1e-4)  # ... yet commands the same heading-frame gait
    assert rotated.states[-1, 3] == pytest.approx(plan.states[-1, 3] + math.pi / 2, abs=1e-4)


def test_warm_start_converges_to_the_same_plan(local_planner, local_plan):
    plan, _ = local_plan
    x0, goal, lm = _scene()
    local_planner.plan(x0, goal, lm, stamp_s=20.0, warm=False)
    warm = local_planner.plan(x0, goal, lm, stamp_s=20.0, warm=True)
    np.testing.assert_allclose(warm.states, plan.states, atol=1e-3)


def test_initial_condition_mixes_measurement_and_feed_forward():
    states = np.tile(np.array([5.0, 5.0, 0.8, 0.3, 0.4, 0.1, -0.05, 0.02]), (7, 1))
    states[:, 4] = np.linspace(0.4, 0.1, 7)
    last = Plan(1.0, np.linspace(1.0, 1.5, 7), states, np.zeros((7, 4)), np.zeros((7, 2)), np.zeros(8), 1.0,
                0.0, 0, "test")
    x = initial_condition([1.0, 2.0], 0.5, last, stamp_s=1.25)
    np.testing.assert_allclose(x, [1.0, 2.0, 0.8, 0.5, 0.25, 0.1, -0.05, 0.02])
    np.testing.assert_allclose(initial_condition([1.0, 2.0], 0.5, None, 0.0, 0.9), [1, 2, 0.9, 0.5, 0, 0, 0, 0])


def test_fallback_decelerates_to_a_stop_inside_X_cfeas(data, model, local_plan):
    plan, _ = local_plan
    fb = fallback_plan(plan, stamp_s=10.4, stop_time_s=1.0)
    assert fb.status == "fallback"
    speed = np.hypot(fb.states[:, 4], fb.states[:, 5])
    assert np.all(np.diff(speed) <= 1e-9)
    assert np.all(fb.t_s[fb.t_s >= 11.4 - 1e-9] > 0) and np.all(speed[fb.t_s >= 11.4 - 1e-9] < 1e-9)
    np.testing.assert_allclose(fb.states[0, :2], plan.state_at(10.4)[:2])
    assert np.all(data.contains(model.gait_parameter(fb.states[1:]), tol=1e-6))
    cmd = command_from_plan(fb)
    assert abs(cmd.vx_mps) < abs(command_from_plan(plan).vx_mps) + 0.3


def test_a_ceiling_below_the_lowest_walking_height_fails_fast(local_planner):
    x0, goal, lm = _scene()
    h_min = local_planner.lowest_qz_m + local_planner.ocp.s_h_m - 0.02  # 2 cm too low
    low = type(lm)(lm.obstacles_xy_m, lm.r_obs_m, h_min, True, lm.box_corners_xy_m, lm.stamp_s)
    with pytest.raises(SolverFailed, match="below the lowest"):
        local_planner.plan(x0, goal, low, stamp_s=0.0)


def test_a_ceiling_within_the_maps_tolerance_of_the_lowest_height_is_walked_at_it(local_planner):
    # the map measures a slab's underside in 1.25 cm layers: up to a layer low
    x0, goal, lm = _scene()
    h_min = local_planner.lowest_qz_m + local_planner.ocp.s_h_m - 0.0125
    low = type(lm)(lm.obstacles_xy_m, lm.r_obs_m, h_min, True, lm.box_corners_xy_m, lm.stamp_s)
    plan = local_planner.plan(x0, goal, low, stamp_s=0.0)
    assert plan.states[-1, 2] <= local_planner.lowest_qz_m + 1e-3  # crouched to it, not refused


def _push_problem(model):
    """Walk 2.4 m in 3 s under a 0.72 m ceiling: faster than X_cfeas allows when crouched."""
    x0 = np.array([0.0, 0.0, 0.72, 0.0, 0.0, 0.0, 0.0, 0.0])
    return OcpProblem(x0, model.next_foothold(x0), np.array([2.4, 0.0, 0.72, 0.0, 0.0, 0.0, 0.0, 0.0]),
                      ceiling_m=0.72)


def test_the_ablation_switch_drops_X_cfeas(data, model):
    problem = _push_problem(model)
    with_set = TrajectoryOptimizer(local_ocp_config(n_obs_max=0), data).solve(problem)
    without = TrajectoryOptimizer(local_ocp_config(n_obs_max=0, use_cfeas=False), data).solve(problem)
    assert np.all(data.contains(model.gait_parameter(with_set.x[1:]), tol=1e-5))
    p_free = model.gait_parameter(without.x[1:])
    assert not np.all(data.contains(p_free, tol=1e-5))
    hull = ConvexHull(data.p_cfeas)
    assert (p_free @ hull.equations[:, :3].T + hull.equations[:, 3]).max() > 0.05  # clearly outside


def test_fatrop_option_solves_the_ablation_problem_like_ipopt(data, model):
    problem = _push_problem(model)
    cfg = local_ocp_config(n_obs_max=0, use_cfeas=False)
    ipopt = TrajectoryOptimizer(cfg, data).solve(problem)
    fatrop = TrajectoryOptimizer(cfg, data, SolverOptions(solver="fatrop")).solve(problem)
    assert fatrop.solver == "fatrop"
    np.testing.assert_allclose(fatrop.x, ipopt.x, atol=1e-3)


@pytest.mark.parametrize("options", [
    {},                                                             # exact Hessian, qrqp (the default SQP)
    {"qpsol": "qpoases", "hessian": "cost"},                        # the cost's convex Hessian, a dense QP
    {"qpsol": "hpipm", "hessian": "cost", "layout": "stagewise"},   # ... HPIPM on the stage structure
    {"qpsol": "piqp", "hessian": "cost"},                           # our SQP loop, PIQP (convex_sqp.py)
], ids=["qrqp_exact_hessian", "qpoases_cost_hessian", "hpipm_cost_hessian_stagewise", "piqp_cost_hessian"])
def test_sqp_reactive_planner_matches_ipopt_and_keeps_every_constraint(data, model, local_plan, reactive_planner,
                                                                       options):
    """Warm starts go to the SQP, cold ones to IPOPT. With the cost's constant (convex) Hessian every
    QP is convex (what OSQP, qpOASES and HPIPM need); the SQP still converges to the NLP's solution."""
    plan, lm = local_plan
    planner = ReactivePlanner(data, options=SolverOptions(solver="sqp", **options))
    x0 = initial_condition(plan.states[0, :2], plan.states[0, 3], None, 10.0, walking_height_m=0.95)
    x0[4] = 0.25
    first = planner.plan(x0, plan, lm, stamp_s=10.0, warm=True)
    assert first.solver == "ipopt"  # nothing to start from: a cold start goes to IPOPT
    x1 = initial_condition(first.states[0, :2] + 0.02, first.states[0, 3], first, 10.1)
    second = planner.plan(x1, plan, lm, stamp_s=10.1, warm=True)
    assert second.solver == "sqp" and second.iterations <= 15
    _check_constraints(data, model, second, lm, 6, 6)
    reference = reactive_planner.plan(x1, plan, lm, stamp_s=10.1, warm=False)
    np.testing.assert_allclose(second.states, reference.states, atol=2e-3)


def test_extra_ipopt_options_reach_ipopt(data, model):
    problem = _push_problem(model)
    cfg = local_ocp_config(n_obs_max=0)
    reference = TrajectoryOptimizer(cfg, data).solve(problem)
    adaptive = TrajectoryOptimizer(cfg, data, SolverOptions(ipopt_options=(("mu_strategy", "adaptive"),))).solve(problem)
    np.testing.assert_allclose(adaptive.x, reference.x, atol=2e-3)
    with pytest.raises(RuntimeError, match="no_such_option"):
        TrajectoryOptimizer(cfg, data, SolverOptions(ipopt_options=(("no_such_option", 1),))).solve(problem)


def test_a_failed_sqp_solve_is_retried_by_ipopt_and_a_failed_retry_raises(data, model):
    problem = _push_problem(model)
    cfg = local_ocp_config(n_obs_max=0)
    reference = TrajectoryOptimizer(cfg, data).solve(problem)
    retried = TrajectoryOptimizer(cfg, data, SolverOptions(solver="sqp", sqp_max_iter=1))
    previous = retried.solve(problem)  # cold: IPOPT
    again = retried.solve(problem, retried.warm_guess(problem, previous, 0.25))
    assert again.solver == "sqp+ipopt"
    np.testing.assert_allclose(again.x, reference.x, atol=1e-3)
    hopeless = TrajectoryOptimizer(cfg, data, SolverOptions(solver="sqp", sqp_max_iter=1, max_iter=1))
    with pytest.raises(SolverFailed, match="sqp\\+ipopt"):
        hopeless.solve(problem, hopeless.warm_guess(problem, previous, 0.25))


def test_solver_options_refuse_unknown_solvers_and_qp_solvers():
    with pytest.raises(ValueError, match="solver must be"):
        SolverOptions(solver="snopt")
    with pytest.raises(ValueError, match="qpsol must be"):
        SolverOptions(solver="sqp", qpsol="gurobi")
    with pytest.raises(ValueError, match="sqp_max_iter"):
        SolverOptions(solver="sqp", sqp_max_iter=0)
    with pytest.raises(ValueError, match="hessian must be"):
        SolverOptions(solver="sqp", hessian="bfgs")
    with pytest.raises(ValueError, match="ipopt_options"):
        SolverOptions(ipopt_options=(("mu_strategy",),))
    with pytest.raises(ValueError, match="fatrop_options"):
        SolverOptions(solver="fatrop", fatrop_options=("tol",))
    with pytest.raises(ValueError, match="needs convex QPs"):
        SolverOptions(solver="sqp", qpsol="piqp")  # the exact Hessian is indefinite
    with pytest.raises(ValueError, match="sqp_step_tol"):
        SolverOptions(solver="sqp", qpsol="piqp", hessian="cost", sqp_step_tol=0.0)


def test_the_piqp_sqp_hands_a_solve_it_cannot_finish_to_ipopt(data, model):
    problem = _push_problem(model)
    cfg = local_ocp_config(n_obs_max=0)
    reference = TrajectoryOptimizer(cfg, data).solve(problem)
    opt = TrajectoryOptimizer(cfg, data, SolverOptions(solver="sqp", qpsol="piqp", hessian="cost", sqp_max_iter=1))
    previous = opt.solve(problem)  # cold: IPOPT
    assert previous.solver == "ipopt"
    again = opt.solve(problem, opt.warm_guess(problem, previous, 0.25))
    assert again.solver == "sqp+ipopt"  # one SQP iteration from a guess 0.25 s off does not converge
    np.testing.assert_allclose(again.x, reference.x, atol=1e-3)


def test_the_convex_sqp_finds_the_kkt_point_of_a_small_nlp():
    """min (x0 - 2)^2 + (x1 - 1)^2  s.t.  x0^2 + x1^2 <= 1,  x0 - x1 = 0.2,  x1 >= -0.5: the solution
    lies on the circle, found from a far start; the multipliers have CasADi's signs."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 0)
    nlp = {"x": x, "p": p, "f": (x[0] - 2) ** 2 + (x[1] - 1) ** 2, "g": ca.vertcat(ca.sumsqr(x), x[0] - x[1])}
    sqp = ConvexSqp(nlp, np.array([-np.inf, 0.2]), np.array([1.0, 0.2]), max_iter=30, tol_step=1e-8)
    res = sqp.solve(np.array([-3.0, 4.0]), np.zeros(0), np.array([-np.inf, -0.5]), np.array([np.inf, np.inf]))
    assert res.success and res.status == "converged"
    x0 = (0.2 + math.sqrt(0.04 - 2 * (0.04 - 1))) / 2  # x0^2 + (x0 - 0.2)^2 = 1
    np.testing.assert_allclose(res.x, [x0, x0 - 0.2], atol=1e-6)
    ref = ca.nlpsol("ref", "ipopt", nlp, {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})(
        x0=[-3.0, 4.0], lbg=[-np.inf, 0.2], ubg=[1.0, 0.2], lbx=[-np.inf, -0.5], ubx=[np.inf, np.inf])
    np.testing.assert_allclose(res.lam_g, np.array(ref["lam_g"]).ravel(), atol=1e-4)
    assert res.lam_g[0] > 0.0  # active at its upper bound


def test_the_convex_sqp_refuses_a_cost_that_is_not_quadratic():
    x, p = ca.SX.sym("x", 1), ca.SX.sym("p", 1)
    with pytest.raises(ValueError, match="quadratic cost"):
        ConvexSqp({"x": x, "p": p, "f": x[0] ** 4, "g": x[0]}, np.array([0.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="quadratic cost"):
        ConvexSqp({"x": x, "p": p, "f": p[0] * x[0] ** 2, "g": x[0]}, np.array([0.0]), np.array([1.0]))


def test_the_convex_sqp_reports_an_infeasible_linearization():
    x, p = ca.SX.sym("x", 1), ca.SX.sym("p", 0)
    nlp = {"x": x, "p": p, "f": x[0] ** 2, "g": x[0] ** 2}  # x^2 = -1 has no solution
    res = ConvexSqp(nlp, np.array([-1.0]), np.array([-1.0])).solve(np.array([1.0]), np.zeros(0),
                                                                  np.array([-np.inf]), np.array([np.inf]))
    assert not res.success and res.status != "converged"


@pytest.mark.slow
def test_compiled_functions_give_the_same_plan(data, model, tmp_path, monkeypatch):
    monkeypatch.setenv("HCNAV_CASADI_CACHE", str(tmp_path))
    problem = _push_problem(model)
    cfg = dataclasses.replace(local_ocp_config(n_obs_max=0), n_steps=2)
    plain = TrajectoryOptimizer(cfg, data).solve(problem)
    compiled = TrajectoryOptimizer(cfg, data, SolverOptions(compiled=True))
    assert len(list(tmp_path.glob("trajopt_*.so"))) == 1  # cold and warm IPOPT share the functions
    np.testing.assert_allclose(compiled.solve(problem).x, plain.x, atol=1e-9)
    TrajectoryOptimizer(cfg, data, SolverOptions(compiled=True))  # the second build reuses the libraries
    assert len(list(tmp_path.glob("trajopt_*.so"))) == 1


def test_the_crouched_knees_turn_with_the_plan(data, model):
    """The knees' point lies along each node's heading in the guess: a crouched robot that turns
    50 deg keeps it clear of an obstacle ahead of its final heading, where the knees of its starting
    heading never go. Re-solved from its own plan, every node's knee (along that node's yaw) keeps
    knee_radius + s_obs from the obstacle's square."""
    cfg = local_ocp_config(n_obs_max=1, knee_radius_m=0.08)
    opt = TrajectoryOptimizer(cfg, data)
    x0 = np.array([0.0, 0.0, 0.72, math.radians(50.0), 0.0, 0.0, 0.0, 0.0])
    x_final = np.array([0.9, 0.0, 0.72, 0.0, 0.0, 0.0, 0.0, 0.0])
    obstacle, r_obs = np.array([1.45, 0.1]), 0.05
    problem = OcpProblem(x0, model.next_foothold(x0), x_final, obstacles_xy_m=[obstacle], r_obs_m=[r_obs],
                         ceiling_m=0.72)
    first = opt.solve(problem)
    params = opt.parameters(problem, Guess(first.flat))
    np.testing.assert_allclose(params[-cfg.n_intervals:], first.x[1:, 3])
    again = opt.solve(problem, Guess(first.flat))
    assert again.delta_obs.max() < 1e-6
    assert again.x[-1, 3] < x0[3] - 0.3  # it turned
    ahead = cfg.knee_ahead_nominal_m + cfg.knee_ahead_per_m * (1.0 - again.x[1:, 2])
    knee = again.x[1:, :2] + ahead[:, None] * np.stack([np.cos(again.x[1:, 3]), np.sin(again.x[1:, 3])], axis=1)
    r = r_obs + cfg.knee_radius_m + cfg.s_obs_m
    rel = (knee - obstacle) / r
    heading_fixed = again.x[1:, :2] + ahead[:, None] * np.array([math.cos(x0[3]), math.sin(x0[3])])
    # the starting heading's knees would have missed the obstacle everywhere: the test is the turn's
    assert (((heading_fixed - obstacle) / r) ** 4).sum(axis=1).min() > 1.0
    # (along the node's own yaw, not the guess's it was planned on: 1 % of the l4 measure, 0.5 mm)
    assert ((rel ** 4).sum(axis=1)).min() >= 1.0 - 1e-2
    # and the knees came near: the constraint shaped the plan
    assert ((rel ** 4).sum(axis=1)).min() < 1.5


@pytest.mark.parametrize("config", [local_ocp_config(n_obs_max=0), reactive_ocp_config(n_obs_max=0)],
                         ids=["local", "reactive"])
def test_a_plan_started_under_the_ceiling_stays_under_it_from_node_1(data, model, config):
    """Already under a 0.72 m ceiling, toward a target at 1.0 m beyond it: every node stays at
    the ceiling (the paper bounds nodes N/2..N only, and the first half of a plan made under a
    slab rose toward the target: its velocities and knee reach were those of a taller robot)."""
    x0 = np.array([0.0, 0.0, 0.72, 0.0, 0.3, 0.0, 0.0, 0.0])
    far = 2.4 if config.ceiling_ahead else 0.3
    problem = OcpProblem(x0, model.next_foothold(x0), np.array([far, 0.0, 1.0, 0.0, 0.3, 0.0, 0.0, 0.0]),
                         ceiling_m=0.72)
    sol = TrajectoryOptimizer(config, data).solve(problem)
    assert sol.x[1:, 2].max() <= 0.72 + TOL
    # started above the ceiling (still on the way down to it): the reactive planner does not bound
    # the height, the local planner from N/2 only
    high = dataclasses.replace(problem, x_init=np.array([0.0, 0.0, 0.9, 0.0, 0.3, 0.0, 0.0, 0.0]))
    ceilings = config.node_ceilings(0.72, 0.9, 10.0)
    assert np.all(ceilings[:config.n_intervals // 2 - 1] == 10.0)
    assert np.all(ceilings[config.n_intervals // 2 - 1:] == (0.72 if config.ceiling_ahead else 10.0))
    TrajectoryOptimizer(config, data).solve(high)



R_ROBOT_HOST_M = 0.35  # the planning host's r_robot (PlanningHostParams), not the paper's 0.5


@pytest.fixture(scope="module")
def host_planners(data):
    """The planning host's pair: r_robot 0.35 m, the reactive planner with 6 obstacles."""
    from planning_host.planners import LocalPlannerConfig, ReactivePlannerConfig

    return (LocalPlanner(data, LocalPlannerConfig(ocp=local_ocp_config(r_robot_m=R_ROBOT_HOST_M))),
            ReactivePlanner(data, ReactivePlannerConfig(ocp=reactive_ocp_config(n_obs_max=6, r_robot_m=R_ROBOT_HOST_M))))


def _tunnel_map(half_gap_m, length_m=2.4, way=True):
    """Obstacle cells (0.1 m) on both sides of a straight tunnel along +x, their centres
    ``half_gap_m`` off the centre line; the global path runs down the middle."""
    from planning_host.local_map import LocalMap, way_room

    xs = np.arange(-0.2, length_m, 0.1)
    obs = np.array([[x, s * half_gap_m] for x in xs for s in (-1.0, 1.0)])
    nominal = 0.05 + R_ROBOT_HOST_M + local_ocp_config().s_obs_m
    room = way_room(obs, np.array([[0.0, 0.0], [length_m, 0.0]]), np.zeros(2), 4.0, nominal) if way else None
    return LocalMap(obs, 0.05, 1.0, False, np.zeros((4, 2)), 0.0, room)


def test_the_way_room_is_what_a_tight_passage_leaves_and_nothing_elsewhere():
    from planning_host.local_map import way_room

    tight = _tunnel_map(0.41)
    assert np.allclose(tight.way_room_m, 0.41, atol=1e-3)  # every wall cell beside the way: 0.41 m of room
    assert np.all(np.isinf(_tunnel_map(0.46).way_room_m))  # roomy enough: unchanged
    # one wall hugged 0.38 m off the way: the planner can leave the way, the room is ample
    wall = np.array([[x, 0.38] for x in np.arange(0.0, 2.0, 0.1)])
    assert np.all(np.isinf(way_room(wall, np.array([[0.0, 0.0], [2.0, 0.0]]), np.zeros(2), 4.0, 0.45)))
    # a pinch far from an obstacle leaves that obstacle alone
    far = np.vstack([wall, [[1.0, -0.38], [1.0, -1.5]]])
    room = way_room(far, np.array([[0.0, 0.0], [2.0, 0.0]]), np.zeros(2), 4.0, 0.45)
    assert np.isfinite(room[:-1]).any() and np.isinf(room[-1])


@pytest.mark.parametrize("planner_kind", ["local", "reactive"])
def test_a_passage_that_a_star_passes_is_feasible_for_the_planners(host_planners, planner_kind):
    """Wall cells 0.41 m either side of the way (a 0.9 m tunnel whose walls fall inside cells),
    the robot 0.8 m before its mouth: with the nominal inflated radius 0.45 m there was no feasible
    point in the tunnel and the solve leaned on the obstacle slacks. Capped at the room the way
    leaves, the plan goes in down the middle with its obstacle slack at zero."""
    local_planner, reactive_planner = host_planners
    x0 = np.array([-0.8, 0.0, 0.95, 0.0, 0.3, 0.0, 0.0, 0.0])
    goal = np.array([1.0, 0.0])
    tight, uncapped = _tunnel_map(0.41), _tunnel_map(0.41, way=False)
    for lmap in (tight, uncapped):
        local_planner.reset()
        plan = local_planner.plan(x0, goal, lmap, stamp_s=1.0, warm=False)
        if planner_kind == "reactive":
            plan = reactive_planner.plan(x0, plan, lmap, 1.0)
        if lmap is uncapped:
            if planner_kind == "local":  # (the reactive plan's 1 s does not reach the tunnel)
                assert plan.max_slack_obs > 1e-3  # the class of failure: no feasible way in
            continue
        assert plan.max_slack_obs < 1e-6
        assert np.abs(plan.states[:, 1]).max() < 0.03
        assert plan.states[-1, 0] > x0[0] + 0.2  # it went on toward the tunnel
    _, r_obs, _ = local_planner._obstacles(tight, x0[:2])
    _, r_nominal, _ = local_planner._obstacles(uncapped, x0[:2])
    assert np.allclose(r_obs + R_ROBOT_HOST_M + local_ocp_config().s_obs_m, 0.41 - 0.02, atol=1e-3)
    assert np.allclose(r_nominal, 0.05)
    local_planner.reset()


def test_the_knee_radius_covers_both_knees_of_the_biped():
    # the knee point lies on the centre line; the knees sit a hip's lateral offset to either side,
    # each a thigh capsule's radius thick (0.08 left a turning robot's thigh on a stanchion)
    from planning_host.params import PlanningHostParams
    from robot_host.biped_model import DEFAULT_GEOMETRY, build_biped_spec

    model = build_biped_spec().compile()
    thigh_radius = float(model.geom("robot/left_thigh").size[0])
    spread = DEFAULT_GEOMETRY.hip_lateral_m + thigh_radius  # 0.135 m
    params = PlanningHostParams()
    assert abs(params.knee_radius_m - spread) <= 0.01
    assert params.knee_radius_m + params.s_obs_m >= spread


def test_the_convex_sqp_steps_on_from_an_infeasible_linearization_with_an_elastic_qp():
    """min (x - 2)^2 s.t. x^2 = 1 from x = 0: the linearized constraint 0 d = 1 has no solution.
    Without the elastic QP the SQP stops there (IPOPT's turn); with it the first step relaxes the
    constraint, follows the cost, and the next linearizations converge to x = 1."""
    x, p = ca.SX.sym("x", 1), ca.SX.sym("p", 0)
    nlp = {"x": x, "p": p, "f": (x[0] - 2) ** 2, "g": x[0] ** 2}
    args = (np.array([0.0]), np.zeros(0), np.array([-np.inf]), np.array([np.inf]))
    plain = ConvexSqp(nlp, np.array([1.0]), np.array([1.0]), max_iter=30).solve(*args)
    assert not plain.success and plain.status.startswith("qp")
    elastic = ConvexSqp(nlp, np.array([1.0]), np.array([1.0]), max_iter=30, elastic_rho=100.0).solve(*args)
    assert elastic.success and elastic.status == "converged"
    np.testing.assert_allclose(elastic.x, [1.0], atol=1e-5)
    with pytest.raises(ValueError, match="elastic_rho"):
        ConvexSqp(nlp, np.array([1.0]), np.array([1.0]), elastic_rho=-1.0)


@pytest.fixture(scope="module")
def cassie_downhill():
    """Cassie's -10 deg closed-loop data: X_cfeas begins at 0.80 m (its flat set at 0.65 m)."""
    return load_closed_loop_data(Path(__file__).parents[2] / "closed_loop_data" / "cassie" / "closed_loop_-10.json")


@pytest.mark.parametrize("form", ["vertices", "facets"])
@pytest.mark.parametrize("make", [local_ocp_config, reactive_ocp_config], ids=["local", "reactive"])
def test_a_start_below_X_cfeas_is_planned_back_into_it(cassie_downhill, make, form):
    """A start lower than X_cfeas reaches (the closed-loop data switched under a crouched robot:
    on a crest Cassie leaves its flat set, which goes down to 0.65 m, for the -10 deg one, which
    begins at 0.80 m) is planned from, not refused: the slack reaches every side of the set, and
    the plan rises back into it. (With the slack on the vertices' sum only as 1 + delta, delta >= 0,
    the scaled set reached higher heights only: such a start was infeasible, and so was every
    cycle after it, and the robot stood there.)"""
    data = cassie_downhill
    model = VslipModel.from_data(data)
    low = float(data.p_cfeas[:, 2].min()) - 0.12
    x0 = np.array([0.0, 0.0, low, 0.0, 0.2, 0.0, 0.0, 0.0])
    config = make(n_obs_max=0, cfeas_form=form)
    far = 2.4 if config.ceiling_ahead else 0.3
    problem = OcpProblem(x0, model.next_foothold(x0), np.array([far, 0.0, 0.9, 0.0, 0.2, 0.0, 0.0, 0.0]))
    sol = TrajectoryOptimizer(config, data).solve(problem)
    assert sol.delta_cfeas[1] > 1e-3                                 # node 1 is still outside
    inside = data.contains(model.gait_parameter(sol.x[1:]), tol=1e-5)
    assert inside[len(inside) // 2:].all()                           # and the plan is back in
    assert sol.x[1:, 2].min() >= low - 1e-6                          # by rising, not by sinking


@pytest.mark.parametrize("planner_kind", ["local", "reactive"])
def test_a_robot_inside_an_obstacles_square_is_planned_back_out(host_planners, planner_kind):
    """A wall along y = 0.55 (its cells' faces at 0.5), the robot at y = 0.14, 0.04 m inside
    their inflated squares (0.45 m), walking along it: the plan is not asked to leap out at
    node 1, but it walks back out along the plan instead of holding the depth the robot drifted
    to (held, each cycle's drift was kept by the next: Cassie's hip met a door jamb)."""
    from planning_host.local_map import LocalMap

    local_planner, reactive_planner = host_planners
    wall = np.array([[x, 0.55] for x in np.arange(-1.0, 3.0, 0.1)])
    lmap = LocalMap(wall, 0.05, 1.0, False, np.zeros((4, 2)), 0.0, None)
    x0 = np.array([0.0, 0.14, 0.95, 0.0, 0.3, 0.0, 0.0, 0.0])
    local_planner.reset()
    plan = local_planner.plan(x0, np.array([0.5, 0.14]), lmap, stamp_s=1.0, warm=False)
    if planner_kind == "reactive":
        plan = reactive_planner.plan(x0, plan, lmap, 1.0, warm=False)
    _, _, growth = local_planner._obstacles(lmap, x0[:2])
    assert growth.max() > 0.0 and growth.min() == 0.0        # only the squares it is inside
    depth = 0.45 - (0.55 - plan.states[:, 1])                # how far inside the wall's squares
    assert depth[1] > 0.0 and depth[1] < depth[0] + 1e-6     # no leap, no deeper
    assert depth[-1] < depth[0] - 0.01                       # and walked back out
    assert np.abs(np.diff(plan.states[:, 1])).max() < 0.02   # at a walk, not a swerve
    local_planner.reset()
