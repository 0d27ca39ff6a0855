"""Going to look: frontiers, the walls the robot has seen, unreachable goals, stalls."""

import math

import numpy as np
import pytest

import messages as m
from messages import CellClass
from messages.grid import grid_from_classes
from planning_host.exploration import StallMonitor, WallMemory, frontier_target
from planning_host.navigator import NavInputs, Navigator, Outcome, Pose, RobotStatus
from planning_host.params import PlanningHostParams

from tests.planning_host.core_loop import drive

FREE, OBS, UNX = CellClass.FREE, CellClass.OBSTACLE, CellClass.UNEXPLORED


@pytest.fixture(scope="module")
def nav():
    navigator = Navigator(PlanningHostParams(slope_switching=False))
    yield navigator


def _inputs(t, xy, grid):
    return NavInputs(t, Pose(np.asarray(xy, dtype=float), 0.0), RobotStatus(0.95, 0.0), grid)


def test_wall_memory_keeps_a_seen_wall_when_the_map_forgets_it():
    cls = np.full((40, 40), FREE, dtype=np.uint8)
    cls[:, 20] = OBS
    memory = WallMemory()
    first = grid_from_classes(cls, resolution_m=0.1)
    assert not memory.update(first).any()
    forgot = cls.copy()
    forgot[:, 20] = UNX
    forgot[:10, 20] = FREE  # ...and part of it seen free since: new evidence wins
    # the next map's window moved by 3 cells along x: memory is in world cells
    moved = grid_from_classes(np.roll(forgot, -3, axis=1), resolution_m=0.1, origin_xy_m=(0.3, 0.0))
    mask = memory.update(moved)
    assert set(np.flatnonzero(mask.any(axis=0))) == {17}
    assert mask[:, 17].sum() == 30 and not mask[:10, 17].any()
    assert len(memory) == 30


def test_the_navigator_never_routes_through_a_wall_it_has_seen(nav):
    nav.cancel(forget_walls=True)
    cls = np.full((60, 100), FREE, dtype=np.uint8)
    cls[:, 50] = OBS
    cls[50:58, 50] = FREE  # the only opening, far to the side
    seen = grid_from_classes(cls, resolution_m=0.1)
    nav.set_goal(np.array([8.0, 2.0]))
    out = nav.global_cycle(_inputs(0.0, [2.0, 2.0], seen))
    assert out.path.status is m.PathStatus.OK and np.max(out.path.waypoints_xy_m[:, 1]) > 5.0
    forgotten = cls.copy()
    forgotten[10:40, 50] = UNX  # the map no longer shows 3 m of that wall
    out = nav.global_cycle(_inputs(1.0, [2.0, 2.0], grid_from_classes(forgotten, resolution_m=0.1, stamp_s=1.0)))
    assert out.path.status is m.PathStatus.OK
    assert np.max(out.path.waypoints_xy_m[:, 1]) > 5.0, "the path went through the wall seen before"


def test_exploration_picks_a_frontier_when_the_goal_region_is_unknown(nav):
    nav.cancel(forget_walls=True)
    cls = np.full((60, 120), UNX, dtype=np.uint8)
    cls[:, :40] = FREE  # the robot's surroundings are known, the goal region is not
    cls[20:40, 39] = OBS
    grid = grid_from_classes(cls, resolution_m=0.1)
    nav.set_goal(np.array([10.0, 3.0]))
    out = nav.global_cycle(_inputs(0.0, [1.0, 3.0], grid))
    assert nav.outcome is Outcome.EXPLORING and out.path.exploring
    assert [e.kind for e in out.events] == [m.EventKind.INFO] and "going to look" in out.events[0].detail
    f = grid.cell_of(out.path.frontier_xy_m)
    assert cls[f] == FREE and (cls[f[0] - 1:f[0] + 2, f[1] - 1:f[1] + 2] == UNX).any()  # a frontier cell
    assert out.local_plan is not None


