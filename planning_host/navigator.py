"""The planning host's pure core: map, pose, robot state, goal and time in; path, plans, command
and events out. No I/O: the node (``planning_node.py``) turns messages into these inputs and the
outputs into messages; the tests and the in-process runtime drive this class as shipped.

Two cycles, as the paper runs them:

- :meth:`Navigator.global_cycle` (1 Hz): slope choice, A* to the goal (or toward it: a frontier),
  local goal, local map, local plan (in two halves around the local solve, ``global_prepare`` and
  ``global_commit``, so a host can solve on another thread: ``LocalSolve``);
- :meth:`Navigator.reactive_cycle` (10 Hz): reactive plan and the walking command.

Every cycle ends in one outcome; ``ON_OUTCOME`` says, in one place, whether the robot stops and
which event is raised when the outcome changes:

| outcome | robot | event |
|---|---|---|
| planning | the reactive plan's node-1 command | - |
| exploring (the path crosses unexplored space, or no path reaches the goal and the robot walks to the frontier nearest it) | as planning | info |
| goal reached (within ``goal_tolerance_m``) | stop in place | goal_reached |
| goal in an obstacle | stop in place | goal_rejected |
| goal cancelled (a ``Goal`` with ``cancel``: ``hcnav goal --cancel``), until a new goal | stop in place | goal_cancelled |
| no path / start in an obstacle (retried each cycle) | stop in place | no_path |
| unreachable (no path and no frontier ``unreachable_cycles`` cycles in a row) | stop in place | no_path (error) |
| solver failure | the fallback plan (tail of the last valid plan, decelerating) | solver_failure |
| stale odometry, stale map, perception host gone | stop in place | stale_input |

"Stop in place" is the command [0, 0, current walking height, 0]: the robot never rises into a
ceiling when it stops. Once settled (3 s) it holds that place: stepping in place drifts, and a
drift of more than 5 cm is walked back at up to 0.05 m/s (``PlaceHold``; not while the
odometry is stale). Goal reached, goal rejected and unreachable are final until a new goal.

Going to look (``exploration.py``): A* crosses unexplored cells (the paper's cost makes them
dearer), so a path through unknown space walks the robot toward it; when no path reaches the
goal, the robot walks to the reachable frontier nearest the goal, marks it visited on arrival and
replans; a stall (``stall_window_s`` without ``stall_progress_m`` of progress along the remaining
path) drops the plans and replans, and the ``stall_limit``-th stall near the same place gives that
place up (blocked for this goal), so A* takes another route or frontier.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

import messages as m
from messages import CellClass
from messages.grid import GridMapData, OutsideMap, grid_from_classes
from closed_loop_data import (ClosedLoopData, ClosedLoopDataError, choose_slope, closed_loop_data_path,
                              load_closed_loop_data, measured_slopes)
from planning_host.astar import (AStarConfig, GoalOccupied, NoPath, StartOccupied, goal_within_grid, obstacle_distance,
                                 plan_path, traversable)
from planning_host.exploration import (PASSABLE_REPORTED_M, StallMonitor, WallMemory, disc_mask, frontier_target,
                                       wall_continuation)
from planning_host.latency import predict_state
from planning_host.local_goal import local_goal, project_onto_path
from planning_host.local_map import LocalMap, LocalMapConfig, extract_local_map
from planning_host.ocp import local_ocp_config, reactive_ocp_config
from planning_host.params import PlanningHostParams
from planning_host.planners import (LocalPlanner, LocalPlannerConfig, Plan, ReactivePlanner, ReactivePlannerConfig,
                                    SolverFailed, command_from_plan, fallback_plan, initial_condition,
                                    wrap_angle)
from planning_host.trajopt import HOST_SOLVERS
from planning_host.view_cut import limit_to_view

__all__ = ["GlobalOutput", "NavEvent", "NavInputs", "Navigator", "Outcome", "PathOutput", "Pose",
           "ReactiveOutput", "RobotStatus", "cap_height", "load_planner_data", "slow_into"]

STATS_WINDOW = 1000
"""Solve-time statistics cover the most recent this many solves of each planner."""


class Outcome(enum.Enum):
    IDLE = "idle"
    PLANNING = "planning"
    EXPLORING = "exploring"
    GOAL_REACHED = "goal_reached"
    GOAL_REJECTED = "goal_rejected"
    CANCELLED = "cancelled"
    NO_PATH = "no_path"
    UNREACHABLE = "unreachable"
    SOLVER_FAILURE = "solver_failure"
    STALE_INPUT = "stale_input"


# outcome -> (stop the robot, event kind, severity)
ON_OUTCOME = {
    Outcome.IDLE: (False, None, None),
    Outcome.PLANNING: (False, None, None),
    Outcome.EXPLORING: (False, m.EventKind.INFO, m.Severity.INFO),
    Outcome.GOAL_REACHED: (True, m.EventKind.GOAL_REACHED, m.Severity.INFO),
    Outcome.GOAL_REJECTED: (True, m.EventKind.GOAL_REJECTED, m.Severity.WARNING),
    Outcome.CANCELLED: (True, m.EventKind.GOAL_CANCELLED, m.Severity.INFO),
    Outcome.NO_PATH: (True, m.EventKind.NO_PATH, m.Severity.WARNING),
    Outcome.UNREACHABLE: (True, m.EventKind.NO_PATH, m.Severity.ERROR),
    Outcome.SOLVER_FAILURE: (False, m.EventKind.SOLVER_FAILURE, m.Severity.WARNING),
    Outcome.STALE_INPUT: (True, m.EventKind.STALE_INPUT, m.Severity.WARNING),
}
FINAL = (Outcome.GOAL_REACHED, Outcome.GOAL_REJECTED, Outcome.UNREACHABLE)


# -- inputs and outputs ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Pose:
    """The robot's pelvis pose and velocity from the odometry (world frame)."""

    xy_m: np.ndarray
    yaw_rad: float
    vel_world_mps: np.ndarray = field(default_factory=lambda: np.zeros(2))
    yaw_rate_radps: float = 0.0
    z_m: float = math.nan  # pelvis height in the world (nan: not given)


@dataclass(frozen=True)
class RobotStatus:
    """What the robot host says of itself (``state/robot``)."""

    walking_height_m: float
    ground_slope_deg: float = 0.0


