"""The planning core in an idealised loop: A* -> local goal -> local map -> local -> reactive,
with a robot that follows each reactive plan exactly (no physics, no perception)."""

from pathlib import Path

import numpy as np

from planning_host.astar import plan_path
from closed_loop_data import load_closed_loop_data
from planning_host.grid import CellClass, grid_from_classes
from planning_host.local_goal import local_goal
from planning_host.local_map import extract_local_map
from planning_host.ocp import local_ocp_config
from planning_host.planners import (LocalPlanner, ReactivePlanner, SolverFailed, command_from_plan, fallback_plan,
                                    initial_condition)

FIXTURE = Path(__file__).parent / "fixtures" / "closed_loop_test_fixture.json"


def test_walks_around_a_box_and_crouches_under_an_arch_to_the_goal():
    free, obs, hc = CellClass.FREE, CellClass.OBSTACLE, CellClass.HEIGHT_CONSTRAINED
    cls = np.full((16, 30), free, dtype=np.uint8)
    h = np.full(cls.shape, np.inf, dtype=np.float32)
    cls[6:10, 6] = obs                 # a box ahead of the start
    cls[:, 16:19] = obs                # a wall ...
    cls[6:10, 16:19] = hc              # ... with a 2 m wide, 0.8 m admissible arch
    h[6:10, 16:19] = 0.8
    h[cls == obs] = 0.0
    grid = grid_from_classes(cls, admissible_height_m=h, origin_xy_m=(-1.0, -4.0))
    goal = np.array([13.0, 0.0])
    data = load_closed_loop_data(FIXTURE)
    local, reactive = LocalPlanner(data), ReactivePlanner(data)
    cfg = local_ocp_config()
    r_clear = grid.resolution_m / 2 + cfg.r_robot_m + cfg.s_obs_m
    obstacle_xy = grid.all_cell_centers()[cls == obs]
    arch_rc = np.argwhere(cls == hc)

    xy, yaw, t = np.array([0.0, 0.0]), 0.0, 0.0
    last, local_plan, failures, under_arch_qz, min_clearance_m = None, None, 0, [], np.inf
    for step in range(350):
        if step % 10 == 0:  # 1 Hz
            path = plan_path(grid, xy, goal)
            goal_l = local_goal(path.waypoints_xy_m, xy)
            lmap = extract_local_map(grid, xy, goal_l, yaw)
            local_plan = local.plan(initial_condition(xy, yaw, last, t), goal_l, lmap, t)
        try:  # 10 Hz
            plan = reactive.plan(initial_condition(xy, yaw, last, t), local_plan, lmap, t)
        except SolverFailed:
            failures += 1
            plan = fallback_plan(last, t)
        cmd = command_from_plan(plan)
        assert data.contains(np.array([[cmd.vx_mps, cmd.vy_mps, cmd.qz_m]]), tol=1e-5)[0]
        last, t = plan, round(t + 0.1, 9)
        state = plan.state_at(t)
        xy, yaw = state[:2], float(state[3])
        # clearance from every obstacle cell of the whole map, not only the local map's. The
        # constraint holds at the nodes; between nodes (t = 0.1 s falls between nodes 1 and 2)
        # the chord may cut the inflated square's rounded corner by a few millimetres, so allow
        # 1 cm of the 5 cm safety margin s_obs.
        l4 = (((xy - obstacle_xy) ** 4).sum(axis=1)) ** 0.25
        min_clearance_m = min(min_clearance_m, float(l4.min()))
        assert l4.min() >= r_clear - 0.01, f"too close to an obstacle at t = {t:.1f} s, xy = {xy}"
        rc = grid.world_to_cell(xy)
        if np.any(np.all(arch_rc == rc, axis=1)):
            under_arch_qz.append(state[2])
        if np.hypot(*(xy - goal)) < 0.3:
            break
    assert np.hypot(*(xy - goal)) < 0.3, f"stopped at {xy} after {t:.1f} s"
    assert failures == 0
    # under the arch the pelvis stays below the admissible height (no head strike). Only the
    # local plan's last half carries q_z <= h_min - s_h; the reactive planner (no ceiling
    # constraint, paper Table II) may lag it and use part of the margin s_h at the arch entry.
    assert under_arch_qz and max(under_arch_qz) < 0.8
    assert min(under_arch_qz) <= 0.8 - cfg.s_h_m + 0.01
    assert min_clearance_m < r_clear + 0.1  # the box and the wall were actually close
