"""Local goal (1 m ahead on the path) and the 1.2 m x 2.75 m local map (paper §VI-B-2, §VI-C-2)."""

import math

import numpy as np
import pytest

from messages import CellClass
from messages.grid import grid_from_classes
from planning_host.local_goal import local_goal, project_onto_path
from planning_host.local_map import LocalMapConfig, extract_local_map

PATH = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 3.0], [4.0, 5.0]])


def test_local_goal_is_one_metre_ahead_along_the_path():
    np.testing.assert_allclose(local_goal(PATH, [0.5, 0.0]), [1.5, 0.0])
    np.testing.assert_allclose(local_goal(PATH, [1.5, 0.0]), [2.0, 0.5])  # wraps around the corner
    np.testing.assert_allclose(local_goal(PATH, [0.5, 0.3]), [1.5, 0.0])  # off the path: projected


def test_local_goal_moves_continuously_as_the_robot_moves():
    # the robot walks the path with a lateral wobble; the goal must never jump
    s = np.linspace(0.0, 6.5, 651)
    pts = []
    for si in s:
        if si <= 2.0:
            p = np.array([si, 0.0])
        else:
            p = np.array([2.0, min(si - 2.0, 3.0)])
        pts.append(p + 0.1 * math.sin(3.0 * si) * np.array([0.0, 1.0]) * (si <= 2.0))
    goals = np.array([local_goal(PATH, p) for p in pts])
    jumps = np.linalg.norm(np.diff(goals, axis=0), axis=1)
    robot_steps = np.linalg.norm(np.diff(np.array(pts), axis=0), axis=1)
    assert jumps.max() < 3.0 * robot_steps.max()
    arc = np.array([project_onto_path(PATH, g) for g in goals])
    assert np.all(np.diff(arc) >= -1e-9), "the local goal never moves backwards along the path"


def test_short_path_gives_the_goal_itself():
    short = np.array([[0.0, 0.0], [0.4, 0.3]])
    np.testing.assert_allclose(local_goal(short, [0.0, 0.0]), [0.4, 0.3])
    np.testing.assert_allclose(local_goal(short[:1], [3.0, 3.0]), [0.0, 0.0])
    with pytest.raises(ValueError):
        local_goal(np.zeros((0, 2)), [0.0, 0.0])


def _map_with(cells, cls_value, heights=None, shape=(20, 20), resolution_m=0.5):
    cls = np.full(shape, CellClass.FREE, dtype=np.uint8)
    h = np.full(shape, np.inf, dtype=np.float32)
    for (r, c), hv in zip(cells, heights or [0.0] * len(cells)):
        cls[r, c] = cls_value
        h[r, c] = hv
    return grid_from_classes(cls, admissible_height_m=h, resolution_m=resolution_m)


def test_local_map_keeps_obstacles_inside_the_oriented_box():
    # robot at (2.25, 2.25) looking +x; box x in [2.25, 5.0], y in [1.65, 2.85]
    inside = [(4, 6), (4, 9)]          # centres (3.25, 2.25), (4.75, 2.25)
    edge = [(5, 7)]                    # centre (3.75, 2.75): square overlaps the box edge
    outside = [(7, 6), (4, 11), (4, 1)]  # beside, beyond the far end, behind (all > near_m away)
    grid = _map_with(inside + edge + outside, CellClass.OBSTACLE)
    lm = extract_local_map(grid, [2.25, 2.25], [3.25, 2.25])
    got = {tuple(np.round(p, 2)) for p in lm.obstacles_xy_m}
    assert got == {(3.25, 2.25), (4.75, 2.25), (3.75, 2.75)}
    assert lm.r_obs_m == pytest.approx(0.25)
    assert lm.h_min_m == pytest.approx(1.0) and not lm.height_constrained
    # nearest to the robot->goal segment first
    assert np.linalg.norm(lm.obstacles_xy_m[0] - [3.25, 2.25]) < 1e-9


def test_obstacles_around_the_robot_are_local_obstacles_wherever_the_box_points():
    # 0.1 m cells; robot at (1.05, 1.05) heading -y (toward a post), its local goal due +x: the
    # box (y 0.45..1.65) misses the post cell 0.65 m ahead of it (centre y 0.35, square from
    # 0.4), which the crouched robot's knees reach while it turns toward the goal
    post, far = (3, 10), (3, 19)  # centres (1.05, 0.35) and (1.95, 0.35): 0.65 m and 1.06 m away
    behind = (10, 2)  # centre (0.25, 1.05), 0.75 m behind the robot
    grid = _map_with([post, far, behind], CellClass.OBSTACLE, resolution_m=0.1)
    lm = extract_local_map(grid, [1.05, 1.05], [2.05, 1.05], robot_yaw_rad=-math.pi / 2)
    got = {tuple(np.round(p, 2)) for p in lm.obstacles_xy_m}
    assert got == {(1.05, 0.35), (0.25, 1.05)}
    boxed = extract_local_map(grid, [1.05, 1.05], [2.05, 1.05], robot_yaw_rad=-math.pi / 2,
                              config=LocalMapConfig(near_m=0.0))
    assert boxed.obstacles_xy_m.shape[0] == 0  # the box alone holds none of them
    with pytest.raises(ValueError, match="near_m"):
        LocalMapConfig(near_m=-0.1)