def test_with_no_path_it_walks_to_the_frontier_nearest_the_goal():
    # the goal lies in a walled, known room; beside the robot an unexplored pocket (a frontier)
    frontier_params = PlanningHostParams(slope_switching=False)
    cls = np.full((60, 120), FREE, dtype=np.uint8)
    cls[10:50, 80] = cls[10:50, 110] = OBS
    cls[10, 80:111] = cls[49, 80:111] = OBS
    cls[0:10, 30:45] = UNX  # a pocket the robot has not looked into
    grid = grid_from_classes(cls, resolution_m=0.1)
    passable = np.ones(grid.shape, dtype=bool)
    passable[cls == OBS] = False
    target = frontier_target(grid, passable, grid.cell_of([1.0, 3.0]), np.array([9.5, 3.0]), [], 0.5)
    pocket = grid.all_cell_centers()[cls == UNX]
    assert target is not None and cls[grid.cell_of(target)] == FREE
    assert np.min(np.hypot(*(pocket - target).T)) <= 1.0 + 1e-9  # a place to look into the pocket from
    nav = Navigator(frontier_params)
    # bounded: the frontiers around the pocket are each walked to and looked into, facing them
    # (turning at 20 deg/s); about 75 s of simulated time
    result = drive(nav, grid, [1.0, 3.0], [9.5, 3.0], duration_s=120.0,
                   until=lambda n, r: n.outcome is Outcome.UNREACHABLE)
    kinds = [(e.kind, e.severity) for _, e in result.events]
    assert (m.EventKind.INFO, m.Severity.INFO) in kinds  # exploring
    assert nav.counts["frontiers"] >= 1 and nav.visited_xy
    assert nav.outcome is Outcome.UNREACHABLE and result.t_s < 120.0


def test_an_unreachable_goal_is_reported_within_a_bounded_number_of_cycles(nav):
    nav.cancel(forget_walls=True)
    cls = np.full((60, 120), FREE, dtype=np.uint8)
    cls[10:50, 80] = cls[10:50, 110] = OBS
    cls[10, 80:111] = cls[49, 80:111] = OBS
    grid = grid_from_classes(cls, resolution_m=0.1)
    nav.set_goal(np.array([9.5, 3.0]))
    events = []
    for k in range(nav.params.unreachable_cycles + 2):
        inp = _inputs(float(k), [1.0, 3.0], grid)
        out = nav.global_cycle(inp)
        events += list(out.events)
        command = nav.reactive_cycle(inp).command
        assert command is not None and np.allclose(command[[0, 1, 3]], 0.0)  # stopped in place
        if k == nav.params.unreachable_cycles - 1:
            assert nav.outcome is Outcome.UNREACHABLE
    assert [e.kind for e in events] == [m.EventKind.NO_PATH, m.EventKind.NO_PATH]
    assert events[-1].severity is m.Severity.ERROR and "unreachable" in events[-1].detail


def test_stall_monitor():
    s = StallMonitor(window_s=10.0, progress_m=0.3)
    assert not any(s.update(t, 5.0 - 0.05 * t) for t in range(0, 30))  # 0.05 m/s: progress
    assert not any(s.update(30.0 + t, 3.5) for t in range(0, 10))  # progress again at 30 s, then none
    assert not s.update(35.0, 3.9)  # flickering by 0.4 m (A* switching cells) is no new way
    assert s.update(40.0, 3.45)  # ten seconds without 0.3 m of progress
    assert not s.update(41.0, 6.0)  # the way got longer (the map showed more): a new reference
    assert not any(s.update(41.0 + t, 6.0) for t in range(1, 10)) and s.update(51.0, 6.0)


def test_a_stall_is_handled_by_taking_another_way():
    # two doorways in a wall; the robot cannot get through the near one (mud the map does not show):
    # it stalls, gives that place up and goes through the other one
    cls = np.full((80, 120), FREE, dtype=np.uint8)
    cls[:, 60] = OBS
    cls[30:42, 60] = FREE  # near doorway, 1.2 m, y in [3.0, 4.2]
    cls[64:76, 60] = FREE  # far doorway, y in [6.4, 7.6]
    grid = grid_from_classes(cls, resolution_m=0.1)
    params = PlanningHostParams(slope_switching=False, stall_window_s=4.0)
    nav = Navigator(params)
    mud = lambda xy: 5.5 < xy[0] < 6.5 and 2.5 < xy[1] < 4.7  # noqa: E731
    result = drive(nav, grid, [2.0, 3.6], [10.0, 3.6], duration_s=90.0, stuck=mud)
    assert nav.counts["stalls"] >= params.stall_limit and nav.given_up
    assert np.hypot(*(result.xy - [10.0, 3.6])) < 0.5, f"ended at {result.xy} ({nav.outcome})"
    trail = np.array(result.trail)
    assert np.any((np.abs(trail[:, 1] - 6.0) < 0.2) & (trail[:, 2] > 6.0))  # through the far doorway


