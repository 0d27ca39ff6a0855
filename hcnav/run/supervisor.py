"""The run supervisor: sends the scenario's goal, watches the robot, decides how the run ends.

It is an ordinary node (host ``operator``) and sees only what is on the wire, so it judges a run
the same way under the Zenoh and the in-process runtimes:

- success: the odometry is within ``goal_tolerance_m`` of the goal (docs/design.md §7: 0.5 m);
- failure: a ``fall`` or ``collision`` event from the robot host, or the scenario's time limit
  (counted from when the goal was sent) runs out.

Everything needed for the result and the plots is kept as plain arrays (``RunLog``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import messages as m
from runtime.node import Context, Node


@dataclass
class RunLog:
    odom: list = field(default_factory=list)  # [t, x, y, z, yaw, vx_world, vy_world]
    # [t, height, vx_head, vy_head, yaw_rate, fallen, mode, applied vx, applied vy] (applied: after the
    # robot's command gate)
    state: list = field(default_factory=list)
    commands: list = field(default_factory=list)  # [t, vx, vy, qz, yaw_rate, depth_stamp or nan]
    local_plans: list = field(default_factory=list)  # (t, states N+1 x 8, h_min, solve_time, status)
    reactive_solve_s: list = field(default_factory=list)
    reactive_status: list = field(default_factory=list)
    local_goals: list = field(default_factory=list)  # [t, x, y]
    path: np.ndarray | None = None
    path_status: list = field(default_factory=list)
    grid: m.MapGrid | None = None
    events: list = field(default_factory=list)  # (t, Event)
    counts: dict = field(default_factory=dict)
    health: dict = field(default_factory=dict)  # host -> counters of its newest health report
    robot_loop: list = field(default_factory=list)  # [t, control ticks, deadline misses] per robot health report
    first_stamp: dict = field(default_factory=dict)
    last_stamp: dict = field(default_factory=dict)


class Supervisor(Node):
    host = "operator"

    def __init__(self, goal_xy_m: tuple[float, float], time_limit_s: float, goal_tolerance_m: float = 0.5,
                 send_goal_at_s: float = 1.0) -> None:
        self.goal = np.asarray(goal_xy_m, dtype=float)
        self.time_limit_s = time_limit_s
        self.goal_tolerance_m = goal_tolerance_m
        self.send_goal_at_s = send_goal_at_s
        self.log = RunLog()
        self.goal_sent_s: float | None = None
        self.outcome: str | None = None  # goal_reached | fall | collision | timeout
        self.end_s: float | None = None

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.pub_goal = ctx.publisher("nav/goal")
        for name, handler in (("state/odom", self._on_odom), ("state/robot", self._on_state),
                              ("control/cmd", self._on_cmd), ("nav/local_plan", self._on_local),
                              ("nav/reactive_plan", self._on_reactive), ("nav/global_path", self._on_path),
                              ("map/grid", self._on_grid), ("events", self._on_event),
                              ("health", self._on_health),
                              ("sensors/depth", None), ("clock", None)):
            ctx.subscribe(name, self._counted(name, handler))
        ctx.periodic("supervise", 10.0, self._tick)
        self._alive: set[str] = set()
        ctx.on_hosts(self._on_host)
        self._goal_acknowledged = False
        self._last_goal_put_s = -math.inf

    def _on_host(self, host: str, alive: bool) -> None:
        (self._alive.add if alive else self._alive.discard)(host)
        if host == "planning_host" and alive and self.goal_sent_s is not None:
            self._goal_acknowledged = False  # a restarted planner has no goal yet: send it again

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def _counted(self, name: str, handler):
        def on(msg, head: m.Header) -> None:
            log = self.log
            log.counts[name] = log.counts.get(name, 0) + 1
            log.first_stamp.setdefault(name, head.stamp_s)
            log.last_stamp[name] = head.stamp_s
            if handler is not None:
                handler(msg, head)
        return on

    def _end(self, outcome: str, t_s: float) -> None:
        if self.outcome is None:
            self.outcome, self.end_s = outcome, t_s
            self.ctx.log.info("run ends: %s at %.2f s", outcome, t_s)

    def _tick(self, now_s: float) -> None:
        # The goal goes out once every host is up and odometry flows, and again every second
        # until the planner's global path shows it was received.
        if not self._goal_acknowledged:
            hosts_up = {"robot_host", "perception_host", "planning_host"} <= self._alive
            if hosts_up and self.log.odom and now_s >= self.send_goal_at_s and now_s - self._last_goal_put_s >= 1.0:
                self.pub_goal.put(m.Goal(x_m=float(self.goal[0]), y_m=float(self.goal[1])))
                self._last_goal_put_s = now_s
                if self.goal_sent_s is None:
                    self.goal_sent_s = now_s
            if self.goal_sent_s is None:
                return
        if self.outcome is None and now_s - self.goal_sent_s > self.time_limit_s:
            self._end("timeout", now_s)

    def _on_odom(self, msg: m.Odometry, head: m.Header) -> None:
        p, v = msg.position_m, msg.lin_vel_world_mps
        self.log.odom.append([head.stamp_s, p[0], p[1], p[2], m.yaw_of(msg.orientation_wxyz), v[0], v[1]])
        if self.goal_sent_s is not None and math.hypot(p[0] - self.goal[0], p[1] - self.goal[1]) <= self.goal_tolerance_m:
            self._end("goal_reached", head.stamp_s)

    def _on_state(self, msg: m.RobotState, head: m.Header) -> None:
        self.log.state.append([head.stamp_s, msg.walking_height_m, msg.vel_heading_mps[0], msg.vel_heading_mps[1],
                               msg.yaw_rate_radps, float(msg.fallen), msg.mode.value,
                               float(msg.last_cmd[0]), float(msg.last_cmd[1])])

    def _on_cmd(self, msg: m.WalkCommand, head: m.Header) -> None:
        self.log.commands.append([head.stamp_s, msg.vx_mps, msg.vy_mps, msg.qz_m, msg.yaw_rate_radps,
                                  math.nan if msg.depth_stamp_s is None else msg.depth_stamp_s])

    def _on_local(self, msg: m.LocalPlan, head: m.Header) -> None:
        self.log.local_plans.append((head.stamp_s, np.array(msg.states), msg.h_min_m, msg.solve_time_s,
                                     msg.status.value))

    def _on_reactive(self, msg: m.ReactivePlan, head: m.Header) -> None:
        self.log.reactive_solve_s.append(msg.solve_time_s)
        self.log.reactive_status.append(msg.status.value)

    def _on_path(self, msg: m.GlobalPath, head: m.Header) -> None:
        if np.allclose(msg.goal_xy_m, self.goal, atol=1e-6):
            self._goal_acknowledged = True
        self.log.path_status.append((head.stamp_s, msg.status.value))
        if msg.waypoints_xy_m.shape[0]:
            self.log.path = np.array(msg.waypoints_xy_m)
        self.log.local_goals.append([head.stamp_s, *msg.local_goal_xy_m])

    def _on_health(self, msg: m.Health, head: m.Header) -> None:
        self.log.health[msg.host] = dict(msg.counters)
        if msg.host == "robot_host" and "deadline_misses" in msg.counters:
            self.log.robot_loop.append([head.stamp_s, msg.counters.get("control_ticks", 0),
                                        msg.counters["deadline_misses"]])

    def _on_grid(self, msg: m.MapGrid, head: m.Header) -> None:
        self.log.grid = msg

    def _on_event(self, msg: m.Event, head: m.Header) -> None:
        self.log.events.append((msg.event_time_s, msg))
        if msg.kind is m.EventKind.FALL:
            self._end("fall", msg.event_time_s)
        elif msg.kind is m.EventKind.COLLISION:
            self._end("collision", msg.event_time_s)
