"""A* global planner on crafted maps (paper §VI-C-1)."""


import numpy as np
import pytest

from messages import CellClass
from messages.grid import OutsideMap, grid_from_classes
from planning_host.astar import (AStarConfig, GoalOccupied, NoPath, StartOccupied, goal_within_grid, height_cost,
                                 path_blocked, plan_path)

FREE, HC, OBS, UNX = CellClass.FREE, CellClass.HEIGHT_CONSTRAINED, CellClass.OBSTACLE, CellClass.UNEXPLORED


def _classes_on_path(grid, path):
    return grid.cell_class[path.cells_rc[:, 0], path.cells_rc[:, 1]]


def _assert_connected(path):
    steps = np.abs(np.diff(path.cells_rc, axis=0))
    assert np.all(steps.max(axis=1) == 1), "consecutive path cells must be 8-neighbours"


def test_detours_around_an_obstacle_row():
    cls = np.full((20, 20), FREE, dtype=np.uint8)
    cls[10, 3:17] = OBS  # a row of obstacles between start and goal, open at both ends
    grid = grid_from_classes(cls)
    start, goal = np.array([5.0, 2.5]), np.array([5.0, 8.0])
    path = plan_path(grid, start, goal)
    _assert_connected(path)
    assert not np.any(_classes_on_path(grid, path) == OBS)
    np.testing.assert_allclose(path.waypoints_xy_m[0], start)
    np.testing.assert_allclose(path.waypoints_xy_m[-1], goal)
    # the only ways around pass x < 1.5 or x > 8.5
    xs_at_row = path.waypoints_xy_m[path.cells_rc[:, 0] == 10, 0]
    assert xs_at_row.size and np.all((xs_at_row < 1.5) | (xs_at_row > 8.5))
    assert path.length_m > np.linalg.norm(goal - start) + 3.0


def test_goes_under_a_height_constrained_region_when_it_is_the_only_way():
    cls = np.full((20, 20), FREE, dtype=np.uint8)
    heights = np.full((20, 20), np.inf, dtype=np.float32)
    cls[10, :] = OBS
    cls[9:12, 9:11] = HC  # an arch through the wall
    heights[9:12, 9:11] = 0.75
    heights[cls == OBS] = 0.2
    grid = grid_from_classes(cls, admissible_height_m=heights)
    path = plan_path(grid, np.array([2.0, 2.0]), np.array([8.0, 8.0]))
    on = _classes_on_path(grid, path)
    assert np.any(on == HC) and not np.any(on == OBS)


def test_walks_around_a_height_constrained_region_when_a_short_detour_exists():
    cls = np.full((20, 20), FREE, dtype=np.uint8)
    heights = np.full((20, 20), np.inf, dtype=np.float32)
    cls[10, :] = OBS
    heights[10, :] = 0.2
    cls[10, 9:11] = HC  # arch straight ahead (0.72 m admissible)
    heights[10, 9:11] = 0.72
    cls[10, 13] = FREE  # a free gap 1.5 m to the side
    heights[10, 13] = np.inf
    grid = grid_from_classes(cls, admissible_height_m=heights)
    path = plan_path(grid, np.array([5.0, 2.0]), np.array([5.0, 8.0]))
    on = _classes_on_path(grid, path)
    assert not np.any(on == HC)
    assert np.any((path.cells_rc[:, 0] == 10) & (path.cells_rc[:, 1] == 13))
    # with the height weight switched off the direct arch wins
    direct = plan_path(grid, np.array([5.0, 2.0]), np.array([5.0, 8.0]), AStarConfig(w_explored=(1.0, 0.0)))
    assert np.any(_classes_on_path(grid, direct) == HC)


def test_prefers_explored_over_unexplored_cells():
    cls = np.full((20, 20), FREE, dtype=np.uint8)
    cls[4:16, 9:11] = UNX  # an unexplored strip on the straight line
    grid = grid_from_classes(cls)
    start, goal = np.array([5.0, 0.5]), np.array([5.0, 9.5])
    path = plan_path(grid, start, goal)
    assert not np.any(_classes_on_path(grid, path) == UNX)
    # the same block explored and free: the straight line is taken
    straight = plan_path(grid_from_classes(np.full((20, 20), FREE, dtype=np.uint8)), start, goal)
    assert straight.length_m < path.length_m


def test_crosses_unexplored_space_when_nothing_else_is_known():
    grid = grid_from_classes(np.full((20, 20), UNX, dtype=np.uint8))
    path = plan_path(grid, np.array([1.0, 1.0]), np.array([9.0, 9.0]))
    assert path.length_m == pytest.approx(np.hypot(8.0, 8.0), abs=0.6)