def test_an_unexplored_stretch_of_a_seen_wall_is_taken_for_wall(nav):
    # a room's wall seen except 0.8 m next to its corner (seen at a grazing angle): A* alone would
    # pass there (0.8 m > the planning diameter); the navigator takes it for more wall
    nav.cancel(forget_walls=True)
    cls = np.full((80, 120), FREE, dtype=np.uint8)
    cls[20:60, 60] = OBS  # the room's west wall
    cls[20, 60:100] = cls[59, 60:100] = OBS
    cls[20:60, 99] = OBS
    cls[21:59, 61:99] = UNX  # the inside, never seen
    cls[20, 61:69] = UNX  # 0.8 m of the south wall next to the corner not seen either
    grid = grid_from_classes(cls, resolution_m=0.1)
    nav.set_goal(np.array([8.0, 4.0]))
    out = nav.global_cycle(_inputs(0.0, [2.0, 1.0], grid))
    # no way into the room: the robot goes to look at the unseen stretch from outside, not through it
    assert out.path.status is m.PathStatus.OK and out.path.exploring and nav.outcome is Outcome.EXPLORING
    frontier = out.path.target_xy_m
    stretch = grid.cell_center(np.array([[20, c] for c in range(61, 69)]))
    assert frontier[1] < 2.0 and np.min(np.hypot(*(stretch - frontier).T)) <= 1.0 + 1e-9, f"looks from {frontier}"
    assert np.all(out.path.waypoints_xy_m[:, 1] < 2.0)  # it stays outside the room


def test_time_stopped_for_stale_inputs_is_no_stall():
    # the odometry held back for 8 s (a CPU hog on the robot host): the robot stops in place, and
    # once the odometry is back it has made no progress over the window, yet it did not stall
    cls = np.full((40, 80), FREE, dtype=np.uint8)
    grid = grid_from_classes(cls, resolution_m=0.1)
    params = PlanningHostParams(slope_switching=False, stall_window_s=4.0)
    nav = Navigator(params)
    nav.set_goal(np.array([7.0, 2.0]))
    nav.global_cycle(_inputs(0.0, [1.0, 2.0], grid))
    for t in range(1, 9):
        stale = NavInputs(float(t), Pose(np.array([1.0, 2.0]), 0.0), RobotStatus(0.95, 0.0), grid,
                          odom_age_s=params.stale_odom_s + 1.0)
        nav.global_cycle(stale)
        assert nav.outcome is Outcome.STALE_INPUT
    for t in (9.0, 10.0):
        out = nav.global_cycle(_inputs(t, [1.0, 2.0], grid))
        assert not any("stalled" in e.detail for e in out.events), [e.detail for e in out.events]
    assert nav.counts["stalls"] == 0
    # stale only between two global cycles (the 10 Hz reactive cycle saw it): stopped, no stall
    for k in range(1, 40):
        t = 10.0 + 0.1 * k
        if k % 10 == 0:
            nav.global_cycle(_inputs(t, [1.0, 2.0], grid))
        else:
            nav.reactive_cycle(NavInputs(t, Pose(np.array([1.0, 2.0]), 0.0), RobotStatus(0.95, 0.0), grid,
                                         odom_age_s=params.stale_odom_s + 0.1))
    nav.global_cycle(_inputs(14.0, [1.0, 2.0], grid))
    assert nav.counts["stalls"] == 0
    # and a robot that really stays put after that does stall, one window later
    for t in (15.0, 16.0, 17.0, 18.0):
        nav.global_cycle(_inputs(t, [1.0, 2.0], grid))
    assert nav.counts["stalls"] == 1