@dataclass(frozen=True)
class NavInputs:
    """One cycle's inputs: the latest of each, with the ages the node measured."""

    now_s: float
    pose: Pose | None
    robot: RobotStatus | None = None
    grid: GridMapData | None = None
    odom_age_s: float = 0.0
    map_age_s: float = 0.0
    perception_alive: bool = True
    odom_stamp_s: float | None = None  # the odometry's own stamp (latency compensation)


@dataclass(frozen=True)
class NavEvent:
    kind: m.EventKind
    severity: m.Severity
    detail: str


@dataclass(frozen=True)
class PathOutput:
    """The global path as published (``nav/global_path``); ``target_xy_m`` is what A* planned to
    (the goal, the border cell nearest it, or a frontier)."""

    status: m.PathStatus
    waypoints_xy_m: np.ndarray
    local_goal_xy_m: np.ndarray
    goal_xy_m: np.ndarray
    cost: float
    target_xy_m: np.ndarray | None = None
    exploring: bool = False
    frontier_xy_m: np.ndarray | None = None  # where the robot goes to look (exploring)


@dataclass(frozen=True)
class GlobalOutput:
    path: PathOutput | None = None
    local_plan: Plan | None = None
    local_map: LocalMap | None = None
    events: tuple[NavEvent, ...] = ()


@dataclass(frozen=True)
class LocalSolve:
    """A global cycle's local solve, prepared on the host's thread (``Navigator.global_prepare``)."""
    planner: LocalPlanner
    x_init: np.ndarray
    goal_xy_m: np.ndarray
    local_map: LocalMap
    now_s: float
    heading_rad: float | None
    path: PathOutput
    events: tuple[NavEvent, ...]
    exploring: bool
    generation: int  # the navigator's goal generation when prepared

    def solve(self) -> Plan | SolverFailed:
        """The local plan, or the solver's failure (returned, not raised: the result crosses threads)."""
        try:
            return self.planner.plan(self.x_init, self.goal_xy_m, self.local_map, self.now_s,
                                     heading_rad=self.heading_rad)
        except SolverFailed as exc:
            return exc


@dataclass(frozen=True)
class ReactiveOutput:
    plan: Plan | None = None
    plan_status: m.PlanStatus | None = None
    command: np.ndarray | None = None  # [vx, vy, q_z, yaw rate], heading frame
    command_valid: bool = True  # False while following the fallback plan
    counters: tuple[str, ...] = ()
    events: tuple[NavEvent, ...] = ()


def cap_height(c: np.ndarray, lmap: LocalMap, s_h_m: float, lowest_qz_m: float = 0.0) -> bool:
    """Lower the command's walking height ``c[2]`` to the local planner's ceiling bound
    h_min - s_h when the local map is height-constrained, never below ``lowest_qz_m`` (the local
    planner walks a ceiling within the map's tolerance below it at that height); True when it was
    lowered. The reactive planner has no ceiling constraint (paper Table II): on the 10 deg
    incline its command drifted 0.02 m above the local plan and the sensor head met the arch."""
    bound = max(lmap.h_min_m - s_h_m, lowest_qz_m)
    if not lmap.height_constrained or c[2] <= bound:
        return False
    c[2] = bound
    return True


def crouched_caution(c: np.ndarray, lmap: LocalMap | None, xy_m: np.ndarray, yaw_rad: float,
                     params: PlanningHostParams, knee_ahead_m: float) -> bool:
    """Hold the command's planar speed to ``params.caution_speed_mps`` (in place, direction kept)
    when it is crouched (height below ``caution_below_m``) and a local obstacle's square lies
    within ``caution_distance_m`` of the knee point ``knee_ahead_m`` ahead (beyond knee_radius);
    True when it was slowed. Only the knees' point: walls beside the pelvis in a straight tunnel
    do not slow it."""
    limit = params.caution_speed_mps
    if limit <= 0.0 or lmap is None or c[2] >= params.caution_below_m or lmap.obstacles_xy_m.shape[0] == 0:
        return False
    speed = float(np.hypot(c[0], c[1]))
    if speed <= limit:
        return False
    knee = np.asarray(xy_m, dtype=np.float64) + knee_ahead_m * np.array([math.cos(yaw_rad), math.sin(yaw_rad)])
    # l-infinity distance to each obstacle cell's square, less the knees' radius
    gap = float((np.max(np.abs(lmap.obstacles_xy_m - knee), axis=1) - lmap.r_obs_m - params.knee_radius_m).min())
    if gap > params.caution_distance_m:
        return False
    c[0:2] *= limit / speed
    return True


def slow_into(c: np.ndarray, data: ClosedLoopData | None, iterations: int = 12) -> bool:
    """Scale the command's planar velocity ``c[0:2]`` down until (vx, vy, q_z) lies in X_cfeas
    (``data``), in place; True when it was scaled. A height capped under a ceiling would otherwise
    leave a fast-and-crouched command, the very thing X_cfeas forbids. X_cfeas is convex, so when
    standing at that height is inside, the largest inside scale is found by bisection; when it
    is not, the command is left to the robot host's gate."""
    if data is None:
        return False
    p = np.array([[c[0], c[1], c[2]]])
    if bool(data.contains(p, tol=1e-9)[0]) or not bool(data.contains(np.array([[0.0, 0.0, c[2]]]), tol=1e-9)[0]):
        return False
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if bool(data.contains(np.array([[mid * c[0], mid * c[1], c[2]]]), tol=1e-9)[0]) else (lo, mid)
    c[0:2] *= lo
    return True


def load_planner_data(params: PlanningHostParams) -> tuple[dict[float, ClosedLoopData], str | None]:
    """``slope_deg``'s closed-loop data first, then (with ``slope_switching``) every other slope's
    in ``data_dir``; ``({}, reason)`` when any file is missing or broken (the robot would walk
    that slope on wrong data)."""
    first = float(params.slope_deg)
    others = measured_slopes(Path(params.data_dir)) if params.slope_switching else []
    loaded: dict[float, ClosedLoopData] = {}
    for slope in [first] + [s for s in others if s != first]:
        path = closed_loop_data_path(slope, Path(params.data_dir))
        try:
            loaded[slope] = load_closed_loop_data(path, expected_slope_deg=slope)
        except ClosedLoopDataError as exc:
            return {}, f"closed-loop data {path}: {exc} (produce it with `hcnav characterize`)"
    return loaded, None