def test_replans_when_a_new_obstacle_appears():
    cls = np.full((20, 20), FREE, dtype=np.uint8)
    grid = grid_from_classes(cls)
    start, goal = np.array([5.0, 1.0]), np.array([5.0, 9.0])
    first = plan_path(grid, start, goal)
    assert not path_blocked(first, grid)
    cls2 = cls.copy()
    cls2[10, 6:14] = OBS  # a new wall segment across the old path
    grid2 = grid_from_classes(cls2, stamp_s=1.0)
    assert path_blocked(first, grid2)
    second = plan_path(grid2, start, goal)
    assert not np.any(_classes_on_path(grid2, second) == OBS)
    assert second.length_m > first.length_m
    assert np.all(cls == FREE), "planning must not mutate the input map"


def test_no_corner_cutting_between_diagonal_obstacles():
    cls = np.full((6, 6), FREE, dtype=np.uint8)
    cls[:, 3] = OBS
    cls[2, 3] = FREE  # one gap, reachable only straight through
    cls[2, 2] = OBS   # ... now blocked from the left except diagonally past two obstacle corners
    grid = grid_from_classes(cls)
    with pytest.raises(NoPath):
        # from (row 3, col 1) the gap (2, 3) needs the diagonal (3,2)->(2,3) between (2,2) and (3,3)
        plan_path(grid, grid.cell_center(np.array([0, 0])), grid.cell_center(np.array([0, 5])))


def test_typed_errors_for_occupied_start_goal_and_no_path():
    cls = np.full((10, 10), FREE, dtype=np.uint8)
    cls[0, 0] = OBS
    cls[9, 9] = OBS
    grid = grid_from_classes(cls)
    with pytest.raises(StartOccupied):
        plan_path(grid, np.array([0.2, 0.2]), np.array([2.0, 2.0]))
    with pytest.raises(GoalOccupied):
        plan_path(grid, np.array([2.0, 2.0]), np.array([4.8, 4.8]))
    walled = cls.copy()
    walled[5, :] = OBS
    with pytest.raises(NoPath):
        plan_path(grid_from_classes(walled), np.array([2.0, 1.0]), np.array([2.0, 4.0]))
    with pytest.raises(OutsideMap):
        plan_path(grid, np.array([-1.0, 2.0]), np.array([2.0, 2.0]))


def test_a_goal_beyond_the_map_is_approached_through_the_nearest_passable_border_cell():
    cls = np.full((10, 10), UNX, dtype=np.uint8)  # 5 m x 5 m, origin (0, 0)
    grid = grid_from_classes(cls)
    inside = np.array([2.0, 3.0])
    target, clamped = goal_within_grid(grid, inside)
    assert not clamped and np.allclose(target, inside)
    target, clamped = goal_within_grid(grid, np.array([12.0, 2.6]))
    assert clamped and np.allclose(target, [4.75, 2.75])
    cls[5, 9] = OBS  # that border cell is now an obstacle: the next nearest passable one
    target, _ = goal_within_grid(grid_from_classes(cls), np.array([12.0, 2.6]))
    assert np.allclose(target, [4.75, 2.25])
    path = plan_path(grid_from_classes(cls), np.array([0.5, 2.5]), target)
    assert np.allclose(path.waypoints_xy_m[-1], target)
    walled = np.full((10, 10), FREE, dtype=np.uint8)
    walled[0, :] = walled[-1, :] = walled[:, 0] = walled[:, -1] = OBS
    with pytest.raises(NoPath):
        goal_within_grid(grid_from_classes(walled), np.array([12.0, 2.6]))


def test_height_cost_grows_as_the_ceiling_drops():
    cls = np.array([[HC, HC, HC, FREE]], dtype=np.uint8)
    heights = np.array([[0.7, 0.85, 0.99, np.inf]], dtype=np.float32)
    eta_h = height_cost(grid_from_classes(cls, admissible_height_m=heights))[0]
    assert eta_h[0] == pytest.approx(1.0)
    assert eta_h[0] > eta_h[1] > eta_h[2] > 0.0
    assert eta_h[3] == 0.0


def test_a_100_m_cluttered_map_is_crossed_without_touching_an_obstacle():
    # its speed is benchmarks/bench_global.py's, not a timed test's
    rng = np.random.default_rng(7)
    cls = np.where(rng.random((200, 200)) < 0.2, OBS, FREE).astype(np.uint8)
    cls[:3, :3] = FREE
    cls[-3:, -3:] = FREE
    grid = grid_from_classes(cls)
    path = plan_path(grid, np.array([0.5, 0.5]), np.array([99.5, 99.5]))
    assert not np.any(_classes_on_path(grid, path) == OBS)
    assert np.allclose(path.waypoints_xy_m[[0, -1]], [[0.5, 0.5], [99.5, 99.5]])


# --- the robot's footprint on fine grids -------------------------------------------------------
FOOT = AStarConfig(r_robot_m=0.35, clearance_m=0.6)


