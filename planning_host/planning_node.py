"""The planning host node: wires the navigator core (``navigator.py``) to the runtime.

Inputs: ``map/grid``, ``state/odom``, ``state/robot`` (latest values), ``nav/goal``, the
perception host's liveliness. Outputs: ``nav/global_path`` and ``nav/local_plan`` (1 Hz),
``nav/reactive_plan`` and ``control/cmd`` (10 Hz), ``events``. What the robot is told in each
outcome, and which event is raised, is the navigator's table (``navigator.ON_OUTCOME``); this node
only converts messages to the core's inputs and its outputs to messages. It keeps no history.
"""

from __future__ import annotations

import numpy as np

import messages as m
from messages.grid import GridMapData
from planning_host.navigator import GlobalOutput, NavInputs, Navigator, Pose, ReactiveOutput, RobotStatus
from planning_host.params import PlanningHostParams
from planning_host.planners import Plan
from runtime.node import Context, Node

__all__ = ["PlanningHostParams", "PlanningNode", "grid_from_message"]


def grid_from_message(msg: m.MapGrid, stamp_s: float) -> GridMapData:
    return GridMapData(origin_xy_m=msg.origin_xy_m, resolution_m=msg.resolution_m,
                       admissible_height_m=msg.admissible_height_m, cell_class=msg.cell_class, stamp_s=stamp_s)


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
        self.nav = Navigator(params)
        self._grid: GridMapData | None = None
        self._grid_depth_stamp: float | None = None
        self._perception_alive = True

    @property
    def outcome(self):
        """The navigator's current outcome (``navigator.Outcome``)."""
        return self.nav.outcome

    def apply_params(self, params: PlanningHostParams) -> None:
        """A live parameter change (runtime.params): the core reads its ``live_params`` every cycle."""
        self.params = params
        self.nav.apply_params(params)

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        if self.nav.data is None:
            ctx.log.error("%s; goals will be refused", self.nav.data_error)
            ctx.subscribe("nav/goal", self._on_goal)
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
        ctx.periodic("global", self.params.global_rate_hz, self._global_cycle)
        ctx.periodic("reactive", self.params.reactive_rate_hz, self._reactive_cycle)

    # -- messages in ------------------------------------------------------------------------------
    def _on_map(self, msg: m.MapGrid, head: m.Header) -> None:
        try:
            self._grid = grid_from_message(msg, head.stamp_s)
            self._grid_depth_stamp = msg.depth_stamp_s
        except ValueError as exc:
            self.ctx.stats.count("rejected_maps")
            self.ctx._log_limited("map", "map refused: %s", exc)

    def _on_goal(self, msg: m.Goal, head: m.Header) -> None:
        if msg.cancel:  # stop at once, not at the next reactive cycle
            self._emit(self.nav.cancel_goal())
            self._reactive_cycle(self.ctx.clock.now())
            return
        self._emit(self.nav.set_goal(np.array([msg.x_m, msg.y_m])))

    def _on_host(self, host: str, alive: bool) -> None:
        if host == "perception_host":
            self._perception_alive = alive

    def _inputs(self, now_s: float) -> NavInputs:
        odom, state = self.odom_in.get(), self.state_in.get()
        pose = None if odom is None else Pose(
            np.asarray(odom.position_m[:2], dtype=np.float64), m.yaw_of(odom.orientation_wxyz),
            np.asarray(odom.lin_vel_world_mps[:2], dtype=np.float64), float(odom.ang_vel_body_radps[2]),
            float(odom.position_m[2]))
        robot = None if state is None else RobotStatus(float(state.walking_height_m), float(state.ground_slope_deg))
        grid = self._grid if self.map_in.get() is not None else None
        return NavInputs(now_s, pose, robot, grid, self.odom_in.age_s(now_s), self.map_in.age_s(now_s),
                         self._perception_alive, None if self.odom_in.header is None else self.odom_in.header.stamp_s)

    # -- outputs ----------------------------------------------------------------------------------
    def _emit(self, events) -> None:
        for e in events:
            self.ctx.event(e.kind, e.severity, e.detail)
            self.ctx.log.info("planning: %s", e.detail)

    def _global_cycle(self, now_s: float) -> None:
        """A*, local goal and local map here; the local solve through ``ctx.offload`` (over Zenoh on
        a worker thread, so the 10 Hz reactive cycle keeps its rate through a 0.5 s solve), its
        result published when it is in. A cycle that comes while the last solve is still under
        way is skipped (counted ``global_skipped``)."""
        if self.ctx.offloading("local_solve"):
            self.ctx.stats.count("global_skipped")
            return
        step = self.nav.global_prepare(self._inputs(now_s))
        if isinstance(step, GlobalOutput):
            self._publish_global(step)
            return
        self.ctx.offload("local_solve", step.solve, lambda result: self._publish_global(self.nav.global_commit(step, result)))

    def _publish_global(self, out: GlobalOutput) -> None:
        if out.path is not None:
            p = out.path
            self.pub_path.put(m.GlobalPath(status=p.status, waypoints_xy_m=p.waypoints_xy_m,
                                           local_goal_xy_m=p.local_goal_xy_m, goal_xy_m=p.goal_xy_m, cost=p.cost))
        if out.local_plan is not None:
            plan = out.local_plan
            self.pub_local.put(m.LocalPlan(status=m.PlanStatus.OK,
                                           footholds_xy_m=np.asarray(plan.footholds_xy_m, dtype=np.float64),
                                           h_min_m=float(min(plan.h_min_m, 100.0)), solve_time_s=plan.solve_time_s,
                                           solver=plan.solver, **_plan_arrays(plan)))
        self._emit(out.events)

    def _reactive_cycle(self, now_s: float) -> None:
        out: ReactiveOutput = self.nav.reactive_cycle(self._inputs(now_s))
        for name in out.counters:
            self.ctx.stats.count(name)
        if out.plan is not None:
            self.pub_reactive.put(m.ReactivePlan(status=out.plan_status, solve_time_s=out.plan.solve_time_s,
                                                 solver=out.plan.solver, **_plan_arrays(out.plan)))
        if out.command is not None:
            vx, vy, qz, wz = (float(v) for v in out.command)
            self.pub_cmd.put(m.WalkCommand(vx_mps=min(max(vx, -3.0), 3.0), vy_mps=min(max(vy, -2.0), 2.0),
                                           qz_m=min(max(qz, 0.3), 1.3), yaw_rate_radps=min(max(wz, -3.0), 3.0),
                                           depth_stamp_s=self._grid_depth_stamp,
                                           state_stamp_s=None if self.odom_in.header is None
                                           else self.odom_in.header.stamp_s))
        self._emit(out.events)