class WalkedSlope:
    """The ground slope along the way walked, from the odometry: the stance foot's height (pelvis
    z less the estimated walking height q_z) against the distance walked along the heading, a
    least-squares line over the last ``window_m`` (0.6 m) once at least ``min_span_m`` (0.4 m)
    was walked.

    The estimator's slope (``state/robot`` ground_slope_deg, a normalised-LMS gradient over
    consecutive footholds) moves slowly with short crouched steps, whose sideways spacing dilutes
    its along-heading update: on an 8.3 deg slope it read 1.6 deg 0.1 m in, 3.8 deg 0.5 m in and
    5.7 deg 1.6 m in, so a crouched robot walked up under an arch on the flat data (047_slope,
    docs/worlds.md). This track reads the slope within about a step of the window."""

    def __init__(self, window_m: float = 0.6, min_span_m: float = 0.4, max_samples: int = 400) -> None:
        self.window_m, self.min_span_m = window_m, min_span_m
        self._samples: deque[tuple[float, float]] = deque(maxlen=max_samples)
        self._s = 0.0
        self._last_xy: np.ndarray | None = None

    def reset(self) -> None:
        self._samples.clear()
        self._last_xy = None

    def add(self, xy_m: np.ndarray, yaw_rad: float, z_m: float, walking_height_m: float) -> None:
        xy = np.asarray(xy_m, dtype=np.float64)
        if not (math.isfinite(z_m) and math.isfinite(walking_height_m) and np.all(np.isfinite(xy))):
            return
        if self._last_xy is not None:
            self._s += float((xy - self._last_xy) @ np.array([math.cos(yaw_rad), math.sin(yaw_rad)]))
        self._last_xy = xy
        self._samples.append((self._s, z_m - walking_height_m))
        while self._samples and abs(self._s - self._samples[0][0]) > self.window_m:
            self._samples.popleft()

    def slope_deg(self) -> float | None:
        """The walked slope (+ uphill along the heading), or None before ``min_span_m`` was walked."""
        if len(self._samples) < 3:
            return None
        s, z = np.array(self._samples).T
        if float(s.max() - s.min()) < self.min_span_m:
            return None
        ds = s - s.mean()
        return math.degrees(math.atan(float(ds @ (z - z.mean())) / float(ds @ ds)))


class SwayFilter:
    """The pelvis position without the gait's sideways sway, for the planners' initial state.

    A walking biped's pelvis swings from foot to foot once per two steps (the lateral orbit of its
    stepping); planned from the swaying position, each reactive plan corrects a sway the next
    steps undo, and its sideways commands feed the sway. Over the samples of the last
    ``window_s`` (one full sway, two steps) the mean position and the mean velocity are free of
    the sway, which averages out over its period; the filtered position is the mean position
    carried to the newest sample's time at the mean velocity, so a steady walk does not lag.
    (A straight-line fit in time was tried first: its end point swung with 0.9 of the sway.)
    With fewer than 4 samples, less than half a window of them, or ``window_s`` 0: the raw position."""

    def __init__(self, window_s: float, max_samples: int = 64) -> None:
        self.window_s = window_s
        self._samples: deque[tuple[float, float, float, float, float]] = deque(maxlen=max_samples)

    def reset(self) -> None:
        self._samples.clear()

    def add(self, stamp_s: float, xy_m: np.ndarray, vel_mps: np.ndarray) -> None:
        if self.window_s <= 0.0 or not (math.isfinite(stamp_s) and np.all(np.isfinite(xy_m))
                                        and np.all(np.isfinite(vel_mps))):
            return
        if self._samples and stamp_s <= self._samples[-1][0]:
            if stamp_s < self._samples[-1][0]:
                self._samples.clear()   # time went back (a replay, a reset clock)
            else:
                return   # the same odometry sample again
        self._samples.append((stamp_s, float(xy_m[0]), float(xy_m[1]), float(vel_mps[0]), float(vel_mps[1])))
        # keep the samples strictly inside one window: equally spaced over one sway period, the
        # sway's samples sum to zero
        while self._samples and stamp_s - self._samples[0][0] >= self.window_s - 1e-9:
            self._samples.popleft()

    def xy(self, raw_xy_m: np.ndarray) -> np.ndarray:
        raw = np.asarray(raw_xy_m, dtype=np.float64)
        if self.window_s <= 0.0 or len(self._samples) < 4:
            return raw
        t, x, y, vx, vy = np.array(self._samples).T
        if float(t[-1] - t[0]) < 0.5 * self.window_s:
            return raw
        lead = float(t[-1] - t.mean())
        fit = np.array([x.mean() + vx.mean() * lead, y.mean() + vy.mean() * lead])
        # the newest sample is the robot's: the filter only moves it by the sway (a jump of more
        # than a sway, a teleport or a relocalization, starts the window again from it)
        if float(np.abs(fit - raw).max()) > 0.3:
            self.reset()
            return raw
        return fit


class PlaceHold:
    """Holding the place where a stopped robot settled.

    A biped told to stop steps in place, and stepping in place drifts: 5-8 cm a minute on the
    simulated biped (forward standing, backward crouched), enough to touch an obstacle it
    stopped beside within minutes. ``settle_s`` after a stop began, the pelvis position (averaged
    over steps: ``average_s``, the sway is +-5 cm) is the place; while the averaged position is
    more than ``start_m`` from it, the stop command carries a walk back at ``gain_per_s`` times the
    error, at most ``max_speed_mps``, until within ``done_m``. ``release`` ends the hold (the robot
    moves on, or the odometry is stale)."""

    def __init__(self, settle_s: float = 3.0, average_s: float = 0.8, start_m: float = 0.05,
                 done_m: float = 0.02, gain_per_s: float = 0.5, max_speed_mps: float = 0.05) -> None:
        self.settle_s, self.average_s, self.start_m, self.done_m = settle_s, average_s, start_m, done_m
        self.gain_per_s, self.max_speed_mps = gain_per_s, max_speed_mps
        self.release()

    def release(self) -> None:
        self._since_s: float | None = None
        self._last_s: float | None = None
        self._mean_xy: np.ndarray | None = None
        self.place_xy: np.ndarray | None = None
        self.correcting = False

    def velocity(self, now_s: float, xy_m: np.ndarray, yaw_rad: float) -> np.ndarray:
        """(vx, vy) in the heading frame for a stop command at ``now_s``."""
        xy = np.asarray(xy_m, dtype=np.float64)
        if self._since_s is None:
            self._since_s, self._last_s, self._mean_xy = now_s, now_s, xy.copy()
            return np.zeros(2)
        dt = max(now_s - self._last_s, 0.0)
        self._last_s = now_s
        self._mean_xy += min(dt / self.average_s, 1.0) * (xy - self._mean_xy)
        if self.place_xy is None:
            if now_s - self._since_s >= self.settle_s:
                self.place_xy = self._mean_xy.copy()
            return np.zeros(2)
        error = self.place_xy - self._mean_xy
        distance = float(np.hypot(*error))
        self.correcting = distance > (self.done_m if self.correcting else self.start_m)
        if not self.correcting:
            return np.zeros(2)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        body = np.array([c * error[0] + s * error[1], -s * error[0] + c * error[1]]) * self.gain_per_s
        speed = float(np.hypot(*body))
        return body * (self.max_speed_mps / speed) if speed > self.max_speed_mps else body