def _wall_with_opening(res: float, wall_x: float, open_lo: float, open_m: float, size_m: float = 8.0):
    """A 0.1 m thick wall across the map at x = wall_x with an opening [open_lo, open_lo + open_m]
    in y, rasterized as a perception grid would: every cell the wall's solid overlaps is an obstacle."""
    n = int(round(size_m / res))
    c = (np.arange(n) + 0.5) * res
    X, Y = np.meshgrid(c, c)
    half = res / 2
    in_wall_x = (X + half > wall_x - 0.05) & (X - half < wall_x + 0.05)
    in_opening = (Y - half >= open_lo) & (Y + half <= open_lo + open_m)  # cells wholly in the opening
    cls = np.full((n, n), FREE, dtype=np.uint8)
    cls[in_wall_x & ~in_opening] = OBS
    return grid_from_classes(cls, resolution_m=res)


@pytest.mark.parametrize("seed", range(12))
def test_a_0_9_m_opening_passes_wherever_it_lies_on_0_1_m_cells(seed):
    rng = np.random.default_rng(seed)
    wall_x, lo = 4.0 + rng.uniform(0.0, 0.1), 3.0 + rng.uniform(0.0, 0.1)
    grid = _wall_with_opening(0.1, wall_x, lo, 0.9)
    path = plan_path(grid, np.array([1.0, 1.0]), np.array([7.0, 6.5]), FOOT)
    crossing = path.waypoints_xy_m[np.argmin(np.abs(path.waypoints_xy_m[:, 0] - wall_x))]
    assert lo + 0.3 <= crossing[1] <= lo + 0.6, f"crossed the wall at {crossing} (opening {lo:.3f} + 0.9)"
    # every waypoint keeps r_robot less half a cell from every obstacle cell's centre
    obs = grid.all_cell_centers()[grid.cell_class == OBS]
    d = np.min(np.hypot(*(path.waypoints_xy_m[1:-1, None, :] - obs[None]).transpose(2, 0, 1)), axis=1)
    assert d.min() >= 0.35 - 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_no_path_through_a_0_6_m_gap(seed):
    rng = np.random.default_rng(100 + seed)
    grid = _wall_with_opening(0.1, 4.0 + rng.uniform(0.0, 0.1), 3.0 + rng.uniform(0.0, 0.1), 0.6)
    with pytest.raises(NoPath):
        plan_path(grid, np.array([1.0, 1.0]), np.array([7.0, 6.5]), FOOT)
    plan_path(grid, np.array([1.0, 1.0]), np.array([7.0, 6.5]))  # without the footprint it would pass


def test_inflation_by_the_planning_radius_at_0_1_and_0_5_m():
    from planning_host.astar import traversable

    for res in (0.1, 0.5):
        cls = np.full((41, 41), FREE, dtype=np.uint8)
        cls[20, 20] = OBS
        grid = grid_from_classes(cls, resolution_m=res)
        ok = traversable(grid, FOOT)
        rows, cols = np.mgrid[:41, :41]
        d = np.hypot(rows - 20, cols - 20) * res
        np.testing.assert_array_equal(ok, d >= 0.35 - 1e-9)
        if res == 0.5:  # the paper's grid: only the obstacle cell itself is lost
            assert np.count_nonzero(~ok) == 1
    # a robot standing inside the inflated zone may walk out of it, not deeper in
    cls = np.full((60, 60), FREE, dtype=np.uint8)
    cls[:, 30] = OBS
    grid = grid_from_classes(cls, resolution_m=0.1)
    start = np.array([2.85, 3.0])  # 0.2 m from the wall's cell centres
    path = plan_path(grid, start, np.array([1.0, 3.0]), FOOT)
    assert path.waypoints_xy_m[1, 0] <= start[0]


def test_no_path_through_a_seen_wall_with_an_unexplored_gap():
    # a wall seen except for 0.5 m in the middle (unexplored): narrower than the planning
    # diameter, so no shortcut through it; a 1.0 m unexplored stretch is a possible opening
    for gap_m, passes in ((0.5, False), (1.0, True)):
        cls = np.full((80, 80), FREE, dtype=np.uint8)
        cls[:, 40] = OBS
        n = int(round(gap_m / 0.1))
        cls[40:40 + n, 40] = UNX
        grid = grid_from_classes(cls, resolution_m=0.1)
        if passes:
            plan_path(grid, np.array([1.0, 4.0]), np.array([7.0, 4.0]), FOOT)
        else:
            with pytest.raises(NoPath):
                plan_path(grid, np.array([1.0, 4.0]), np.array([7.0, 4.0]), FOOT)


def test_blocked_cells_are_impassable():
    cls = np.full((40, 40), FREE, dtype=np.uint8)
    grid = grid_from_classes(cls, resolution_m=0.1)
    blocked = np.zeros(grid.shape, dtype=bool)
    blocked[:, 20] = True
    with pytest.raises(NoPath):
        plan_path(grid, np.array([0.5, 2.0]), np.array([3.5, 2.0]), FOOT, blocked=blocked)
