"""The planning host node: map, odometry and goal in; global path, plans and commands out.

Inputs: ``map/grid``, ``state/odom``, ``state/robot`` (latest values), ``nav/goal``.
Outputs: ``nav/global_path`` and ``nav/local_plan`` (1 Hz), ``nav/reactive_plan`` and
``control/cmd`` (10 Hz), ``events``.

Every cycle ends in one of the outcomes of ``Outcome``; the table ``_ON_OUTCOME`` turns each into
what the robot is told and which event is raised, in one place:

| outcome | robot | event |
|---|---|---|
| planning | the reactive plan's node-1 command | - |
| goal reached (within ``goal_tolerance_m``) | stop in place | goal_reached |
| goal in an obstacle / no path / start in an obstacle | stop in place | goal_rejected / no_path |
| goal cancelled (a ``Goal`` with ``cancel``: ``hcnav goal --cancel``) | stop in place | goal_cancelled |
| solver failure | the fallback plan (tail of the last valid plan, decelerating) | solver_failure |
| stale odometry (> 0.2 s), stale map (> 3 s), perception host gone | stop in place | stale_input |

"Stop in place" is the command [0, 0, current walking height, 0]: the robot never rises into a
ceiling when it stops. Events are raised when the outcome changes, not every cycle.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import messages as m
from runtime.node import Context, Node
from planning_host.astar import GoalOccupied, NoPath, StartOccupied, goal_within_grid, plan_path
from closed_loop_data import (DATA_DIR, ClosedLoopDataError, closed_loop_data_path, load_closed_loop_data,
                              measured_slopes)
from planning_host.grid import GridMapData, OutsideMap
from planning_host.local_goal import local_goal
from planning_host.latency import predict_state
from planning_host.local_map import LocalMap, LocalMapConfig, extract_local_map
from planning_host.ocp import local_ocp_config, reactive_ocp_config
from planning_host.planners import (LocalPlanner, LocalPlannerConfig, Plan, ReactivePlanner, ReactivePlannerConfig,
                                    SolverFailed, command_from_plan, fallback_plan, initial_condition)
from planning_host.trajopt import SOLVERS, SolverOptions
from runtime.config import from_dict_strict



class Outcome(enum.Enum):
    IDLE = "idle"
    PLANNING = "planning"
    GOAL_REACHED = "goal_reached"
    GOAL_REJECTED = "goal_rejected"
    CANCELLED = "cancelled"
    NO_PATH = "no_path"
    SOLVER_FAILURE = "solver_failure"
    STALE_INPUT = "stale_input"


# outcome -> (stop the robot, event kind, severity)
_ON_OUTCOME = {
    Outcome.IDLE: (False, None, None),
    Outcome.PLANNING: (False, None, None),
    Outcome.GOAL_REACHED: (True, m.EventKind.GOAL_REACHED, m.Severity.INFO),
    Outcome.GOAL_REJECTED: (True, m.EventKind.GOAL_REJECTED, m.Severity.WARNING),
    Outcome.CANCELLED: (True, m.EventKind.GOAL_CANCELLED, m.Severity.INFO),
    Outcome.NO_PATH: (True, m.EventKind.NO_PATH, m.Severity.WARNING),
    Outcome.SOLVER_FAILURE: (False, m.EventKind.SOLVER_FAILURE, m.Severity.WARNING),
    Outcome.STALE_INPUT: (True, m.EventKind.STALE_INPUT, m.Severity.WARNING),
}


@dataclass(frozen=True)
class PlanningHostParams:
    data_dir: str = str(DATA_DIR)
    # The slope whose closed-loop data the planner starts with. With ``slope_switching`` it also
    # loads every other slope's data in ``data_dir`` and plans on the set nearest the robot's
    # measured ground slope (``state/robot`` ground_slope_deg), switching once the measurement is
    # ``slope_hysteresis_deg`` nearer the new slope than the current one.
    slope_deg: float = 0.0
    slope_switching: bool = True
    slope_hysteresis_deg: float = 2.0
    solver: str = "ipopt"  # ipopt, sqp (SQP warm starts, IPOPT cold starts and retries) or fatrop
    use_feasible_set: bool = True
    goal_tolerance_m: float = 0.5
    stale_odom_s: float = 0.2
    stale_map_s: float = 3.0
    global_rate_hz: float = 1.0
    reactive_rate_hz: float = 10.0
    local_goal_ahead_m: float = 1.0
    # r_robot in the obstacle constraint. The paper's 0.5 m (Cassie with its sensor stack) leaves
    # no room between 0.5 m obstacle cells in a 1.5 m passage; this biped is 0.3 m across at the
    # hips with its feet at +-0.12 m, so 0.35 m keeps its swinging feet clear with margin.
    r_robot_m: float = 0.35
    # s_h, the ceiling margin below h_min: 0.05 m leaves room for the reactive planner, which has
    # no ceiling constraint (paper Table II), to wander up a little under an arch.
    s_h_m: float = 0.05
    # The depth camera looks forward: walking backward fast goes into space the map has not seen
    # (an unobserved wall is no obstacle to the planner). X_cfeas is cut to vx >= -max_backward_mps.
    max_backward_mps: float = 0.2
    # ...and walking sideways goes there too: in obstructed_door the robot side-stepped toward a
    # local goal behind its shoulder and met a wall it had never seen. X_cfeas is also cut to the
    # directions the camera sees, |vy| <= tan(view_half_angle_deg) vx + view_lateral_allowance_mps
    # (the depth camera's half field of view is 43.5 deg); 0 turns the cut off. Turning is free.
    view_half_angle_deg: float = 40.0
    view_lateral_allowance_mps: float = 0.15
    # Initial condition (§V-B-3): "feedforward" = the paper's (velocities from the last reactive
    # output); "measured" = planar and yaw velocities from the odometry; "zero" = every plan starts
    # at rest in velocity (position, yaw and height as measured), so the planner's command is the
    # velocity it wants, not a correction of what it sees. The feed-forward scheme assumes the
    # controller tracks the planned velocity closely; this biped's controller settles in ~2 s after
    # a command step, the planner never learns the lag, and in height_constrained the robot drifted
    # ~0.3 m off its plans into an obstacle. "zero" is what every validated scenario run used (until
    # the odometry's velocities were mended, "measured" read zeros); the pelvis sways about
    # +-0.3 m/s from foot to foot, which "measured" feeds straight into the plan.
    initial_velocity: str = "zero"
    # The local map: the paper's 1.2 m x 2.75 m box ahead, plus ``local_map_rear_m`` behind the
    # robot, so the cells it stands on (under an arch the camera no longer sees) stay in h_min.
    local_map_rear_m: float = 0.5
    # Latency compensation (planning_host/latency.py): each planner plans from the state predicted
    # for when its command will act, the odometry's stamp + its age + the lead below (its solve
    # budget plus transport, the budgets of the latency-faithful in-process runs, docs/run.md).
    latency_compensation: bool = True
    # The local planner's lead, s: its compute budget (0.16 s) plus 2 ms of transport.
    local_lead_s: float = 0.162
    # The reactive planner's lead, s: its compute budget (0.02 s) plus 2 ms of transport.
    reactive_lead_s: float = 0.022

    def __post_init__(self) -> None:
        for name in ("goal_tolerance_m", "stale_odom_s", "stale_map_s", "global_rate_hz", "reactive_rate_hz",
                     "local_goal_ahead_m", "r_robot_m", "s_h_m", "max_backward_mps",
                     "view_lateral_allowance_mps", "slope_hysteresis_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"planning_host params: {name} must be positive, got {v!r}")
        for name in ("local_lead_s", "reactive_lead_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= 2.0):
                raise ValueError(f"planning_host params: {name} must be in [0, 2] s, got {v!r}")
        if not isinstance(self.latency_compensation, bool):
            raise ValueError(f"planning_host params: latency_compensation must be true or false, "
                             f"got {self.latency_compensation!r}")
        if not isinstance(self.slope_switching, bool):
            raise ValueError(f"planning_host params: slope_switching must be true or false, got {self.slope_switching!r}")
        if not (isinstance(self.view_half_angle_deg, (int, float)) and 0.0 <= self.view_half_angle_deg < 90.0):
            raise ValueError(f"planning_host params: view_half_angle_deg must be in [0, 90), "
                             f"got {self.view_half_angle_deg!r}")
        if self.initial_velocity not in ("feedforward", "measured", "zero"):
            raise ValueError(f"planning_host params: initial_velocity must be feedforward, measured or zero, "
                             f"got {self.initial_velocity!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"planning_host params: solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")

    @staticmethod
    def from_dict(raw: dict) -> "PlanningHostParams":
        return from_dict_strict(PlanningHostParams, raw, "planning_host params")


def limit_to_view(data, max_backward_mps: float, view_half_angle_deg: float = 0.0,
                  view_lateral_allowance_mps: float = 0.0):
    """X_cfeas intersected with vx >= -max_backward_mps and, when ``view_half_angle_deg`` > 0,
    with the walking directions the depth camera sees: |vy| <= tan(half angle) vx + allowance
    (two half-spaces; a convex subset of a convex set, standing in place stays inside)."""
    import dataclasses

    from scipy.spatial import ConvexHull, HalfspaceIntersection

    p = data.p_cfeas
    cuts = [[-1.0, 0.0, 0.0, -max_backward_mps]]  # -vx - max_back <= 0
    if view_half_angle_deg > 0.0:
        k = math.tan(math.radians(view_half_angle_deg))
        cuts += [[-k, 1.0, 0.0, -view_lateral_allowance_mps],   # vy - k vx <= allowance
                 [-k, -1.0, 0.0, -view_lateral_allowance_mps]]  # -vy - k vx <= allowance
    cuts = np.array(cuts)
    if np.all(p @ cuts[:, :3].T + cuts[:, 3] <= 1e-12):
        return data
    hull = ConvexHull(p)
    qz_mid = 0.5 * (p[:, 2].min() + p[:, 2].max())
    inner = np.array([0.0, 0.0, qz_mid])  # standing in place: inside X_cfeas (loader check)
    pts = HalfspaceIntersection(np.vstack([hull.equations, cuts]), inner).intersections
    pts = pts[ConvexHull(pts).vertices]
    return dataclasses.replace(data, p_cfeas=np.round(pts, 9))


def _slopes_to_load(params: PlanningHostParams) -> list[float]:
    """``slope_deg`` first (its file must exist), then, with ``slope_switching``, every other
    slope that has a ``closed_loop_<slope>.json`` in ``data_dir``."""
    first = float(params.slope_deg)
    others = measured_slopes(Path(params.data_dir)) if params.slope_switching else []
    return [first] + [slope for slope in others if slope != first]


def cap_height(c: np.ndarray, lmap: LocalMap, s_h_m: float) -> bool:
    """Lower the command's walking height ``c[2]`` to the local planner's ceiling bound
    h_min - s_h when the local map is height-constrained; True when it was lowered. The reactive
    planner has no ceiling constraint (paper Table II): on the 10 deg incline its command drifted
    0.02 m above the local plan and the sensor head met the arch."""
    if not lmap.height_constrained or c[2] <= lmap.h_min_m - s_h_m:
        return False
    c[2] = lmap.h_min_m - s_h_m
    return True


def grid_from_message(msg: m.MapGrid, stamp_s: float) -> GridMapData:
    return GridMapData(origin_xy_m=msg.origin_xy_m, resolution_m=msg.resolution_m,
                       admissible_height_m=msg.admissible_height_m, cell_class=msg.cell_class, stamp_s=stamp_s)


def yaw_of(quat_wxyz: np.ndarray) -> float:
    w, x, y, z = quat_wxyz
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _plan_arrays(plan: Plan) -> dict:
    return dict(t_s=np.asarray(plan.t_s, dtype=np.float64), states=np.asarray(plan.states, dtype=np.float64),
                inputs=np.asarray(plan.inputs, dtype=np.float64), target=np.asarray(plan.target, dtype=np.float64))


class PlanningNode(Node):
    host = "planning_host"
    live_params = frozenset({"goal_tolerance_m", "stale_odom_s", "stale_map_s", "local_goal_ahead_m",
                             "slope_hysteresis_deg", "initial_velocity", "latency_compensation",
                             "local_lead_s", "reactive_lead_s"})  # read by every cycle

    def __init__(self, params: PlanningHostParams = PlanningHostParams()) -> None:
        self.params = params
        self.data_error: str | None = None
        loaded: dict[float, object] = {}
        for slope in _slopes_to_load(params):
            path = closed_loop_data_path(slope, Path(params.data_dir))
            try:
                loaded[slope] = load_closed_loop_data(path, expected_slope_deg=slope)
            except ClosedLoopDataError as exc:
                # Without the closed loop's data there is nothing safe to plan: the host still runs
                # (liveliness, health) and refuses every goal with an event saying why. A broken
                # file for another slope counts too: the robot would walk that slope on wrong data.
                self.data_error = f"closed-loop data {path}: {exc} (produce it with `hcnav characterize`)"
                break
        self.goal: np.ndarray | None = None
        self.outcome = Outcome.IDLE
        self.planner_sets: dict[float, tuple] = {}  # slope -> (data, local planner, reactive planner)
        if self.data_error is not None:
            return
        options = SolverOptions(solver=params.solver)
        # the SQP is for the reactive planner: on the local problem (N = 36) it did not converge
        local_options = SolverOptions(solver="ipopt") if params.solver == "sqp" else options
        common = {"use_cfeas": params.use_feasible_set, "r_robot_m": params.r_robot_m, "s_h_m": params.s_h_m}
        # One planner pair per measured slope, built up front (building takes seconds; switching
        # on a slope must not). A pair's warm start is used only while it is recent.
        for slope, data in loaded.items():
            data = limit_to_view(data, params.max_backward_mps, params.view_half_angle_deg,
                                 params.view_lateral_allowance_mps)
            self.planner_sets[slope] = (
                data, LocalPlanner(data, LocalPlannerConfig(ocp=local_ocp_config(**common)), local_options),
                ReactivePlanner(data, ReactivePlannerConfig(ocp=reactive_ocp_config(n_obs_max=6, **common)), options))
        self.active_slope_deg = float(params.slope_deg)
        self.path_xy: np.ndarray | None = None
        self.local_plan: Plan | None = None
        self.reactive_plan: Plan | None = None
        self.last_valid_reactive: Plan | None = None
        self._grid: GridMapData | None = None
        self._grid_depth_stamp: float | None = None
        self._path_for: tuple | None = None
        self.solve_times_s: dict[str, list[float]] = {"local": [], "reactive": []}
        self.commands: list[tuple[float, np.ndarray, bool]] = []  # (t, c, from a valid plan)
        self._perception_alive = True

    # The closed-loop data and planners of the active slope (None without data).
    @property
    def data(self):
        return self.planner_sets[self.active_slope_deg][0] if self.planner_sets else None

    @property
    def local(self) -> LocalPlanner:
        return self.planner_sets[self.active_slope_deg][1]

    @property
    def reactive(self) -> ReactivePlanner:
        return self.planner_sets[self.active_slope_deg][2]

    # -- wiring -----------------------------------------------------------------------------------
    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        p = self.params
        if self.data is None:
            ctx.log.error("%s; goals will be refused", self.data_error)
            ctx.subscribe("nav/goal", lambda msg, head: ctx.event(
                m.EventKind.GOAL_REJECTED, m.Severity.ERROR, f"cannot plan: {self.data_error}"))
            return
        self.map_in = ctx.subscribe("map/grid", self._on_map)
        self.odom_in = ctx.subscribe("state/odom")
        self.state_in = ctx.subscribe("state/robot")
        ctx.subscribe("nav/goal", self._on_goal)
        ctx.on_hosts(self._on_host)
        self.pub_path = ctx.publisher("nav/global_path")
        self.pub_local = ctx.publisher("nav/local_plan")
        self.pub_reactive = ctx.publisher("nav/reactive_plan")
        self.pub_cmd = ctx.publisher("control/cmd")
        ctx.periodic("global", p.global_rate_hz, self._global_cycle)
        ctx.periodic("reactive", p.reactive_rate_hz, self._reactive_cycle)

    def _on_map(self, msg: m.MapGrid, head: m.Header) -> None:
        try:
            self._grid = grid_from_message(msg, head.stamp_s)
            self._grid_depth_stamp = msg.depth_stamp_s
        except ValueError as exc:
            self.ctx.stats.count("rejected_maps")
            self.ctx._log_limited("map", "map refused: %s", exc)

    def _on_goal(self, msg: m.Goal, head: m.Header) -> None:
        if msg.cancel:
            self._on_cancel()
            return
        goal = np.array([msg.x_m, msg.y_m])
        if self.goal is not None and np.allclose(goal, self.goal, atol=1e-3):
            return  # the same goal again (an operator repeating it until acknowledged)
        self.goal = goal
        self.path_xy = None
        self._path_for = None
        self.local_plan = None
        self._set_outcome(Outcome.PLANNING, f"new goal ({msg.x_m:.2f}, {msg.y_m:.2f})")

    def _on_cancel(self) -> None:
        """The operator's cancel: the goal is dropped and the robot stops in place, now and at every
        reactive cycle (outcome ``cancelled``) until a new goal, which may be the same one again."""
        if self.goal is None:
            self.ctx.event(m.EventKind.INFO, m.Severity.INFO, "cancel: no goal to cancel")
            return
        detail = f"goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}) cancelled"
        self.goal = self.path_xy = self._path_for = self.local_plan = None
        self._set_outcome(Outcome.CANCELLED, detail)
        self._stop(self.ctx.clock.now())

    def _on_host(self, host: str, alive: bool) -> None:
        if host == "perception_host":
            self._perception_alive = alive

    # -- outcome table ------------------------------------------------------------------------------
    def _set_outcome(self, outcome: Outcome, detail: str) -> None:
        if outcome is self.outcome:
            return
        self.outcome = outcome
        _, kind, severity = _ON_OUTCOME[outcome]
        if kind is not None:
            self.ctx.event(kind, severity, detail)
        self.ctx.log.info("planning outcome: %s (%s)", outcome.value, detail)

    def _x_init(self, xy: np.ndarray, yaw: float, now_s: float, lead_s: float = 0.0) -> np.ndarray:
        x0 = initial_condition(xy, yaw, self.reactive_plan, now_s, self._height_now())
        if self.params.initial_velocity == "measured":
            odom = self.odom_in.get()
            x0[4:6] = odom.lin_vel_world_mps[:2]
            x0[7] = odom.ang_vel_body_radps[2]
        elif self.params.initial_velocity == "zero":
            x0[4:6] = 0.0
            x0[7] = 0.0
        if self.params.latency_compensation and lead_s > 0.0:
            act_s = now_s + lead_s
            x0 = predict_state(x0, self.reactive_plan, min(self.odom_in.header.stamp_s, act_s), act_s,
                               self.params.reactive_lead_s)
        return x0

    def _pose(self) -> tuple[np.ndarray, float] | None:
        odom = self.odom_in.get()
        return None if odom is None else (np.asarray(odom.position_m[:2], dtype=float), yaw_of(odom.orientation_wxyz))

    def _follow_slope(self) -> None:
        """Plan on the closed-loop data of the measured slope nearest the robot's ground slope."""
        state = self.state_in.get()
        if state is None or len(self.planner_sets) == 1:
            return
        measured = float(state.ground_slope_deg)
        nearest = min(self.planner_sets, key=lambda slope: abs(slope - measured))
        if nearest == self.active_slope_deg or (abs(measured - nearest) + self.params.slope_hysteresis_deg
                                                 >= abs(measured - self.active_slope_deg)):
            return
        previous, self.active_slope_deg = self.active_slope_deg, nearest
        self.ctx.event(m.EventKind.INFO, m.Severity.INFO,
                       f"ground slope {measured:+.1f} deg: planning on the {nearest:+.0f} deg closed-loop data "
                       f"(was {previous:+.0f} deg)")

    def _inputs_fresh(self, now_s: float) -> str | None:
        if not self._perception_alive:
            return "perception host gone"
        for name, latest, limit_s in (("odometry", self.odom_in, self.params.stale_odom_s),
                                      ("map", self.map_in, self.params.stale_map_s)):
            if latest.age_s(now_s) > limit_s:
                return f"no {name} yet" if latest.get() is None else f"{name} older than {limit_s} s"
        return None

    def _height_now(self) -> float:
        state = self.state_in.get()
        if self.commands:
            return float(self.commands[-1][1][2])
        return float(state.walking_height_m) if state is not None else 1.0

    # -- 1 Hz: global path, local goal, local plan ------------------------------------------------
    def _global_cycle(self, now_s: float) -> None:
        if self.goal is None or self.outcome in (Outcome.GOAL_REACHED, Outcome.GOAL_REJECTED):
            return
        stale = self._inputs_fresh(now_s)
        if stale is not None:
            self._set_outcome(Outcome.STALE_INPUT, stale)
            return
        self._follow_slope()
        pose = self._pose()
        grid = self._grid
        assert pose is not None and grid is not None
        xy, yaw = pose
        if np.hypot(*(self.goal - xy)) <= self.params.goal_tolerance_m:
            self._set_outcome(Outcome.GOAL_REACHED, f"within {self.params.goal_tolerance_m} m of the goal")
            return
        try:
            key = (grid.stamp_s, tuple(self.goal))
            if self._path_for != key:
                target, _ = goal_within_grid(grid, self.goal)
                path = plan_path(grid, xy, target)
                self.path_xy, self._path_for = path.waypoints_xy_m, key
                cost = float(path.length_m)
            else:
                cost = float(np.sum(np.linalg.norm(np.diff(self.path_xy, axis=0), axis=1)))
        except GoalOccupied as exc:
            self._publish_path(m.PathStatus.GOAL_OCCUPIED, xy)
            self._set_outcome(Outcome.GOAL_REJECTED, str(exc))
            return
        except (NoPath, StartOccupied, OutsideMap) as exc:
            self._publish_path(m.PathStatus.NO_PATH, xy)
            self._set_outcome(Outcome.NO_PATH, str(exc))
            return
        goal_local = local_goal(self.path_xy, xy, self.params.local_goal_ahead_m)
        self._publish_path(m.PathStatus.OK, goal_local, cost)
        lmap = extract_local_map(grid, xy, goal_local, yaw, LocalMapConfig(
            length_m=2.75 + self.params.local_map_rear_m, rear_m=self.params.local_map_rear_m))
        x0 = self._x_init(xy, yaw, now_s, self.params.local_lead_s)
        try:
            plan = self.local.plan(x0, goal_local, lmap, now_s)
        except SolverFailed as exc:
            self._set_outcome(Outcome.SOLVER_FAILURE, f"local planner: {exc}")
            return
        self.solve_times_s["local"].append(plan.solve_time_s)
        self.local_plan = plan
        self._lmap = lmap
        self.pub_local.put(m.LocalPlan(status=m.PlanStatus.OK, footholds_xy_m=np.asarray(plan.footholds_xy_m, dtype=np.float64),
                                       h_min_m=float(min(plan.h_min_m, 100.0)), solve_time_s=plan.solve_time_s,
                                       solver=plan.solver, **_plan_arrays(plan)))
        if self.outcome in (Outcome.SOLVER_FAILURE, Outcome.STALE_INPUT, Outcome.NO_PATH, Outcome.IDLE):
            self._set_outcome(Outcome.PLANNING, "planning again")

    def _publish_path(self, status: m.PathStatus, local_goal_xy: np.ndarray, cost: float = 0.0) -> None:
        way = self.path_xy if (status is m.PathStatus.OK and self.path_xy is not None) else np.zeros((0, 2))
        self.pub_path.put(m.GlobalPath(status=status, waypoints_xy_m=np.asarray(way, dtype=np.float64),
                                       local_goal_xy_m=np.asarray(local_goal_xy, dtype=np.float64),
                                       goal_xy_m=np.asarray(self.goal, dtype=np.float64), cost=max(cost, 0.0)))

    # -- 10 Hz: reactive plan and the command -----------------------------------------------------
    def _stop(self, now_s: float) -> None:
        """Stop in place: the command [0, 0, current walking height, 0]."""
        self._send(np.array([0.0, 0.0, self._height_now(), 0.0]), now_s, valid=True)

    def _reactive_cycle(self, now_s: float) -> None:
        if self.goal is None:
            if self.outcome is Outcome.CANCELLED:
                self._stop(now_s)
            return
        stale = self._inputs_fresh(now_s)
        if stale is not None:
            self._set_outcome(Outcome.STALE_INPUT, stale)
        stop, _, _ = _ON_OUTCOME[self.outcome]
        if stop or self.local_plan is None:
            if stop:
                self._send(np.array([0.0, 0.0, self._height_now(), 0.0]), now_s, valid=True)
            return
        pose = self._pose()
        if pose is None:
            return
        xy, yaw = pose
        x0 = self._x_init(xy, yaw, now_s, self.params.reactive_lead_s)
        try:
            plan = self.reactive.plan(x0, self.local_plan, self._lmap, now_s)
            self.solve_times_s["reactive"].append(plan.solve_time_s)
            self.last_valid_reactive = plan
            status = m.PlanStatus.OK
        except SolverFailed as exc:
            self.ctx.stats.count("reactive_failures")
            if self.last_valid_reactive is None:
                self._set_outcome(Outcome.SOLVER_FAILURE, f"reactive planner: {exc}")
                self._send(np.array([0.0, 0.0, self._height_now(), 0.0]), now_s, valid=True)
                return
            plan = fallback_plan(self.last_valid_reactive, now_s)
            self.last_valid_reactive = plan
            status = m.PlanStatus.FALLBACK
            self._set_outcome(Outcome.SOLVER_FAILURE, f"reactive planner: {exc}; following the fallback plan")
        self.reactive_plan = plan
        self.pub_reactive.put(m.ReactivePlan(status=status, solve_time_s=plan.solve_time_s, solver=plan.solver,
                                             **_plan_arrays(plan)))
        c = command_from_plan(plan).as_array()
        if self._lmap is not None and cap_height(c, self._lmap, self.params.s_h_m):
            self.ctx.stats.count("cmd_height_capped")
        self._send(c, now_s, valid=status is m.PlanStatus.OK)

    def _send(self, c: np.ndarray, now_s: float, valid: bool) -> None:
        vx, vy, qz, wz = (float(v) for v in c)
        msg = m.WalkCommand(vx_mps=min(max(vx, -3.0), 3.0), vy_mps=min(max(vy, -2.0), 2.0),
                            qz_m=min(max(qz, 0.3), 1.3), yaw_rate_radps=min(max(wz, -3.0), 3.0),
                            depth_stamp_s=self._grid_depth_stamp,
                            state_stamp_s=None if self.odom_in.header is None else self.odom_in.header.stamp_s)
        self.commands.append((now_s, msg.as_array(), valid))
        self.pub_cmd.put(msg)