class Navigator:
    """The planning host's state between cycles and the two cycles (see the module docstring)."""

    def __init__(self, params: PlanningHostParams = PlanningHostParams(),
                 data_by_slope: dict[float, ClosedLoopData] | None = None) -> None:
        self.params = params
        if data_by_slope is None:
            data_by_slope, self.data_error = load_planner_data(params)
        else:
            self.data_error = None if data_by_slope else "no closed-loop data given"
        local_options, options = HOST_SOLVERS[params.solver]
        common = {"use_cfeas": params.use_feasible_set, "r_robot_m": params.r_robot_m, "s_h_m": params.s_h_m,
                  "s_obs_m": params.s_obs_m, "knee_radius_m": params.knee_radius_m}
        # One planner pair per measured slope, built up front (building takes seconds; switching
        # on a slope must not). A pair's warm start is used only while it is recent.
        self.planner_sets: dict[float, tuple] = {}
        for slope, data in data_by_slope.items():
            data = limit_to_view(data, params.max_backward_mps, params.view_half_angle_deg,
                                 params.view_lateral_allowance_mps)
            self.planner_sets[slope] = (
                data, LocalPlanner(data, LocalPlannerConfig(ocp=local_ocp_config(**common)), local_options),
                ReactivePlanner(data, ReactivePlannerConfig(ocp=reactive_ocp_config(n_obs_max=6, **common)), options))
        self.active_slope_deg = float(params.slope_deg) if float(params.slope_deg) in self.planner_sets \
            else (next(iter(self.planner_sets)) if self.planner_sets else float(params.slope_deg))
        self.astar = AStarConfig(r_robot_m=params.r_robot_m, clearance_m=params.astar_clearance_m,
                                 unexplored_step_cost=params.astar_unexplored_step_cost)
        self.local_map_config = LocalMapConfig(length_m=2.75 + params.local_map_rear_m, rear_m=params.local_map_rear_m,
                                               obstacle_spacing_m=params.obstacle_spacing_m,
                                               max_obstacles=params.max_local_obstacles)
        # the compiled A* search is loaded (or compiled, once per machine) here, not in the first cycle
        plan_path(grid_from_classes(np.full((3, 3), CellClass.FREE, dtype=np.uint8)), np.array([0.25, 0.25]),
                  np.array([1.25, 1.25]), self.astar)
        self.walls = WallMemory()
        self.stall = StallMonitor(params.stall_window_s, params.stall_progress_m)
        self.solve_times_s = {"local": deque(maxlen=STATS_WINDOW), "reactive": deque(maxlen=STATS_WINDOW)}
        self.counts = {"commands": 0, "invalid_commands": 0, "stalls": 0, "frontiers": 0}
        self.goal: np.ndarray | None = None
        self.outcome = Outcome.IDLE
        self.last_command: np.ndarray | None = None
        self._hold = PlaceHold()
        self.walked_slope = WalkedSlope()
        self.sway = SwayFilter(params.pose_sway_window_s)
        self._generation = 0  # +1 on every goal change: a local solve under way for an older one is dropped
        self._clear_goal_state()

    def _clear_goal_state(self) -> None:
        self._generation += 1
        self.path_xy: np.ndarray | None = None
        self.target_xy: np.ndarray | None = None
        self.exploring = False
        self.local_plan: Plan | None = None
        self.local_map: LocalMap | None = None
        self.reactive_plan: Plan | None = None
        self.last_valid_reactive: Plan | None = None
        self.visited_xy: list[tuple[float, float]] = []   # frontiers reached
        self.counts_goal = {"frontiers": 0}
        self.given_up: list[tuple[float, float, float]] = []  # discs blocked after repeated stalls
        self._stall_places: list[tuple[float, float]] = []
        self._failed_cycles = 0
        self.frontier_xy: np.ndarray | None = None
        self.explore_detail = ""
        self.more_obstacles: np.ndarray | None = None  # the unseen continuation of walls
        self._look_xy: np.ndarray | None = None  # where the robot last turned to look
        self._kept_way: np.ndarray | None = None  # the way walked on toward a far block (_keep_going)
        self._look_count = 0
        self.stall.reset()

    # -- the closed-loop data and planners of the active slope ------------------------------------
    @property
    def data(self) -> ClosedLoopData | None:
        return self.planner_sets[self.active_slope_deg][0] if self.planner_sets else None

    @property
    def local(self) -> LocalPlanner:
        return self.planner_sets[self.active_slope_deg][1]

    @property
    def reactive(self) -> ReactivePlanner:
        return self.planner_sets[self.active_slope_deg][2]

    # -- goal and outcome ---------------------------------------------------------------------------
    def set_goal(self, goal_xy_m: np.ndarray) -> tuple[NavEvent, ...]:
        """A new goal (the same goal again is ignored: an operator repeating it until acknowledged)."""
        goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(goal)):
            return (NavEvent(m.EventKind.GOAL_REJECTED, m.Severity.WARNING, f"goal {goal.tolist()} is not finite"),)
        if self.data is None:
            return (NavEvent(m.EventKind.GOAL_REJECTED, m.Severity.ERROR, f"cannot plan: {self.data_error}"),)
        if self.goal is not None and np.allclose(goal, self.goal, atol=1e-3):
            return ()
        self.goal = goal
        self._clear_goal_state()
        return self._set_outcome(Outcome.PLANNING, f"new goal ({goal[0]:.2f}, {goal[1]:.2f})")

    def apply_params(self, params: PlanningHostParams) -> None:
        """New parameters between cycles; only fields read every cycle take effect (the planners,
        A* and local-map settings are built at construction: those need a restart)."""
        self.params = params
        self.sway.window_s = params.pose_sway_window_s

    def cancel(self, forget_walls: bool = False) -> None:
        """Forget the goal and everything planned for it (the planners stay built); with
        ``forget_walls`` also the walls seen (a robot carried to another place)."""
        self.goal, self.outcome, self.last_command = None, Outcome.IDLE, None
        self._clear_goal_state()
        if forget_walls:
            self.walls = WallMemory()

    def cancel_goal(self) -> tuple[NavEvent, ...]:
        """The operator's cancel: the goal and its plans are dropped and the robot stops in place
        at every reactive cycle (outcome ``cancelled``) until a new goal, which may be the same one."""
        if self.goal is None:
            return (NavEvent(m.EventKind.INFO, m.Severity.INFO, "cancel: no goal to cancel"),)
        detail = f"goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}) cancelled"
        self.goal = None
        self._clear_goal_state()
        self.outcome = Outcome.CANCELLED
        return (NavEvent(m.EventKind.GOAL_CANCELLED, m.Severity.INFO, detail),)

    def _set_outcome(self, outcome: Outcome, detail: str) -> tuple[NavEvent, ...]:
        if outcome is self.outcome:
            return ()
        self.outcome = outcome
        _, kind, severity = ON_OUTCOME[outcome]
        return () if kind is None else (NavEvent(kind, severity, f"{outcome.value}: {detail}"),)

    def _stale(self, inp: NavInputs) -> str | None:
        if not inp.perception_alive:
            return "perception host gone"
        p = self.params
        for name, present, age, limit_s in (("odometry", inp.pose is not None, inp.odom_age_s, p.stale_odom_s),
                                            ("map", inp.grid is not None, inp.map_age_s, p.stale_map_s)):
            if not present:
                return f"no {name} yet"
            if age > limit_s:
                return f"{name} older than {limit_s} s"
        return None

    def _height_now(self, inp: NavInputs) -> float:
        if self.last_command is not None:
            return float(self.last_command[2])
        return float(inp.robot.walking_height_m) if inp.robot is not None else 1.0

    def _x_init(self, inp: NavInputs, lead_s: float = 0.0) -> np.ndarray:
        pose = inp.pose
        x0 = initial_condition(self.sway.xy(pose.xy_m), pose.yaw_rad, self.reactive_plan, inp.now_s,
                               self._height_now(inp))
        if self.params.initial_velocity == "measured":
            x0[4:6] = pose.vel_world_mps[:2]
            x0[7] = pose.yaw_rate_radps
        elif self.params.initial_velocity == "zero":
            x0[4:6] = 0.0
            x0[7] = 0.0
        if self.params.latency_compensation and lead_s > 0.0:
            act_s = inp.now_s + lead_s
            stamp = inp.now_s if inp.odom_stamp_s is None else inp.odom_stamp_s
            x0 = predict_state(x0, self.reactive_plan, min(stamp, act_s), act_s, self.params.reactive_lead_s)
        return x0

    def _follow_slope(self, inp: NavInputs) -> tuple[NavEvent, ...]:
        """Plan on the closed-loop data ``closed_loop_data.choose_slope`` picks for the robot's ground slope."""
        if inp.robot is None or len(self.planner_sets) == 1:
            return ()
        measured = float(inp.robot.ground_slope_deg)
        walked = self.walked_slope.slope_deg()
        if walked is not None and abs(walked) > abs(measured):
            measured = walked  # the steeper of the two (WalkedSlope: the estimator's lags)
        chosen = choose_slope(self.planner_sets, measured, self.active_slope_deg, self.params.slope_hysteresis_deg)
        if chosen == self.active_slope_deg:
            return ()
        previous, self.active_slope_deg = self.active_slope_deg, chosen
        return (NavEvent(m.EventKind.INFO, m.Severity.INFO,
                         f"ground slope {measured:+.1f} deg: planning on the {chosen:+.0f} deg closed-loop data "
                         f"(was {previous:+.0f} deg)"),)

    # -- 1 Hz: global path, local goal, local plan ------------------------------------------------
    def global_cycle(self, inp: NavInputs) -> GlobalOutput:
        """One global cycle, the local solve included (``global_prepare``, ``LocalSolve.solve``,
        ``global_commit`` in a row)."""
        step = self.global_prepare(inp)
        return step if isinstance(step, GlobalOutput) else self.global_commit(step, step.solve())

    def global_prepare(self, inp: NavInputs) -> GlobalOutput | LocalSolve:
        """The global cycle up to the local solve: a finished ``GlobalOutput`` when there is
        nothing to solve (no goal, stale inputs, no path, goal reached), else the ``LocalSolve``
        to run. The solve touches nothing but the local planner, so a host may run it on another
        thread while reactive cycles go on, and hand its result to ``global_commit``."""
        if self.goal is None or self.outcome in FINAL:
            return GlobalOutput()
        stale = self._stale(inp)
        if stale is not None:
            # stopped for its inputs, not stuck: the time stopped is no stall (a CPU hog that held
            # the odometry back for 20 s made two stalls under an arch, which gave the arch up and
            # left the way home unreachable)
            self.stall.reset()
            return GlobalOutput(events=self._set_outcome(Outcome.STALE_INPUT, stale))
        events = list(self._follow_slope(inp))
        grid, xy, yaw = inp.grid, np.asarray(inp.pose.xy_m, dtype=np.float64), float(inp.pose.yaw_rad)
        p = self.params
        if np.hypot(*(self.goal - xy)) <= p.goal_tolerance_m:
            events += self._set_outcome(Outcome.GOAL_REACHED, f"within {p.goal_tolerance_m} m of the goal")
            return GlobalOutput(events=tuple(events))
        try:
            path, exploring = self._route(grid, xy, inp.now_s, events)
        except GoalOccupied as exc:
            events += self._set_outcome(Outcome.GOAL_REJECTED, str(exc))
            return GlobalOutput(self._path_output(m.PathStatus.GOAL_OCCUPIED, xy), events=tuple(events))
        except (NoPath, StartOccupied, OutsideMap) as exc:
            # only a search that found no way counts toward "unreachable"; a start in an obstacle
            # cell or off the map is a map or odometry glitch, retried every cycle
            self._failed_cycles += 1 if isinstance(exc, NoPath) else 0
            self.path_xy = self.local_plan = None
            self.stall.reset()  # stopped without a path: no stall either
            if self._failed_cycles >= p.unreachable_cycles:
                events += self._set_outcome(
                    Outcome.UNREACHABLE, f"goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}) unreachable: {exc} "
                    f"({self._failed_cycles} cycles without a path, no frontier left to explore)")
            else:
                events += self._set_outcome(Outcome.NO_PATH, str(exc))
            status = m.PathStatus.START_OCCUPIED if isinstance(exc, StartOccupied) else m.PathStatus.NO_PATH
            return GlobalOutput(self._path_output(status, xy), events=tuple(events))
        self._failed_cycles = 0
        goal_local = local_goal(self.path_xy, xy, p.local_goal_ahead_m)
        out_path = self._path_output(m.PathStatus.OK, goal_local, path_cost=float(path.length_m))
        events += self._check_stall(inp.now_s, xy, goal_local)
        heading = None
        if p.look_before_stepping:
            goal_local, heading = self._look_first(grid, xy, goal_local, yaw)
        lmap = extract_local_map(grid, xy, goal_local, yaw, self.local_map_config, self.more_obstacles,
                                 max(self.local.lowest_qz_m + p.s_h_m, p.look_crouch_admissible_m)
                                 if p.look_before_stepping else None, way_xy_m=self.path_xy,
                                 nominal_radius_m=0.5 * grid.resolution_m + max(
                                     o.r_robot_m + o.s_obs_m for o in (self.local.ocp, self.reactive.ocp)))
        return LocalSolve(self.local, self._x_init(inp, self.params.local_lead_s), goal_local, lmap, inp.now_s,
                          heading, out_path, tuple(events), exploring, self._generation)

    def global_commit(self, job: LocalSolve, result: Plan | SolverFailed) -> GlobalOutput:
        """The second half of a global cycle: the local solve's ``result`` (``job.solve()``) taken
        in. A job whose goal was replaced, cancelled or reached meanwhile is dropped."""
        if job.generation != self._generation or self.goal is None or self.outcome in FINAL:
            return GlobalOutput()
        events = list(job.events)
        if isinstance(result, SolverFailed):
            events += self._set_outcome(Outcome.SOLVER_FAILURE, f"local planner: {result}")
            return GlobalOutput(job.path, events=tuple(events))
        self.solve_times_s["local"].append(result.solve_time_s)
        self.local_plan, self.local_map = result, job.local_map
        if job.exploring:
            events += self._set_outcome(Outcome.EXPLORING, self.explore_detail)
        else:
            events += self._set_outcome(Outcome.PLANNING, "planning again")
        return GlobalOutput(job.path, result, job.local_map, tuple(events))

    def _look_first(self, grid: GridMapData, xy: np.ndarray, goal_local: np.ndarray, yaw: float) -> tuple:
        """Look before stepping (``look_before_stepping``): (local goal, heading or None).

        The straight way to the local goal is sampled every half cell beyond the robot's own
        footprint; at its first unexplored cell the local goal is cut back to the last explored
        point (off the heading, so that the robot's footprint ends there). With less than 0.3 m
        left, the robot stays where it is and turns toward the original local goal, to see it
        (crouched, when the cells report something overhead: ``extract_local_map``'s suspected
        ceilings). The same place looked at for ``look_cycles`` cycles in a row is walked to
        anyway when nothing was seen there (the ground right before the feet is below the camera's
        view), and given up for this goal otherwise. A cycle counts only once the robot faces the place (within
        ``look_facing_deg``): turning at the command box's 20 deg/s, a robot asked to look behind
        itself had not turned yet after three cycles."""
        way = goal_local - xy
        length = float(np.hypot(*way))
        near = self.params.r_robot_m
        if length <= near:
            return goal_local, None
        step = grid.resolution_m / 2
        s = np.arange(near, length + 1e-9, step)
        pts = xy + np.outer(s / length, way)
        rc = grid.world_to_cell(pts)
        inside = np.asarray(grid.contains(rc), dtype=bool)
        cls = np.full(len(s), CellClass.UNEXPLORED, dtype=np.uint8)
        cls[inside] = grid.cell_class[rc[inside, 0], rc[inside, 1]]
        unknown = np.flatnonzero(cls == CellClass.UNEXPLORED)
        if unknown.size == 0:
            self._look_count = 0
            return goal_local, None
        # off the heading (a side-step, a step back: where the camera has not looked), the robot's
        # edge, not its centre, stops at the last explored point: a local goal cut back only to the
        # first unexplored cell put half the robot into what it had not seen (a wall 0.63 m beside
        # the start was side-stepped into). Ahead, the unexplored cells right before the feet are
        # below the camera's view, and the centre rule keeps the robot walking.
        facing = abs(wrap_angle(math.atan2(way[1], way[0]) - yaw)) <= math.radians(self.params.look_facing_deg)
        reach = float(s[unknown[0]]) - step - (0.0 if facing else near)
        if reach >= 0.3:
            self._look_count = 0
            return xy + way * (reach / length), None
        if self._look_xy is not None and np.hypot(*(self._look_xy - xy)) <= 0.3:
            self._look_count += 1 if facing else 0
        else:
            self._look_xy, self._look_count = xy.copy(), 1 if facing else 0
        if self._look_count > self.params.look_cycles:
            first = pts[unknown[0]]
            rc_first = rc[unknown[0]]
            reported = float(grid.admissible_height_m[rc_first[0], rc_first[1]]) if inside[unknown[0]] else math.inf
            if not (reported < PASSABLE_REPORTED_M):
                # nothing seen there (the ground before the feet), or seen passable up to a height
                # (the local map's h_min holds it): walk on
                return goal_local, None
            # something overhead or on the ground there that looking did not resolve: not this way
            self.given_up = (self.given_up + [(float(first[0]), float(first[1]), self.params.r_robot_m)])[-50:]
            self._look_count = 0
        return xy.copy(), math.atan2(way[1], way[0])

    def _route(self, grid: GridMapData, xy: np.ndarray, now_s: float, events: list) -> tuple:
        """A* to the goal (or the border cell nearest it); failing that, to the frontier nearest
        the goal. Returns (path, exploring); raises the A* errors when neither exists."""
        remembered = self.walls.update(grid)
        walls = remembered | (grid.cell_class == CellClass.OBSTACLE)
        # the local planner gets the unseen continuation of walls, not the remembered cells
        # themselves (a cell that flickered to obstacle once would stay one for the planner too)
        self.more_obstacles = wall_continuation(grid, walls, self.params.unexplored_wall_growth_m)
        blocked = remembered | self.more_obstacles | disc_mask(grid, self.given_up)
        dist = obstacle_distance(grid, blocked)
        passable = traversable(grid, self.astar, blocked, dist)
        target, _ = goal_within_grid(grid, self.goal, passable)
        exploring = False
        keep = self._near_previous_path(grid)
        try:
            path = plan_path(grid, xy, target, self.astar, blocked, keep)
        except NoPath as no_path:
            start_rc = grid.cell_of(xy)
            seeds = passable.copy()
            seeds[start_rc] = True
            if self.counts_goal["frontiers"] < self.params.frontier_limit:
                frontier = frontier_target(grid, seeds, start_rc, self.goal, self.visited_xy,
                                           self.params.goal_tolerance_m)
            else:  # no new frontier past the limit; the one being walked to is finished
                frontier = self.target_xy if self.exploring and self.frontier_xy is not None \
                    and np.allclose(self.frontier_xy, self.target_xy) else None
            if frontier is None:
                raise no_path
            if np.hypot(*(frontier - xy)) <= self.params.goal_tolerance_m:
                self.visited_xy.append((float(frontier[0]), float(frontier[1])))
                self.visited_xy = self.visited_xy[-200:]
                raise NoPath(f"{no_path}; at the frontier ({frontier[0]:.2f}, {frontier[1]:.2f}), looking again")
            path = plan_path(grid, xy, frontier, self.astar, blocked, keep)
            target, exploring = frontier, True
            if self.target_xy is None or np.hypot(*(self.target_xy - frontier)) > 1.0:
                # a new place to look (a frontier that moves as the map grows is the same one)
                self.counts["frontiers"] += 1
                self.counts_goal["frontiers"] += 1
        kept = self._keep_going(grid, xy, passable, blocked, keep, path)
        if kept is not None:
            path, target, self.explore_detail = kept
            exploring, self.frontier_xy = True, target
        elif exploring:
            self.frontier_xy = frontier
            self.explore_detail = (f"no path to the goal on the map: walking to the frontier at "
                                   f"({frontier[0]:.2f}, {frontier[1]:.2f})")
        else:
            cls = grid.cell_class[path.cells_rc[:, 0], path.cells_rc[:, 1]]
            unknown = np.flatnonzero(cls == CellClass.UNEXPLORED)
            if unknown.size:  # the path runs through unexplored space: its first unexplored cell is the frontier
                exploring = True
                self.frontier_xy = path.waypoints_xy_m[max(int(unknown[0]) - 1, 0)].copy()
                self.explore_detail = (f"the path crosses {unknown.size * grid.resolution_m:.1f} m of unexplored "
                                       f"space: going to look from ({self.frontier_xy[0]:.2f}, {self.frontier_xy[1]:.2f})")
            else:
                self.frontier_xy = None
        if self.target_xy is not None and not np.allclose(self.target_xy, target, atol=1e-6):
            self.stall.reset()  # a new target: progress is measured afresh
        self.path_xy, self.target_xy, self.exploring = path.waypoints_xy_m, np.asarray(target), exploring
        return path, exploring

    def _keep_going(self, grid: GridMapData, xy: np.ndarray, passable: np.ndarray, blocked: np.ndarray,
                    keep: np.ndarray | None, path) -> tuple | None:
        """(path, target, detail) walking on along the way being followed, or None.

        When A*'s new path is more than ``detour_jump_m`` longer than what is left of the way
        being followed, and that way is blocked (cells no longer traversable) only farther than
        ``far_block_m`` ahead, the robot walks on toward the block (to 1 m before it) instead of
        turning round: what blocks it was seen near the edge of the depth range, and walking on
        is how it gets a better look. Within ``far_block_m``, or once the way is clear or given up,
        the map decides again."""
        p = self.params
        way = self._kept_way if self._kept_way is not None else self.path_xy
        self._kept_way = None
        if p.far_block_m <= 0.0 or way is None or len(way) < 2:
            return None
        seg = np.linalg.norm(np.diff(way, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        s0 = project_onto_path(way, xy)
        if path.length_m <= arc[-1] - s0 + p.detour_jump_m:
            return None
        s = np.arange(s0, arc[-1], grid.resolution_m / 2)
        pts = np.stack([np.interp(s, arc, way[:, 0]), np.interp(s, arc, way[:, 1])], axis=1)
        rc = grid.world_to_cell(pts)
        inside = np.asarray(grid.contains(rc), dtype=bool)
        stop = np.zeros(len(s), dtype=bool)
        stop[inside] = ~passable[rc[inside, 0], rc[inside, 1]]
        hit = np.flatnonzero(stop)
        if hit.size == 0 or s[hit[0]] - s0 < p.far_block_m:
            return None
        at = pts[hit[0]]
        centre = grid.cell_center(rc[hit[0]])
        if any(math.hypot(centre[0] - x, centre[1] - y) <= r for x, y, r in self.given_up):
            return None  # a place given up after stalls, not what the map shows
        target = np.array([np.interp(s[hit[0]] - 1.0, arc, way[:, 0]), np.interp(s[hit[0]] - 1.0, arc, way[:, 1])])
        try:
            short = plan_path(grid, xy, target, self.astar, blocked, keep)
        except NoPath:
            return None
        self._kept_way = way
        return short, target, (f"the way ahead looks blocked at ({at[0]:.2f}, {at[1]:.2f}), "
                               f"{s[hit[0]] - s0:.1f} m away (the other way is {path.length_m:.1f} m): "
                               f"walking on to look")

    def _near_previous_path(self, grid: GridMapData) -> np.ndarray | None:
        """Step-cost factors (H x W) favouring the cells within 0.3 m of the previous path
        (``path_hysteresis``); None without one."""
        h = self.params.path_hysteresis
        if h <= 0.0 or self.path_xy is None or len(self.path_xy) < 2:
            return None
        way = self.path_xy
        seg = np.linalg.norm(np.diff(way, axis=0), axis=1)
        n = np.maximum(np.ceil(seg / (grid.resolution_m / 2)).astype(int), 1)
        pts = np.concatenate([way[i] + np.outer(np.arange(k) / k, way[i + 1] - way[i]) for i, k in enumerate(n)]
                             + [way[-1:]])
        rc = grid.world_to_cell(pts)
        rc = rc[np.asarray(grid.contains(rc), dtype=bool)]
        if rc.shape[0] == 0:
            return None
        on = np.zeros(grid.shape, dtype=bool)
        on[rc[:, 0], rc[:, 1]] = True
        near = ndimage.distance_transform_edt(~on, sampling=grid.resolution_m) <= 0.3 + 1e-9
        return np.where(near, 1.0 - h, 1.0)

    def _check_stall(self, now_s: float, xy: np.ndarray, goal_local: np.ndarray) -> tuple[NavEvent, ...]:
        """Stall handling: drop the plans and replan; the ``stall_limit``-th stall near the same
        place gives the place ahead (the local goal) up for this goal."""
        remaining = float(np.sum(np.linalg.norm(np.diff(self.path_xy, axis=0), axis=1))) \
            - project_onto_path(self.path_xy, xy)
        if not self.stall.update(now_s, remaining):
            return ()
        self.counts["stalls"] += 1
        self.local_plan = self.reactive_plan = self.last_valid_reactive = None
        if self.exploring and self.frontier_xy is not None and np.allclose(self.frontier_xy, self.target_xy):
            self.visited_xy = (self.visited_xy + [(float(self.target_xy[0]), float(self.target_xy[1]))])[-200:]
        here = (float(goal_local[0]), float(goal_local[1]))
        near = [q for q in self._stall_places if math.hypot(q[0] - here[0], q[1] - here[1]) <= 1.0]
        self._stall_places = (self._stall_places + [here])[-50:]
        if len(near) + 1 >= self.params.stall_limit:
            self.given_up = (self.given_up + [(here[0], here[1], self.params.r_robot_m)])[-50:]
            return (NavEvent(m.EventKind.INFO, m.Severity.WARNING,
                             f"stalled {len(near) + 1} times near ({here[0]:.2f}, {here[1]:.2f}): "
                             f"giving that place up, replanning another way"),)
        return (NavEvent(m.EventKind.INFO, m.Severity.WARNING,
                         f"stalled: no {self.params.stall_progress_m} m of progress in {self.params.stall_window_s} s "
                         f"({remaining:.2f} m to go): replanning"),)

    def _path_output(self, status: m.PathStatus, local_goal_xy: np.ndarray, path_cost: float = 0.0) -> PathOutput:
        way = self.path_xy if (status is m.PathStatus.OK and self.path_xy is not None) else np.zeros((0, 2))
        return PathOutput(status, np.asarray(way, dtype=np.float64), np.asarray(local_goal_xy, dtype=np.float64),
                          np.asarray(self.goal, dtype=np.float64), max(path_cost, 0.0), self.target_xy,
                          self.exploring, self.frontier_xy)

    # -- 10 Hz: reactive plan and the command -----------------------------------------------------
    def reactive_cycle(self, inp: NavInputs) -> ReactiveOutput:
        if inp.pose is not None:
            self.sway.add(inp.now_s if inp.odom_stamp_s is None else inp.odom_stamp_s, inp.pose.xy_m,
                          inp.pose.vel_world_mps)
        if inp.pose is not None and inp.robot is not None:
            self.walked_slope.add(inp.pose.xy_m, inp.pose.yaw_rad, inp.pose.z_m, inp.robot.walking_height_m)
        if self.goal is None:
            if self.outcome is Outcome.CANCELLED:
                return self._stop_in_place(inp, None)
            return ReactiveOutput()
        events: tuple[NavEvent, ...] = ()
        stale = self._stale(inp)
        if stale is not None:
            events = self._set_outcome(Outcome.STALE_INPUT, stale)
            self.stall.reset()  # stopped for its inputs between two global cycles: no stall either
        stop, _, _ = ON_OUTCOME[self.outcome]
        if stop:
            return self._stop_in_place(inp, stale, events)
        self._hold.release()
        if self.local_plan is None or inp.pose is None:
            return ReactiveOutput(events=events)
        try:
            plan = self.reactive.plan(self._x_init(inp, self.params.reactive_lead_s), self.local_plan,
                                      self.local_map, inp.now_s)
            self.solve_times_s["reactive"].append(plan.solve_time_s)
            status = m.PlanStatus.OK
            # an SQP solve that IPOPT had to finish (the SQP failed; the plan is IPOPT's)
            counters = ("reactive_sqp_retries",) if plan.solver == "sqp+ipopt" else ()
        except SolverFailed as exc:
            counters = ("reactive_failures",)
            if self.last_valid_reactive is None:
                events += self._set_outcome(Outcome.SOLVER_FAILURE, f"reactive planner: {exc}")
                return self._command(np.array([0.0, 0.0, self._height_now(inp), 0.0]), True, counters, events)
            plan = fallback_plan(self.last_valid_reactive, inp.now_s)
            status = m.PlanStatus.FALLBACK
            events += self._set_outcome(Outcome.SOLVER_FAILURE, f"reactive planner: {exc}; following the fallback plan")
        self.last_valid_reactive = plan
        self.reactive_plan = plan
        c = command_from_plan(plan).as_array()
        if self.local_map is not None and cap_height(c, self.local_map, self.params.s_h_m, self.local.lowest_qz_m):
            counters += ("cmd_height_capped",)
            slow_into(c, self.data)
        if crouched_caution(c, self.local_map, inp.pose.xy_m, inp.pose.yaw_rad, self.params,
                            self.local.ocp.knee_ahead_m(c[2])):
            counters += ("cmd_caution",)
        return self._command(c, status is m.PlanStatus.OK, counters, events, plan, status)

    def _stop_in_place(self, inp: NavInputs, stale: str | None, events: tuple = ()) -> ReactiveOutput:
        """[0, 0, current walking height, 0], and once the robot has settled, the slow walk back
        to where it settled that ``PlaceHold`` asks for (none while the odometry is stale)."""
        c = np.array([0.0, 0.0, self._height_now(inp), 0.0])
        if stale is None and inp.pose is not None:
            c[:2] = self._hold.velocity(inp.now_s, inp.pose.xy_m, inp.pose.yaw_rad)
        else:
            self._hold.release()
        return self._command(c, True, events=events)

    def _command(self, c: np.ndarray, valid: bool, counters: tuple = (), events: tuple = (),
                 plan: Plan | None = None, status: m.PlanStatus | None = None) -> ReactiveOutput:
        self.last_command = c
        self.counts["commands"] += 1
        self.counts["invalid_commands"] += 0 if valid else 1
        return ReactiveOutput(plan, status, c, valid, counters, events)