def test_a_stopped_robot_holds_the_place_where_it_settled():
    # stepping in place drifts (5-8 cm a minute on the simulated biped): once the robot has
    # settled after reaching its goal, a drift past 5 cm is walked back slowly, in the heading frame
    grid = grid_from_classes(np.full((40, 80), FREE, dtype=np.uint8), resolution_m=0.1)
    nav = Navigator(PlanningHostParams(slope_switching=False))
    nav.set_goal(np.array([3.0, 2.0]))
    nav.global_cycle(_inputs(0.0, [3.0, 2.0], grid))
    assert nav.outcome is Outcome.GOAL_REACHED

    def command(t, xy, yaw=0.0):
        inp = NavInputs(t, Pose(np.asarray(xy, dtype=float), yaw), RobotStatus(0.95, 0.0), grid)
        return nav.reactive_cycle(inp).command

    for k in range(40):  # 4 s at rest: settled at (3.0, 2.0), stop commands only
        assert np.all(command(k * 0.1, [3.0, 2.0])[[0, 1, 3]] == 0.0)
    for k in range(40, 100):  # drifting forward 8 cm, slowly
        c = command(k * 0.1, [3.0 + min(k - 40, 40) * 0.002, 2.0])
    # 8 cm ahead of the place, heading +x: walk back along -x, at most 0.05 m/s
    assert c[0] < -0.02 and abs(c[1]) < 1e-9 and np.hypot(c[0], c[1]) <= 0.05 + 1e-9
    # the same drift with the robot turned 90 deg left: the way back is to its right
    c = command(10.1, [3.08, 2.0], yaw=math.pi / 2)
    assert c[1] > 0.02 and abs(c[0]) < 1e-9
    # back at the place: stop commands again
    for k in range(30):
        c = command(10.2 + k * 0.1, [3.0, 2.0])
    assert np.all(c[[0, 1, 3]] == 0.0)
    # stale odometry: no hold, plain stop
    stale = NavInputs(14.0, Pose(np.array([3.2, 2.0]), 0.0), RobotStatus(0.95, 0.0), grid,
                      odom_age_s=nav.params.stale_odom_s + 1.0)
    assert np.all(nav.reactive_cycle(stale).command[[0, 1, 3]] == 0.0)


def test_a_way_blocked_only_far_ahead_is_walked_on_toward_the_block():
    # a corridor 1.2 m wide and 10 m long inside a building; the robot walks it. Then the map shows
    # its far end closed 6 m ahead (posts widened by depth noise at the edge of the depth range):
    # the way round outside is 14 m longer, so the robot walks on toward the block (to look) rather
    # than turn round; with the block 3 m ahead the map decides and it turns round
    cls = np.full((60, 160), UNX, dtype=np.uint8)
    cls[28:41, 0:120] = FREE  # the corridor, y in [2.8, 4.1), x in [0, 12)
    cls[27, 12:120] = cls[41, 0:120] = OBS  # its right wall leaves x < 1.2 open to a room
    cls[0:27, 0:20] = FREE  # the room, open to the unexplored space beyond x = 2
    grid = grid_from_classes(cls, resolution_m=0.1)
    nav = Navigator(PlanningHostParams(slope_switching=False))
    nav.set_goal(np.array([14.0, 3.45]))
    out = nav.global_cycle(_inputs(0.0, [2.0, 3.45], grid))
    assert out.path.status is m.PathStatus.OK and np.all(np.abs(out.path.waypoints_xy_m[:, 1] - 3.45) < 0.4)
    closed = cls.copy()
    closed[28:41, 80:82] = OBS  # x = 8.0-8.2: 6 m ahead of the robot
    out = nav.global_cycle(_inputs(1.0, [2.0, 3.45], grid_from_classes(closed, resolution_m=0.1, stamp_s=1.0)))
    assert out.path.status is m.PathStatus.OK and out.path.exploring
    assert "walking on to look" in nav.explore_detail
    ahead = out.path.waypoints_xy_m
    assert ahead[-1][0] > 6.0 and np.all(np.abs(ahead[:, 1] - 3.45) < 0.4), ahead[-1]
    # 3 m from the block: the map decides, the robot turns round to the way outside
    out = nav.global_cycle(_inputs(2.0, [5.0, 3.45], grid_from_classes(closed, resolution_m=0.1, stamp_s=2.0)))
    assert "walking on to look" not in nav.explore_detail
    assert out.path.waypoints_xy_m[1:, 0].min() < 4.0  # back toward the start