def test_local_map_box_rotates_toward_the_goal():
    grid = _map_with([(4, 6), (6, 4)], CellClass.OBSTACLE)  # (3.25, 2.25) and (2.25, 3.25)
    box_only = LocalMapConfig(near_m=0.0)  # both cells lie within near_m of the robot
    ahead_y = extract_local_map(grid, [2.25, 2.25], [2.25, 3.25], config=box_only)
    np.testing.assert_allclose(ahead_y.obstacles_xy_m, [[2.25, 3.25]])
    diagonal = extract_local_map(grid, [2.25, 2.25], [3.0, 3.0], config=box_only)
    assert diagonal.obstacles_xy_m.shape[0] == 2  # both corners reach into the 45 degree box


def test_local_map_minimum_admissible_height():
    grid = _map_with([(4, 6), (4, 7), (4, 12)], CellClass.HEIGHT_CONSTRAINED, [0.85, 0.78, 0.7])
    lm = extract_local_map(grid, [2.25, 2.25], [3.25, 2.25])
    assert lm.h_min_m == pytest.approx(0.78) and lm.height_constrained
    assert lm.obstacles_xy_m.shape == (0, 2)
    far = extract_local_map(grid, [2.25, 8.25], [3.25, 8.25])
    assert far.h_min_m == pytest.approx(1.0)
    with pytest.raises(ValueError):
        LocalMapConfig(width_m=-1.0)


def test_fine_grid_obstacles_are_reduced_without_uncovering_any():
    """0.1 m cells: a door frame (two 0.1 m walls), a thick block. The kept set is bounded, and
    wherever the robot can get to while keeping r = r_obs + r_robot + s_obs = 0.45 m (l4) from
    every kept square, it is at least 0.45 m less the 1.1 cm scallop from every obstacle cell."""
    from scipy import ndimage

    res, n = 0.1, 60
    cls = np.full((n, n), CellClass.FREE, dtype=np.uint8)
    cls[:, 30][np.r_[0:25, 34:60]] = CellClass.OBSTACLE  # a wall at x = 3.05 with a 0.9 m doorway
    cls[36:48, 12:22] = CellClass.OBSTACLE  # a 1.0 m x 1.2 m block beside the way
    grid = grid_from_classes(cls, resolution_m=res)
    robot, goal = np.array([1.5, 2.95]), np.array([4.2, 2.95])
    cfg = LocalMapConfig(length_m=3.25, rear_m=0.5, width_m=2.4)
    lm = extract_local_map(grid, robot, goal, 0.0, cfg)
    everything = extract_local_map(grid, robot, goal, 0.0,
                                   LocalMapConfig(length_m=3.25, rear_m=0.5, width_m=2.4, obstacle_spacing_m=0.0,
                                                  max_obstacles=10_000))
    assert lm.r_obs_m == pytest.approx(0.05)
    kept, boundary = lm.obstacles_xy_m.shape[0], everything.obstacles_xy_m.shape[0]
    assert 0 < kept <= cfg.max_obstacles and kept < boundary < np.count_nonzero(cls == CellClass.OBSTACLE)
    all_cells = grid.all_cell_centers()[cls == CellClass.OBSTACLE]
    r = 0.05 + 0.35 + 0.05
    xs = np.arange(0.6, 5.0, 0.02)
    P = np.stack(np.meshgrid(xs, xs), axis=-1).reshape(-1, 2)

    def d4_min(points, centres):
        return np.min(np.sum(np.abs(points[:, None, :] - centres[None]) ** 4, axis=2) ** 0.25, axis=1)

    lo, hi = lm.box_corners_xy_m.min(axis=0), lm.box_corners_xy_m.max(axis=0)  # the box is axis-aligned here
    in_box = np.all((P >= lo) & (P <= hi), axis=1)
    allowed = ((d4_min(P, lm.obstacles_xy_m) >= r) & in_box).reshape(xs.size, xs.size)
    labels, _ = ndimage.label(allowed)
    i = np.argmin(np.abs(xs - robot[0])), np.argmin(np.abs(xs - robot[1]))
    reach = (labels == labels[i[1], i[0]]).ravel()
    assert reach.sum() > 1000 and reach[np.argmin(np.hypot(*(P - goal).T))]  # through the doorway
    box_cells = all_cells[np.all((all_cells + res / 2 >= lo) & (all_cells - res / 2 <= hi), axis=1)]
    clearance = d4_min(P[reach], box_cells)
    assert clearance.min() >= r - 0.012, f"{clearance.min():.3f} m from an obstacle cell that was dropped"


