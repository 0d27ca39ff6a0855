"""Local goal (1 m ahead on the path) and the 1.2 m x 2.75 m local map (paper §VI-B-2, §VI-C-2)."""

import math

import numpy as np
import pytest

from planning_host.grid import CellClass, grid_from_classes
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


def _map_with(cells, cls_value, heights=None, shape=(20, 20)):
    cls = np.full(shape, CellClass.FREE, dtype=np.uint8)
    h = np.full(shape, np.inf, dtype=np.float32)
    for (r, c), hv in zip(cells, heights or [0.0] * len(cells)):
        cls[r, c] = cls_value
        h[r, c] = hv
    return grid_from_classes(cls, admissible_height_m=h)


def test_local_map_keeps_obstacles_inside_the_oriented_box():
    # robot at (2.25, 2.25) looking +x; box x in [2.25, 5.0], y in [1.65, 2.85]
    inside = [(4, 6), (4, 9)]          # centres (3.25, 2.25), (4.75, 2.25)
    edge = [(5, 7)]                    # centre (3.75, 2.75): square overlaps the box edge
    outside = [(7, 6), (4, 11), (4, 2)]  # beside, beyond the far end, behind
    grid = _map_with(inside + edge + outside, CellClass.OBSTACLE)
    lm = extract_local_map(grid, [2.25, 2.25], [3.25, 2.25])
    got = {tuple(np.round(p, 2)) for p in lm.obstacles_xy_m}
    assert got == {(3.25, 2.25), (4.75, 2.25), (3.75, 2.75)}
    assert lm.r_obs_m == pytest.approx(0.25)
    assert lm.h_min_m == pytest.approx(1.0) and not lm.height_constrained
    # nearest to the robot->goal segment first
    assert np.linalg.norm(lm.obstacles_xy_m[0] - [3.25, 2.25]) < 1e-9


def test_local_map_box_rotates_toward_the_goal():
    grid = _map_with([(4, 6), (6, 4)], CellClass.OBSTACLE)  # (3.25, 2.25) and (2.25, 3.25)
    ahead_y = extract_local_map(grid, [2.25, 2.25], [2.25, 3.25])
    np.testing.assert_allclose(ahead_y.obstacles_xy_m, [[2.25, 3.25]])
    diagonal = extract_local_map(grid, [2.25, 2.25], [3.0, 3.0])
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