def test_local_map_takes_further_obstacle_cells():
    cls = np.full((20, 20), CellClass.UNEXPLORED, dtype=np.uint8)
    grid = grid_from_classes(cls, resolution_m=0.1)
    more = np.zeros(grid.shape, dtype=bool)
    more[10, 14] = True  # an unseen cell taken for wall, at (1.45, 1.05)
    plain = extract_local_map(grid, [0.55, 1.05], [1.55, 1.05])
    lm = extract_local_map(grid, [0.55, 1.05], [1.55, 1.05], more_obstacles=more)
    assert plain.obstacles_xy_m.shape == (0, 2)
    np.testing.assert_allclose(lm.obstacles_xy_m, [[1.45, 1.05]])
    with pytest.raises(ValueError):
        extract_local_map(grid, [0.55, 1.05], [1.55, 1.05], more_obstacles=np.zeros((3, 3), dtype=bool))


def test_unseen_ceilings_count_toward_h_min_only_on_the_way_ahead():
    # 0.1 m cells; robot at (1.05, 2.05) walking +x to (3.05, 2.05). Unexplored cells reporting
    # 0.75 m (seen free only up to there): on the way they crouch the plan, beside it they do not
    def lmap(row, col):
        cls = np.full((40, 60), CellClass.FREE, dtype=np.uint8)
        h = np.full((40, 60), np.inf, dtype=np.float32)
        cls[row, col], h[row, col] = CellClass.UNEXPLORED, 0.75
        grid = grid_from_classes(cls, resolution_m=0.1, admissible_height_m=h)
        return extract_local_map(grid, [1.05, 2.05], [3.05, 2.05], config=LocalMapConfig(rear_m=0.5),
                                 suspected_floor_m=0.70)

    assert lmap(20, 25).h_min_m == pytest.approx(0.75)   # on the way, 1.5 m ahead
    assert lmap(24, 25).h_min_m == pytest.approx(0.75)   # 0.4 m beside it: within the robot's reach
    assert lmap(20, 8).h_min_m == pytest.approx(0.75)    # 0.2 m behind: under its own footprint
    assert lmap(20, 5).h_min_m == pytest.approx(1.0)     # 0.5 m behind, at the box's rear edge
    assert lmap(26, 25).h_min_m == pytest.approx(1.0)    # 0.6 m beside the way, still in the box
    assert lmap(20, 38).h_min_m == pytest.approx(1.0)    # beyond the local goal
    # with no suspected floor the unexplored cells never count (look_before_stepping off)
    cls = np.full((40, 60), CellClass.FREE, dtype=np.uint8)
    cls[20, 25] = CellClass.UNEXPLORED
    h = np.full((40, 60), np.inf, dtype=np.float32)
    h[20, 25] = 0.75
    grid = grid_from_classes(cls, resolution_m=0.1, admissible_height_m=h)
    assert extract_local_map(grid, [1.05, 2.05], [3.05, 2.05]).h_min_m == pytest.approx(1.0)


def test_a_crouched_command_near_an_obstacle_is_slowed_to_the_caution_speed():
    from planning_host.local_map import LocalMap
    from planning_host.navigator import crouched_caution
    from planning_host.params import PlanningHostParams

    params = PlanningHostParams(caution_speed_mps=0.15)
    # a door jamb cell 0.6 m ahead and 0.1 m to the right of a robot heading +x: near the
    # crouched knee's point 0.49 m ahead
    lmap = LocalMap(np.array([[0.6, -0.1]]), 0.05, 0.7, True, np.zeros((4, 2)), 0.0)
    crouched = np.array([0.3, 0.2, 0.66, 0.0])
    assert crouched_caution(crouched, lmap, np.zeros(2), 0.0, params, knee_ahead_m=0.49)
    assert np.hypot(*crouched[:2]) == pytest.approx(0.15) and crouched[1] / crouched[0] == pytest.approx(0.2 / 0.3)
    standing = np.array([0.3, 0.2, 0.95, 0.0])  # its knees are under it: no caution
    assert not crouched_caution(standing, lmap, np.zeros(2), 0.0, params, knee_ahead_m=0.32)
    # the robot turned away (heading -x): its knees point away from the jamb
    away = np.array([0.3, 0.2, 0.66, 0.0])
    assert not crouched_caution(away, lmap, np.zeros(2), math.pi, params, knee_ahead_m=0.49)
    assert not crouched_caution(np.array([0.3, 0.2, 0.66, 0.0]), lmap, np.zeros(2), 0.0,
                                PlanningHostParams(caution_speed_mps=0.0), knee_ahead_m=0.49)  # 0: off
    # walls 0.51 m to either side of a crouched robot in a 1.02 m tunnel: not near its knees
    tunnel = LocalMap(np.array([[x, y] for x in (0.0, 0.3, 0.6, 0.9) for y in (-0.56, 0.56)]), 0.05, 0.78, True,
                      np.zeros((4, 2)), 0.0)
    assert not crouched_caution(np.array([0.3, 0.0, 0.73, 0.0]), tunnel, np.zeros(2), 0.0, params, knee_ahead_m=0.45)
